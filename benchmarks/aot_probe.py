"""Can the square-row kernel be compiled ahead of time? A probe with ``numba.pycc``, one process.

    .venv/bin/python benchmarks/aot_probe.py [--repeat 3] [--keep DIR]

Start-up issue 14 asks for a first run (an empty numba cache) of at most
8 s; just-in-time compilation takes 28-33 s on the project's machine
(docs/performance.md). This script tries the way that would remove it: it
compiles ``incremental.RUNS["square"]`` (the kernel of a plain run on the
paper's lattice) with all its callees into a CPython extension module
(``numba.pycc``, for this machine's CPU), then

- times that build;
- runs a 100 x 100 scene (1000 avalanches) and the 300 x 300 one (3000) with
  the module's function in place of the jitted kernel, and checks that
  crack times, sizes and forces are the jitted run's, bit for bit;
- times the 300 x 300 run both ways, ``--repeat`` rounds in turn (CPU
  seconds).

It changes nothing in the package: the engine is patched in this process
only. What it does not do is what an ahead-of-time path still needs: the
built-in hooks (``hooks.threshold_crack_hook``, ``extremal_load_hook``),
``full.propagate`` and ``build_blocks`` are still jitted here (the kernel
calls the hooks at addresses numba gives), and there is no build step at
install, nor a check that the module matches the sources.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba.pycc import CC

import granular_crack as gc
from granular_crack._kernels import incremental
from granular_crack.engine import numba_backend


def build(out: Path) -> float:
    """Compile the square kernel into ``out/gc_aot_probe*.so``; return the seconds it took."""
    jitted = incremental.RUNS["square"]
    gc.simulate(gc.Scene(width=20, height=20, alpha=0.9, beta=0.25, seed=1, max_avalanches=50))
    (signature,) = jitted.signatures  # the one a plain run uses, from the run above
    cc = CC("gc_aot_probe")
    cc.output_dir = str(out)
    cc.target_cpu = "host"
    cc.verbose = False
    cc.export("run_square", jitted.overloads[signature].signature)(jitted.py_func)
    start = time.perf_counter()
    cc.compile()
    return time.perf_counter() - start


def run_with(kernel: object, scene: gc.Scene) -> tuple[gc.Result, float]:
    """``scene`` run with ``kernel`` as the square kernel; the result and its CPU seconds."""
    jitted, entry = incremental.RUNS["square"], numba_backend._entry_point
    incremental.RUNS["square"] = kernel
    if kernel is not jitted:
        numba_backend._entry_point = lambda dispatcher, args: dispatcher  # not a numba dispatcher
    try:
        start = time.process_time()
        result = gc.simulate(scene)
        return result, time.process_time() - start
    finally:
        incremental.RUNS["square"], numba_backend._entry_point = jitted, entry


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--keep", type=Path, default=None, help="build the module here (default: a temp dir)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        seconds = build(out)
        print(f"numba.pycc build of the square kernel and its callees: {seconds:.1f} s")
        sys.path.insert(0, str(out))
        aot = importlib.import_module("gc_aot_probe").run_square
        jitted = incremental.RUNS["square"]
        scenes = {
            f"{size} x {size} / {avalanches}": gc.Scene(
                width=size, height=size, alpha=0.9, beta=0.25, seed=1, max_avalanches=avalanches
            )
            for size, avalanches in ((100, 1000), (300, 3000))
        }
        for name, scene in scenes.items():
            a, _ = run_with(jitted, scene)
            b, _ = run_with(aot, scene)
            same = all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("crack_time", "sizes", "force"))
            print(f"{name}: ahead-of-time run identical to the jitted one: {same}")
            if not same:
                raise SystemExit(1)
        scene = scenes["300 x 300 / 3000"]
        ratios = []
        for _ in range(args.repeat):
            _, t_jit = run_with(jitted, scene)
            _, t_aot = run_with(aot, scene)
            ratios.append(t_aot / t_jit)
            print(f"300 x 300: jitted {t_jit:.2f} s, ahead of time {t_aot:.2f} s (CPU)")
        print("ahead of time / jitted, per round: " + " ".join(f"{r:.2f}" for r in ratios))


if __name__ == "__main__":
    main()
