"""paper-500 in float64 (exact) and float32, alternating warm runs in one process.

    .venv/bin/python benchmarks/precision.py [--rounds 3]

Prints every wall time, the best of all rounds but the first for each
precision, their ratio, and the grains each recomputed (float32 rounding
ends the update cones sooner). docs/tradeoffs.md and docs/performance.md
quote it.
"""

from __future__ import annotations

import argparse
import time

from granular_crack.components import build
from granular_crack.engine import initial_state, numba_backend
from granular_crack.engine.trace import Limits
from granular_crack.scene import Scene

SCENE = Scene(width=500, height=500, alpha=0.9, beta=0.25, seed=1, max_avalanches=5000)


def once(precision: str) -> tuple[float, int]:
    components = build(SCENE)
    state, stream = initial_state(SCENE, components)
    counters: dict[str, int] = {}
    limits = Limits(SCENE.max_avalanches, None)
    start = time.perf_counter()
    numba_backend.run(
        state, stream, components.crack, components.loading, limits, precision=precision, counters=counters
    )
    return time.perf_counter() - start, counters["recomputed"]


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds (the first warms up)")
    args = parser.parse_args()
    walls: dict[str, list[float]] = {"float64": [], "float32": []}
    recomputed: dict[str, int] = {}
    for _ in range(max(2, args.rounds)):
        for precision in walls:
            wall, recomputed[precision] = once(precision)
            walls[precision].append(wall)
    best = {p: min(w[1:]) for p, w in walls.items()}
    for p, w in walls.items():
        print(f"{p}: walls {', '.join(f'{x:.3f}' for x in w)} s; best after the first {best[p]:.3f} s; "
              f"{recomputed[p]} grains recomputed")  # fmt: skip
    print(f"float64 / float32 = {best['float64'] / best['float32']:.2f}")


if __name__ == "__main__":
    main()
