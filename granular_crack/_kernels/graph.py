"""Kernels on a lattice's graph arrays (building them, not running a pile)."""

from __future__ import annotations

from numba import njit

from granular_crack._kernels.compilation import tolerate_cache_failures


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


@njit(cache=True, nogil=True)
def parent_ranks(parent_ptr, parent, order_ptr, listed, pos, perm):
    """Order each child's edges by the place of their parent in the child's parent-order list.

    ``parent (E,)``: the parent of each edge, edges grouped by child
    (``parent_ptr (N+1,)``) and ascending within a child. ``order_ptr
    (N+1,)`` and ``listed (L,)``: the parent-order lists, flat. ``pos (N,)``
    is scratch, all -1 on entry and on return. Fills ``perm (E,)`` with the
    permutation of the edges that lists each child's parents in list order
    (a parent listed twice: its last place counts; edges to one parent keep
    their order) and returns -1, or returns the first edge whose parent the
    child's list lacks.

    Marking the list's parents in ``pos`` makes a child's ranks O(list + edges),
    where sorting all (child, parent) keys took most of ``from_children``'s time.
    """
    n = pos.shape[0]
    missing = -1
    for c in range(n):
        lo, hi = order_ptr[c], order_ptr[c + 1]
        for i in range(lo, hi):
            p = listed[i]
            if p >= 0 and p < n:
                pos[p] = i - lo
        a, b = parent_ptr[c], parent_ptr[c + 1]
        for k in range(a, b):
            r = pos[parent[k]]
            if r < 0:
                missing = k
                break
            # Insertion sort by rank; stable, and lists are short (their degree).
            j = k
            while j > a and pos[parent[perm[j - 1]]] > r:
                perm[j] = perm[j - 1]
                j -= 1
            perm[j] = k
        for i in range(lo, hi):
            p = listed[i]
            if p >= 0 and p < n:
                pos[p] = -1
        if missing >= 0:
            return missing
    return -1


# A first run on a full disk compiles the kernels in memory instead of failing (compilation.py).
tolerate_cache_failures(globals())
