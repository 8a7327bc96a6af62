"""paper-500 on each update mode of the incremental kernel, alternating, in one process.

    .venv/bin/python benchmarks/update_modes.py [--repeats 2] [--avalanches 5000] [--lattice NAME]

``square`` is the rotated square lattice's vectorised row kernel (the
default for the paper's lattice); ``band`` is what other lattices of rows
get (hard side walls, three children: grains numbered row by row, parents
in the row above), reading the graph; ``graph`` is what any other DAG gets.
Forcing the paper's lattice onto each (``numba_backend.run(...,
update=...)``) shows what each costs per recomputed grain. All runs of a
round must give the same crack times. ``--lattice hard-walls`` (or any
registered lattice of rows) compares ``band`` and ``graph`` on that lattice.
"""

from __future__ import annotations

import argparse
import time

import attrs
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
    parser.add_argument("--lattice", default="rotated-square")
    args = parser.parse_args()
    paper = {"width": 500, "height": 500, "alpha": 0.9, "beta": 0.25, "seed": 1}
    scene = Scene(**paper, max_avalanches=args.avalanches, lattice=args.lattice)
    small = attrs.evolve(scene, width=20, height=20, max_avalanches=20)
    modes = MODES if args.lattice == "rotated-square" else MODES[1:]
    for mode in modes:
        once(small, mode)  # compile or load the kernels
    print(f"{args.lattice}, 500 x 500, alpha 0.9, beta 0.25, seed 1, {args.avalanches} avalanches\n")
    print("| update | wall s | grains recomputed | ns per grain |\n|---|---|---|---|")
    for _ in range(args.repeats):
        results = {mode: once(scene, mode) for mode in modes}
        for mode in modes[1:]:
            assert np.array_equal(results[mode][2], results[modes[0]][2]), f"{mode} differs from {modes[0]}"
        for mode, (wall, recomputed, _) in results.items():
            print(f"| {mode} | {wall:.3f} | {recomputed} | {wall / recomputed * 1e9:.2f} |", flush=True)


if __name__ == "__main__":
    main()
