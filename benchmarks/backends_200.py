"""Wall time of the paper's 200 x 200 scene on each backend, measured in one run.

    .venv/bin/python benchmarks/backends_200.py [--avalanches 5000]

The numba backend is run once to compile (or load its cache) before timing.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import granular_crack as gc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--avalanches", type=int, default=5000)
    args = parser.parse_args()
    scene = gc.Scene(width=200, height=200, alpha=0.9, beta=0.25, seed=1, max_avalanches=args.avalanches)
    gc.simulate(gc.Scene(width=10, height=10, alpha=0.9, beta=0.25, max_avalanches=5))  # compile
    runs = {}
    for backend in ("numba", "reference"):
        start = time.perf_counter()
        runs[backend] = gc.simulate(scene, backend=backend)
        print(f"{backend:9s} {time.perf_counter() - start:8.2f} s")
    a, b = runs["numba"], runs["reference"]
    same = np.array_equal(a.crack_time, b.crack_time) and np.array_equal(a.sizes, b.sizes)
    lo = min(1000, a.n_avalanches // 5)
    print(f"identical crack_time and sizes: {same}")
    print(f"F_av (avalanches {lo + 1}..{a.n_avalanches}): {a.force[lo:].mean():.4f}")
    print(f"ratio reference / numba: {b.wall_time / a.wall_time:.1f}")
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")


if __name__ == "__main__":
    main()
