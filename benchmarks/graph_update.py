"""What the graph update costs per grain, against the floors of any update through CSR arrays.

    .venv/bin/python benchmarks/graph_update.py [--size 300] [--passes 7]

On the paper's lattice (``size x size``, its grains row-major, random
shares), with every threshold far above the field (no candidates), this
times the engine's generic graph update, ``_kernels.incremental.recompute``:

- ``whole pile``: every top grain's column changed, so every grain is recomputed;
- ``one cone``: one top grain in the middle changed, so its cone of descendants is;

and two loops over every grain that are not updates, only their floors:

- ``gather``: each grain's stress from its parents through the CSR arrays
  (``parent_ptr``, ``parent_idx``, the shares), with no bookkeeping;
- ``gather + dirty marks``: the same, visiting only dirty grains and marking
  the children of each changed one (flags only, no segments, stale blocks
  or candidate test).

Each row is the best and median of ``--passes`` passes, in ns per recomputed
grain; ``recompute``'s field is checked against the gather's.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import numpy as np
from numba import njit

from granular_crack._kernels.incremental import BLOCK_SHIFT, I_RECOMPUTED, NO_GRAIN, SEG_SHIFT, recompute
from granular_crack.lattice import RotatedSquareLattice


# Unsigned indices, as in the kernels: numba then adds no wraparound selects.
@njit(cache=True)
def gather(parent_ptr, parent_idx, column, f, in_share, stress):  # type: ignore[no-untyped-def]
    for i in range(stress.shape[0]):
        u = np.uint64(i)
        a, b = np.uint64(parent_ptr[u]), np.uint64(parent_ptr[u + np.uint64(1)])
        if a == b:
            stress[u] = f[np.uint64(column[u])]
        else:
            total = 0.0
            for j in range(a, b):
                total = total + in_share[j] * stress[np.uint64(parent_idx[j])]
            stress[u] = total


@njit(cache=True)
def gather_marked(child_ptr, child_idx, parent_ptr, parent_idx, column, f, in_share, stress, dirty):  # type: ignore[no-untyped-def]
    count = 0
    for i in range(stress.shape[0]):
        u = np.uint64(i)
        if dirty[u]:
            dirty[u] = 0
            a, b = np.uint64(parent_ptr[u]), np.uint64(parent_ptr[u + np.uint64(1)])
            if a == b:
                new = f[np.uint64(column[u])]
            else:
                new = 0.0
                for j in range(a, b):
                    new = new + in_share[j] * stress[np.uint64(parent_idx[j])]
            old = stress[u]
            stress[u] = new
            count += 1
            if new != old:
                for e in range(np.uint64(child_ptr[u]), np.uint64(child_ptr[u + np.uint64(1)])):
                    dirty[np.uint64(child_idx[e])] = 1
    return count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=300)
    parser.add_argument("--passes", type=int, default=7)
    args = parser.parse_args()
    size = args.size
    g = RotatedSquareLattice(width=size, height=size).graph()
    n = g.n_grains
    rng = np.random.default_rng(0)
    q = rng.random(n)
    share = np.empty(g.child_idx.shape[0])
    two = np.flatnonzero(np.diff(g.child_ptr) == 2)
    share[g.child_ptr[two]], share[g.child_ptr[two] + 1] = q[two], 1.0 - q[two]
    in_share = share[g.parent_edge]  # parent-list order, as the engine keeps it for this update
    f = rng.random(size) + 1.0
    thresholds = np.full(n, 1e300)
    cracked = np.zeros(n, dtype=np.bool_)
    n_seg, n_blk = (n >> SEG_SHIFT) + 1, (n >> BLOCK_SHIFT) + 1
    field = np.zeros(n)
    gather(g.parent_ptr, g.parent_idx, g.column, f, in_share, field)

    def update(tops: list[int]) -> float:
        """ns per grain of one recompute() after the columns of ``tops`` changed."""
        dirty = np.zeros(n, dtype=np.uint8)
        seg_lo, seg_hi = np.full(n_seg, NO_GRAIN, dtype=np.int64), np.full(n_seg, -1, dtype=np.int64)
        bounds = np.array([NO_GRAIN, -1], dtype=np.int64)
        for t in tops:  # as the engine marks a changed column's top grain
            s = t >> SEG_SHIFT
            dirty[t] = 1
            seg_lo[s], seg_hi[s] = min(seg_lo[s], t), max(seg_hi[s], t)
            bounds[:] = min(bounds[0], s), max(bounds[1], s)
        f[tops] = rng.random(len(tops)) + 1.0
        state_i = np.zeros(32, dtype=np.int64)
        args_: tuple[Any, ...] = (
            g.child_ptr, g.child_idx, g.parent_ptr, g.parent_idx, g.column, f, in_share, field,
            thresholds, cracked, 1.0, 1.0, dirty, seg_lo, seg_hi, bounds,
            np.zeros(n_blk, dtype=np.uint8), np.zeros(n_blk, dtype=np.int64), state_i,
            np.zeros(n, dtype=np.int64), 0.0, 1e300,
        )  # fmt: skip
        start = time.perf_counter()
        recompute(*args_)
        return (time.perf_counter() - start) / state_i[I_RECOMPUTED] * 1e9

    def floor(marked: bool) -> float:
        f[:] = rng.random(size) + 1.0
        out = np.zeros(n)
        start = time.perf_counter()
        if marked:
            dirty = np.zeros(n, dtype=np.uint8)
            dirty[:size] = 1
            count = gather_marked(g.child_ptr, g.child_idx, g.parent_ptr, g.parent_idx, g.column, f,
                                  in_share, out, dirty)  # fmt: skip
        else:
            gather(g.parent_ptr, g.parent_idx, g.column, f, in_share, out)
            count = n
        return (time.perf_counter() - start) / count * 1e9

    update(list(range(size)))  # compile or load every kernel before the clock runs
    floor(False)
    floor(True)
    rows: dict[str, list[float]] = {
        "recompute, whole pile": [],
        "recompute, one cone": [],
        "gather": [],
        "gather + dirty marks": [],
    }
    for _ in range(args.passes):
        rows["recompute, whole pile"].append(update(list(range(size))))
        check = np.zeros(n)
        gather(g.parent_ptr, g.parent_idx, g.column, f, in_share, check)
        assert np.array_equal(field, check), "recompute's field differs from the gather's"
        rows["recompute, one cone"].append(update([size // 2]))
        rows["gather"].append(floor(False))
        rows["gather + dirty marks"].append(floor(True))
    print(f"{size} x {size}, {n} grains, {args.passes} passes\n")
    print("| loop | best ns per grain | median ns per grain |\n|---|---|---|")
    for name, times in rows.items():
        print(f"| {name} | {min(times):.2f} | {statistics.median(times):.2f} |")


if __name__ == "__main__":
    main()
