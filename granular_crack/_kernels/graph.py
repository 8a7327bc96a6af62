"""Kernels on a lattice's graph arrays (building them, not running a pile)."""

from __future__ import annotations

from numba import njit


@njit(cache=True, nogil=True)
def levels(parent_ptr, parent_idx, level):
    """Fill ``level (N,)``: 0 for a grain without parents, else one more than its deepest parent.

    Grains are in topological order (every parent numbered below its child),
    so one pass in grain order sees every parent's level before the child's.
    """
    for g in range(level.shape[0]):
        deepest = -1
        for j in range(parent_ptr[g], parent_ptr[g + 1]):
            lv = level[parent_idx[j]]
            if lv > deepest:
                deepest = lv
        level[g] = deepest + 1
