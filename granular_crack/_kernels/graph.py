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


#: Codes of :func:`structure_error`: what is wrong at the index it returns.
(
    BAD_CHILD_PTR, BAD_PARENT_PTR, BAD_CHILD, BAD_PARENT, BAD_PARENT_EDGE, EDGE_TWICE, EDGE_ENDS,
    BAD_COLUMN, BAD_LEVEL,
) = range(1, 10)  # fmt: skip


@njit(cache=True, nogil=True)
def _bad_ptr(ptr, n_edges):
    """The first index where the CSR offsets ``ptr`` (N+1,) break 0 = ptr[0] <= ... <= ptr[N] = E, or -1."""
    if ptr[0] != 0:
        return 0
    for g in range(ptr.shape[0] - 1):
        if ptr[g + 1] < ptr[g]:
            return g + 1
    if ptr[ptr.shape[0] - 1] != n_edges:
        return ptr.shape[0] - 1
    return -1


@njit(cache=True, nogil=True)
def structure_error(child_ptr, child_idx, parent_ptr, parent_idx, parent_edge, column, level, n_columns,
                    seen):  # fmt: skip
    """``(code, index)`` of the first entry of a lattice's arrays breaking the graph's rules, or ``(0, -1)``.

    One O(N + E) pass, run on every :class:`~granular_crack.lattice.LatticeGraph`:
    the kernels index with these arrays unchecked, so a wrong entry would
    read or write out of bounds. The lengths are checked before (``N`` =
    ``column.shape[0]``, ``E`` = ``child_idx.shape[0]``). ``seen (E,)`` is
    zeroed scratch. The rules, by code: the offsets are CSR (``BAD_*_PTR``);
    each edge's child is above its parent and below N (``BAD_CHILD``); each
    parent slot's parent is below its child (``BAD_PARENT``) and its edge a
    valid edge (``BAD_PARENT_EDGE``) used by no other slot (``EDGE_TWICE``)
    that joins that very parent and child (``EDGE_ENDS``); ``column`` is in
    ``0 .. n_columns-1`` (``BAD_COLUMN``); ``level`` is 0 for a grain without
    parents and one more than its deepest parent's otherwise (``BAD_LEVEL``).
    """
    n = column.shape[0]
    n_edges = child_idx.shape[0]
    k = _bad_ptr(child_ptr, n_edges)
    if k >= 0:
        return BAD_CHILD_PTR, k
    k = _bad_ptr(parent_ptr, n_edges)
    if k >= 0:
        return BAD_PARENT_PTR, k
    for g in range(n):
        for e in range(child_ptr[g], child_ptr[g + 1]):
            if child_idx[e] <= g or child_idx[e] >= n:
                return BAD_CHILD, e
    for c in range(n):
        deepest = -1
        for j in range(parent_ptr[c], parent_ptr[c + 1]):
            p = parent_idx[j]
            if p < 0 or p >= c:
                return BAD_PARENT, j
            e = parent_edge[j]
            if e < 0 or e >= n_edges:
                return BAD_PARENT_EDGE, j
            if seen[e]:
                return EDGE_TWICE, j
            seen[e] = 1
            if child_idx[e] != c or e < child_ptr[p] or e >= child_ptr[p + 1]:
                return EDGE_ENDS, j
            if level[p] > deepest:
                deepest = level[p]
        if column[c] < 0 or column[c] >= n_columns:
            return BAD_COLUMN, c
        if level[c] != deepest + 1:
            return BAD_LEVEL, c
    return 0, -1


# A first run on a full disk compiles the kernels in memory instead of failing (compilation.py).
tolerate_cache_failures(globals())
