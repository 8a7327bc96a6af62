"""The paper's lattice: a square lattice rotated by 45 degrees, periodic sides.

Rows ``i = 0 .. H-1`` from the top, ``k = 0 .. L-1`` across, periodic in
``k``; rows alternate a half-grain offset ("brick" indexing, see MODEL.md):

- ``i`` even: children ``(i+1, k-1)`` (left-bottom) and ``(i+1, k)`` (right-bottom)
- ``i`` odd:  children ``(i+1, k)`` (left-bottom) and ``(i+1, k+1)`` (right-bottom)

This parity is that of the row; the paper's Eq. (1) prints it as the parity
of ``k``, which would split the pile into isolated ladders.
"""

from __future__ import annotations

import attrs
import numpy as np

from granular_crack.lattice.base import Lattice, LatticeGraph
from granular_crack.validation import at_least


@attrs.frozen
class RotatedSquareLattice(Lattice):
    """``H x L`` rotated square lattice with cylindrical (periodic) sides.

    Grain ``(i, k)`` is number ``i * L + k``. Its edge ``2g`` goes to the
    left-bottom child (share ``q``), edge ``2g + 1`` to the right-bottom one
    (share ``1 - q``). Its parents are listed left-top first.

    Args:
        width: grains per row ``L`` (>= 3, so that a grain's left and right
            neighbours in its row are different grains).
        height: rows ``H`` (>= 1).
    """

    name = "rotated-square"

    width: int = attrs.field(validator=at_least("width", 3))
    height: int = attrs.field(validator=at_least("height", 1))

    def graph(self) -> LatticeGraph:
        h, w = self.height, self.width
        n = h * w
        i, k = np.divmod(np.arange(n, dtype=np.int64), w)
        odd = (i % 2).astype(np.int64)
        has_children = i < h - 1
        n_children = np.where(has_children, 2, 0)
        child_ptr = np.zeros(n + 1, dtype=np.int64)
        child_ptr[1:] = np.cumsum(n_children)
        # Left-bottom is (i+1, k-1+odd), right-bottom (i+1, k+odd).
        left = (i + 1) * w + (k - 1 + odd) % w
        right = (i + 1) * w + (k + odd) % w
        child_idx = np.stack([left, right], axis=1)[has_children].ravel()

        # Parents: left-top (i-1, k-1+odd), right-top (i-1, k+odd); the
        # grain is the right child of its left-top parent and the left child
        # of its right-top one.
        has_parents = i >= 1
        left_top = (i - 1) * w + (k - 1 + odd) % w
        right_top = (i - 1) * w + (k + odd) % w
        parent_ptr = np.zeros(n + 1, dtype=np.int64)
        parent_ptr[1:] = np.cumsum(np.where(has_parents, 2, 0))
        parent_idx = np.stack([left_top, right_top], axis=1)[has_parents].ravel()
        # Edge numbers: a parent p owns edges child_ptr[p] (left) and +1 (right).
        parent_edge = np.stack([child_ptr[left_top.clip(0)] + 1, child_ptr[right_top.clip(0)]], axis=1)[
            has_parents
        ].ravel()
        return LatticeGraph(
            shape=(h, w),
            n_columns=w,
            child_ptr=child_ptr,
            child_idx=child_idx,
            parent_ptr=parent_ptr,
            parent_idx=parent_idx,
            parent_edge=parent_edge,
            column=k,
            level=i,
        )
