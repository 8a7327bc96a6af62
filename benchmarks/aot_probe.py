"""The kernels compiled ahead of time (``granular-crack compile``) against the jitted ones, one process.

    .venv/bin/python benchmarks/aot_probe.py [--repeat 3] [--keep DIR]

Builds the module (``granular_crack._kernels.aot.build``, as ``granular-crack
compile`` does) into a temporary folder (or ``--keep DIR``) and times that
build; runs a 100 x 100 scene (1000 avalanches) and the 300 x 300 one (3000)
with the module and without it (``aot.ENABLED``), and checks that crack
times, sizes and forces agree bit for bit and that the module did run; then
times the 300 x 300 run both ways, ``--repeat`` rounds in turn (CPU seconds).
Start-up with and without the module is ``benchmarks/startup.py``'s.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import granular_crack as gc
from granular_crack._kernels import aot


def run(scene: gc.Scene, ahead: bool) -> tuple[gc.Result, float]:
    """``scene`` run with the module (``ahead``) or jitted; the result and its CPU seconds."""
    aot.ENABLED = ahead
    try:
        start = time.process_time()
        result = gc.simulate(scene)
        return result, time.process_time() - start
    finally:
        aot.ENABLED = True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--keep", type=Path, default=None, help="build the module here (default: a temp dir)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        start = time.perf_counter()
        aot.build(folder)
        print(f"aot.build (granular-crack compile): {time.perf_counter() - start:.1f} s")
        os.environ[aot.ENV] = str(folder)
        aot.loaded.cache_clear()
        module = aot.loaded()
        assert module is not None
        calls = [0]
        kernel = module.functions["run_square"]

        def counted(*a: Any) -> Any:
            calls[0] += 1
            return kernel(*a)

        module.functions["run_square"] = counted
        scenes = {
            f"{size} x {size} / {avalanches}": gc.Scene(
                width=size, height=size, alpha=0.9, beta=0.25, seed=1, max_avalanches=avalanches
            )
            for size, avalanches in ((100, 1000), (300, 3000))
        }
        for name, scene in scenes.items():
            jitted, _ = run(scene, ahead=False)
            before = calls[0]
            ahead, _ = run(scene, ahead=True)
            same = all(
                np.array_equal(getattr(jitted, k), getattr(ahead, k))
                for k in ("crack_time", "sizes", "force")
            )
            print(f"{name}: the module ran: {calls[0] > before}; its run is the jitted one: {same}")
            if not same or calls[0] == before:
                raise SystemExit(1)
        scene = scenes["300 x 300 / 3000"]
        ratios = []
        for _ in range(args.repeat):
            _, t_jit = run(scene, ahead=False)
            _, t_aot = run(scene, ahead=True)
            ratios.append(t_aot / t_jit)
            print(f"300 x 300: jitted {t_jit:.2f} s, ahead of time {t_aot:.2f} s (CPU)")
        print("ahead of time / jitted, per round: " + " ".join(f"{r:.2f}" for r in ratios))


if __name__ == "__main__":
    main()
