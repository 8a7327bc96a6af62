"""paper-500 on the row kernel and on the generic graph kernel, alternating, in one process.

    .venv/bin/python benchmarks/generic_kernel.py [--repeats 2]

The generic kernel is what every lattice other than the rotated square one
gets (plugin geometries, DAGs); forcing the paper's lattice onto it
(``numba_backend.run(..., rows=False)``) shows what that costs per grain.
Both runs of each pair must give the same crack times.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from granular_crack.components import build
from granular_crack.engine import initial_state, numba_backend
from granular_crack.engine.trace import Limits
from granular_crack.scene import Scene


def once(scene: Scene, rows: bool) -> tuple[float, int, np.ndarray]:
    components = build(scene)
    state, stream = initial_state(scene, components)
    counters: dict[str, int] = {}
    limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
    start = time.perf_counter()
    crack, loading = components.crack, components.loading
    numba_backend.run(state, stream, crack, loading, limits, rows=rows, counters=counters)
    return time.perf_counter() - start, counters["recomputed"], state.crack_time.copy()


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    scene = Scene(width=500, height=500, alpha=0.9, beta=0.25, seed=1, max_avalanches=5000)
    small = Scene(width=20, height=20, alpha=0.9, beta=0.25, seed=1, max_avalanches=20)
    once(small, True), once(small, False)  # compile or load both kernels
    print("| kernel | wall s | grains recomputed | ns per grain |\n|---|---|---|---|")
    for _ in range(args.repeats):
        results = {rows: once(scene, rows) for rows in (True, False)}
        assert np.array_equal(results[True][2], results[False][2]), "the kernels differ"
        for rows, (wall, recomputed, _) in results.items():
            name = "row" if rows else "generic"
            print(f"| {name} | {wall:.3f} | {recomputed} | {wall / recomputed * 1e9:.2f} |", flush=True)


if __name__ == "__main__":
    main()
