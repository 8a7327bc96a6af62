"""The plugin lattices against the paper's, each on its own update, alternating in one process.

    .venv/bin/python benchmarks/lattices.py [--size 300] [--avalanches 3000] [--repeats 3] [--only A,B]

Scenes: ``size x size``, alpha 0.9, beta 0.25, seed 1, ``--avalanches``
avalanches (``--size 500 --avalanches 5000`` is ``paper-500``), on

- ``rotated-square``: the paper's lattice, square rows (``update="auto"``);
- ``hard-walls`` and ``three-children`` (granular-crack-geometry): band rows,
  picked from their declared stencils;
- ``dag``: the paper's lattice handed to the ``dag`` plugin lattice as a
  networkx graph (GraphML), so it declares no stencil and runs on the graph
  update; its avalanches must equal the paper lattice's only if the dag
  plugin numbers the grains the same way, which it does not (lexicographic
  order of the node names), so its crack times are not compared;
- ``rotated-square/graph``: the paper's lattice forced onto the graph update
  (the same avalanches as the first, checked).

Only ``numba_backend.run`` is timed (building the lattice and the initial
state is not). Ratios are to the median of ``rotated-square`` in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import networkx as nx
import numpy as np

from granular_crack.components import build
from granular_crack.engine import initial_state, numba_backend
from granular_crack.engine.trace import Limits
from granular_crack.lattice import RotatedSquareLattice
from granular_crack.scene import Scene


def once(scene: Scene, update: str = "auto") -> tuple[float, np.ndarray, int]:
    components = build(scene)
    state, stream = initial_state(scene, components)
    counters: dict[str, int] = {}
    limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
    start = time.perf_counter()
    numba_backend.run(state, stream, components.crack, components.loading, limits, update=update,
                      counters=counters)  # fmt: skip
    return time.perf_counter() - start, state.crack_time.copy(), counters["recomputed"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=300)
    parser.add_argument("--avalanches", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--only", default="", help="comma-separated variants (default: all)")
    args = parser.parse_args()
    size = args.size
    base: dict = {"width": size, "height": size, "alpha": 0.9, "beta": 0.25, "seed": 1}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "paper.graphml"
        nx.write_graphml(RotatedSquareLattice(width=size, height=size).to_networkx(), path)
        base["max_avalanches"] = args.avalanches
        dag = {"path": str(path)}
        variants = {
            "rotated-square": (Scene(**base), "auto"),
            "hard-walls": (Scene(**base, lattice="hard-walls"), "auto"),
            "three-children": (Scene(**base, lattice="three-children"), "auto"),
            "dag": (Scene(**base, lattice="dag", lattice_params=dag), "auto"),
            "rotated-square/graph": (Scene(**base), "graph"),
        }
        if args.only:
            asked = args.only.split(",")
            unknown = [name for name in asked if name not in variants]
            if unknown or "rotated-square" not in asked:
                parser.error(f"--only={args.only!r}: variants are {', '.join(variants)}, and the ratios "
                             "need rotated-square")  # fmt: skip
            variants = {name: variants[name] for name in asked}
        small_path = Path(tmp) / "small.graphml"
        nx.write_graphml(RotatedSquareLattice(width=20, height=20).to_networkx(), small_path)
        for scene, update in variants.values():  # compile or load the kernels (dag: its graph kernel)
            params = {"path": str(small_path)} if scene.lattice == "dag" else {}
            small = Scene(width=20, height=20, alpha=0.9, beta=0.25, seed=1, max_avalanches=20,
                          lattice=scene.lattice, lattice_params=params)  # fmt: skip
            once(small, update)
        times: dict[str, list[float]] = {name: [] for name in variants}
        work: dict[str, int] = {}
        for _ in range(args.repeats):
            crack_times = {}
            for name, (scene, update) in variants.items():
                wall, crack_time, recomputed = once(scene, update)
                times[name].append(wall)
                work[name] = recomputed
                crack_times[name] = crack_time
                print(f"  {name}: {wall:.3f} s", flush=True)
            if "rotated-square/graph" in crack_times:
                assert np.array_equal(crack_times["rotated-square/graph"], crack_times["rotated-square"])
    square = statistics.median(times["rotated-square"])
    print(f"\n{size} x {size}, alpha 0.9, beta 0.25, seed 1, {args.avalanches} avalanches, "
          f"{args.repeats} runs each\n")  # fmt: skip
    # The time splits into the work a lattice's avalanches need (grains recomputed, against the
    # paper lattice's) and the time per grain (against the paper lattice's): their product.
    per_grain_square = square / work["rotated-square"]
    print("| lattice | update | wall s (runs) | median / rotated-square | grains recomputed / "
          "rotated-square's | ns per recomputed grain | per grain / rotated-square's |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name, (_, update) in variants.items():
        med = statistics.median(times[name])
        mode = {"rotated-square": "square", "hard-walls": "band", "three-children": "band", "dag": "graph"}
        runs = ", ".join(f"{t:.2f}" for t in times[name])
        per_grain = med / work[name]
        print(f"| {name} | {mode.get(name, update)} | {runs} | {med / square:.2f} | "
              f"{work[name] / work['rotated-square']:.2f} | {per_grain * 1e9:.2f} | "
              f"{per_grain / per_grain_square:.2f} |")  # fmt: skip


if __name__ == "__main__":
    main()
