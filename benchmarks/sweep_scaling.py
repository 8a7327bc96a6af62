"""Wall time of one 32-run sweep on 1 and 2 local workers, measured in one run.

    .venv/bin/python benchmarks/sweep_scaling.py [--size 120] [--avalanches 3000]

Grid: alpha in {0.5, 0.9} x beta in {0.1, 0.25, 0.5, 1.0} x 4 seeds = 32 runs.
Each worker count runs the whole sweep into a fresh folder; the outputs of
both are checked to be identical. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from granular_crack.io import load
from granular_crack.sweep import Sweep, execute

SWEEP = """\
[scene]
width = {size}
height = {size}
max_avalanches = {avalanches}

[grid]
alpha = [0.5, 0.9]
beta = [0.1, 0.25, 0.5, 1.0]

[seeds]
count = 4
start = 1
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--size", type=int, default=120)
    parser.add_argument("--avalanches", type=int, default=3000)
    args = parser.parse_args()
    text = SWEEP.format(size=args.size, avalanches=args.avalanches)
    times: dict[int, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        sweeps = {}
        for workers in (1, 2):
            sweep = Sweep.from_toml(text, directory=Path(tmp) / f"w{workers}")
            start = time.perf_counter()
            execute(sweep, workers=workers)
            times[workers] = time.perf_counter() - start
            sweeps[workers] = sweep
        same = all(
            np.array_equal(load(a.path).crack_time, load(b.path).crack_time)
            and np.array_equal(load(a.path).force, load(b.path).force)
            for a, b in zip(sweeps[1].runs(), sweeps[2].runs(), strict=True)
        )
    n = len(sweeps[1].runs())
    print(f"{n} runs of {args.size} x {args.size}, up to {args.avalanches} avalanches each")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}")
    print()
    print("| workers | wall time (s) | runs / s | speed-up |")
    print("| --- | --- | --- | --- |")
    for w, t in times.items():
        print(f"| {w} | {t:.1f} | {n / t:.2f} | {times[1] / t:.2f} |")
    print()
    print(f"identical outputs on 1 and 2 workers: {same}")


if __name__ == "__main__":
    main()
