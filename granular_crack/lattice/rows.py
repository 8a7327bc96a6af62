"""Lattices of rows: a stencil declared as data, and the arrays it gives.

A *lattice of rows* has ``H`` rows of ``L`` cells; cell ``k`` of row ``i`` is
grain ``i * L + k`` and its piston column is ``k``. A cell of row ``i`` loads
the cells ``k + d`` of row ``i + 1`` for the offsets ``d`` of its row's
parity (``even`` or ``odd``), taken modulo ``L`` (``periodic``, cylindrical
sides) or dropped where they fall outside ``0 .. L-1`` (hard side walls).
The paper's rotated square lattice (docs/model.md, "brick" indexing) is
``RowStencil(even=(-1, 0), odd=(0, 1))``.

A :class:`~granular_crack.lattice.LatticeGraph` that carries a stencil
(:meth:`LatticeGraph.from_rows`) declares its layout, and the compiled
engine picks its row updates from that declaration; a graph whose arrays do
not match its declared stencil is refused when it is built.
"""

from __future__ import annotations

import functools
import itertools
from typing import Any

import attrs
import numpy as np
from numpy.typing import NDArray

IntArray = NDArray[np.int64]


def _offsets(value: Any) -> tuple[int, ...]:
    return tuple(value) if isinstance(value, list | tuple) else value  # checked by the validator


def _check_offsets(_inst: Any, attr: attrs.Attribute, value: Any) -> None:  # type: ignore[type-arg]
    ok = (
        isinstance(value, tuple)
        and len(value) > 0
        and all(isinstance(d, int | np.integer) and not isinstance(d, bool) for d in value)
        and all(a < b for a, b in itertools.pairwise(value))
    )
    if not ok:
        raise ValueError(
            f"{attr.name}={value!r} is not allowed: {attr.name} must be a non-empty, strictly increasing "
            "sequence of integer cell offsets (the children of a cell, leftmost first)"
        )


@attrs.frozen
class RowStencil:
    """Who loads whom in a lattice of rows: child offsets per row parity.

    A cell's parents are listed leftmost first (by their cell offset from
    it, not by grain number, which differs across a periodic seam); that is
    the order in which its stress is summed.

    Attributes
    ----------
    even : tuple of int
        Offsets ``d`` of the children ``(i + 1, k + d)`` of a cell of
        an even row ``i``, strictly increasing; the cell's edges go to
        them in this order (its first edge to its leftmost child).
    odd : tuple of int
        The same for odd rows.
    periodic : bool
        ``True``: ``k + d`` is taken modulo ``L`` (cylindrical
        sides); ``False``: children outside ``0 .. L-1`` are dropped (hard
        side walls; a cell passes all its load to the children it keeps).
    """

    even: tuple[int, ...] = attrs.field(converter=_offsets, validator=_check_offsets)
    odd: tuple[int, ...] = attrs.field(converter=_offsets, validator=_check_offsets)
    periodic: bool = attrs.field(default=True, validator=attrs.validators.instance_of(bool))

    def reach(self) -> IntArray:
        """How far the children of a row's cells reach.

        The children of cells ``a .. b`` of a row of parity ``o`` lie within
        cells ``a - reach[2 o] .. b + reach[2 o + 1]`` of the next row.

        Returns
        -------
        ndarray of int64, shape (4,)
            ``reach``.
        """
        out = [(max(0, -ds[0]), max(0, ds[-1])) for ds in (self.even, self.odd)]
        return np.array(out, dtype=np.int64).ravel()

    def parent_offsets(self, parity: int) -> tuple[int, ...]:
        """The cell offsets ``e`` of the parents ``(i - 1, k + e)`` of a cell.

        Parameters
        ----------
        parity : int
            The parity (0 or 1) of the cell's row above.

        Returns
        -------
        tuple of int
            Leftmost first (the order its stress is summed in).
        """
        ds = self.odd if parity else self.even
        return tuple(-d for d in reversed(ds))

    def layout(self) -> IntArray:
        """The stencil as the band kernel reads it.

        ``[0:4]`` is :meth:`reach`; ``[4]`` is ``P``, the most parents of a
        cell; ``[5 + o]`` how many parents a cell has whose row above has
        parity ``o``, and ``[7 + P o + j]`` the offset of its ``j``-th one
        (:meth:`parent_offsets`).

        Returns
        -------
        ndarray of int64, shape (7 + 2 P,)
            The layout.
        """
        pm = max(len(self.even), len(self.odd))
        out = np.zeros(7 + 2 * pm, dtype=np.int64)
        out[:4] = self.reach()
        out[4] = pm
        for o in (0, 1):
            es = self.parent_offsets(o)
            out[5 + o] = len(es)
            out[7 + pm * o : 7 + pm * o + len(es)] = es
        return out

    def check_width(self, width: int) -> None:
        """Raise ``ValueError`` if rows of ``width`` cells cannot hold this stencil.

        Parameters
        ----------
        width : int
            Cells per row.
        """
        for ds in (self.even, self.odd):
            if self.periodic and ds[-1] - ds[0] >= width:
                raise ValueError(
                    f"width={width!r} is not allowed for the periodic stencil {self!r}: the children "
                    f"{ds} of a cell must be different cells, so width must be > {ds[-1] - ds[0]}"
                )

    def arrays(self, height: int, width: int) -> dict[str, IntArray]:
        """The :class:`LatticeGraph` arrays of ``height x width`` rows.

        Read-only and shared between calls (see :func:`_row_arrays`).

        Parameters
        ----------
        height : int
            Rows.
        width : int
            Cells per row.

        Returns
        -------
        dict of str to ndarray of int64
            The arrays, by :class:`LatticeGraph` field name.
        """
        return _row_arrays(self, int(height), int(width))


