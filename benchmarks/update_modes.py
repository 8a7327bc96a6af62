"""paper-500 on each update mode of the incremental kernel, alternating, in one process.

    .venv/bin/python benchmarks/update_modes.py [--repeats 2] [--avalanches 5000]

``square`` is the rotated square lattice's vectorised row kernel (the
default for the paper's lattice); ``band`` is what other lattices of rows
get (hard side walls, three children: grains numbered row by row, parents
in the row above), reading the graph; ``graph`` is what any other DAG gets.
Forcing the paper's lattice onto each (``numba_backend.run(...,
update=...)``) shows what each costs per recomputed grain. All runs of a
round must give the same crack times.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from granular_crack.components import build
from granular_crack.engine import initial_state, numba_backend
from granular_crack.engine.trace import Limits
from granular_crack.scene import Scene

MODES = ("square", "band", "graph")


def once(scene: Scene, update: str) -> tuple[float, int, np.ndarray]:
    components = build(scene)
    state, stream = initial_state(scene, components)
    counters: dict[str, int] = {}
    limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
    crack, loading = components.crack, components.loading
    start = time.perf_counter()
    numba_backend.run(state, stream, crack, loading, limits, update=update, counters=counters)
    return time.perf_counter() - start, counters["recomputed"], state.crack_time.copy()


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--avalanches", type=int, default=5000)
    args = parser.parse_args()
    scene = Scene(width=500, height=500, alpha=0.9, beta=0.25, seed=1, max_avalanches=args.avalanches)
    small = Scene(width=20, height=20, alpha=0.9, beta=0.25, seed=1, max_avalanches=20)
    for mode in MODES:
        once(small, mode)  # compile or load the kernels
    print(f"paper-500, {args.avalanches} avalanches\n")
    print("| update | wall s | grains recomputed | ns per grain |\n|---|---|---|---|")
    for _ in range(args.repeats):
        results = {mode: once(scene, mode) for mode in MODES}
        for mode in MODES[1:]:
            assert np.array_equal(results[mode][2], results["square"][2]), f"{mode} differs from square"
        for mode, (wall, recomputed, _) in results.items():
            print(f"| {mode} | {wall:.3f} | {recomputed} | {wall / recomputed * 1e9:.2f} |", flush=True)


if __name__ == "__main__":
    main()
