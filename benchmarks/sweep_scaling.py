"""Wall time of one sweep on 1 and 2 local workers, measured in one run.

    .venv/bin/python benchmarks/sweep_scaling.py [SWEEP.toml]

The default sweep is docs/examples/sweeps/beta-200.toml (32 runs of the
paper's 200 x 200 pile, 5000 avalanches each). Each worker count runs the
whole sweep into a fresh folder (runs only; the pooling is timed once,
apart); the outputs of both are checked to be identical. Prints Markdown
tables: the timing and the pooled F_av(beta).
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
from granular_crack.sweep import Sweep, execute, pool_sweep, read_summary, write_summary

DEFAULT = Path(__file__).parent.parent / "docs" / "examples" / "sweeps" / "beta-200.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("sweep", nargs="?", type=Path, default=DEFAULT)
    args = parser.parse_args()
    times: dict[int, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        sweeps = {}
        for workers in (1, 2):
            sweep = Sweep.load(args.sweep, directory=Path(tmp) / f"w{workers}")
            start = time.perf_counter()
            execute(sweep, workers=workers, pooled=False)
            times[workers] = time.perf_counter() - start
            sweeps[workers] = sweep
        start = time.perf_counter()
        write_summary(pool_sweep(sweeps[2]), sweeps[2].directory / "pooled.csv")
        pool_time = time.perf_counter() - start
        same = all(
            np.array_equal(load(a.path).crack_time, load(b.path).crack_time)
            and np.array_equal(load(a.path).force, load(b.path).force)
            for a, b in zip(sweeps[1].runs(), sweeps[2].runs(), strict=True)
        )
        pooled = read_summary(sweeps[2].directory / "pooled.csv")
    n = len(sweeps[1].runs())
    scene = sweeps[1].runs()[0].scene
    print(f"{args.sweep}: {n} runs of {scene.width} x {scene.height}")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}")
    print()
    print("| workers | wall time (s) | runs / s | speed-up |")
    print("| --- | --- | --- | --- |")
    for w, t in times.items():
        print(f"| {w} | {t:.1f} | {n / t:.2f} | {times[1] / t:.2f} |")
    print()
    print(f"identical outputs on 1 and 2 workers: {same}")
    print(f"pooling the seeds (pooled.csv, 200 bootstrap resamples per point): {pool_time:.1f} s")
    print()
    keys = list(sweeps[1].grid)
    print("| " + " | ".join(keys) + " | runs | F_av | F_av_err | tau | tau 95% interval |")
    print("| " + " | ".join("---" for _ in keys) + " | --- | --- | --- | --- | --- |")
    for row in pooled:
        point = " | ".join(row[k] for k in keys)
        print(
            f"| {point} | {row['runs']} | {float(row['F_av']):.3f} | {float(row['F_av_err']):.3f} | "
            f"{float(row['tau']):.2f} | [{float(row['tau_lo']):.2f}, {float(row['tau_hi']):.2f}] |"
        )


if __name__ == "__main__":
    main()