#: The paper's lattice: the square lattice rotated by 45 degrees, periodic sides.
ROTATED_SQUARE = RowStencil(even=(-1, 0), odd=(0, 1), periodic=True)


def _slots(ds: tuple[int, ...], width: int, periodic: bool, pm: int) -> tuple[IntArray, NDArray[np.bool_]]:
    """``(cell, valid)``, both ``(width, pm)``: the cells ``k + ds[j]`` and which exist."""
    k = np.arange(width, dtype=np.int64)[:, None]
    d = np.zeros(pm, dtype=np.int64)
    d[: len(ds)] = ds
    cell = k + d
    valid = np.zeros((width, pm), dtype=bool)
    valid[:, : len(ds)] = True
    if periodic:
        cell %= width
    else:
        valid &= (cell >= 0) & (cell < width)
        cell = np.where(valid, cell, 0)
    return cell, valid


# The last graph's arrays stay cached: a graph built by from_rows is then checked against its
# stencil (LatticeGraph's validator) by identity, not by building the arrays a second time.
@functools.lru_cache(maxsize=1)
def _row_arrays(stencil: RowStencil, height: int, width: int) -> dict[str, IntArray]:
    """The CSR arrays of ``height x width`` rows with ``stencil``, vectorised over rows.

    Returns ``child_ptr``, ``child_idx``, ``parent_ptr``, ``parent_idx``,
    ``parent_edge``, ``column`` and ``level`` as in :class:`LatticeGraph`,
    read-only.
    """
    stencil.check_width(width)
    h, w = height, width
    n = h * w
    pm = max(len(stencil.even), len(stencil.odd))
    offsets = (stencil.even, stencil.odd)
    # Per parity o of a parent row: its cells' children (cell, valid), shape (w, pm).
    kids = [_slots(ds, w, stencil.periodic, pm) for ds in offsets]
    # Per parity o of a parent row: the parents of a cell of the next row, leftmost first, i.e.
    # cells k - d for d in descending order, and the rank of that edge among its parent's edges.
    pars = [_slots(tuple(-d for d in reversed(ds)), w, stencil.periodic, pm) for ds in offsets]
    ranks = [np.cumsum(valid, axis=1) - 1 for _, valid in kids]
    rows = np.arange(h, dtype=np.int64)
    parity = rows % 2
    # Children, grain-major then leftmost first.
    c_cell = np.stack([kids[0][0], kids[1][0]])[parity]  # (h, w, pm)
    c_valid = np.stack([kids[0][1], kids[1][1]])[parity]
    c_valid[h - 1] = False
    child_ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(c_valid.sum(axis=2).ravel(), out=child_ptr[1:])
    child_idx = (c_cell + ((rows + 1) * w)[:, None, None])[c_valid]
    # Parents of rows 1 .. h-1, from the parity of the row above.
    up = parity[: h - 1]
    p_cell = np.stack([pars[0][0], pars[1][0]])[up]  # (h-1, w, pm)
    p_valid = np.stack([pars[0][1], pars[1][1]])[up]
    # The edge from parent cell p (slot jd = its offset's index) is child_ptr[p] + rank[p, jd].
    n_off = np.array([len(ds) for ds in offsets], dtype=np.int64)[up]
    jd = np.clip(n_off[:, None] - 1 - np.arange(pm, dtype=np.int64)[None, :], 0, pm - 1)  # (h-1, pm)
    rank = np.stack(ranks)[up[:, None, None], p_cell, jd[:, None, :]]
    parent = p_cell + (rows[: h - 1] * w)[:, None, None]
    parent_idx = parent[p_valid]
    parent_edge = (child_ptr[parent] + rank)[p_valid]
    counts = np.zeros(n, dtype=np.int64)
    counts[w:] = p_valid.sum(axis=2).ravel()
    parent_ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=parent_ptr[1:])
    column = np.tile(np.arange(w, dtype=np.int64), h)
    if counts[w:].all():
        level = np.repeat(rows, w)
    else:  # a wall stencil leaves some cells below the top without parents: they start at 0
        level = np.zeros(n, dtype=np.int64)
        for i in range(1, h):
            above = np.where(p_valid[i - 1], level[(i - 1) * w + p_cell[i - 1]], -1).max(axis=1)
            level[i * w : (i + 1) * w] = np.where(above >= 0, above + 1, 0)
    out = {
        "child_ptr": child_ptr,
        "child_idx": child_idx,
        "parent_ptr": parent_ptr,
        "parent_idx": parent_idx,
        "parent_edge": parent_edge,
        "column": column,
        "level": level,
    }
    for array in out.values():
        array.setflags(write=False)
    return out
