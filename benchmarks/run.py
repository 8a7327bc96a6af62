"""Speed of the engine: the scenes of issue 4, each kernel side by side, and a size series.

    .venv/bin/python benchmarks/run.py            # the full table (about 4 min on 2 idle cores)
    .venv/bin/python benchmarks/run.py --quick    # small versions of every scene (about 1 min)

The durations are those of docs/performance.md's run (the sum of its timed
parts, most of it the reference backend's 85 s); the script ends by printing
how long it took, and the JSON report keeps it (``elapsed_s``).
    .venv/bin/python benchmarks/run.py --json out.json

Prints Markdown tables:

1. every scene on the default ``numba`` backend (incremental kernel): wall
   time (median of ``--repeats`` warm runs), peak memory, avalanches and
   cracks per second, grains recomputed per crack and per sweep;
2. ``paper-500`` on three engines in the same process: the incremental
   kernel, the full-recomputation numba kernel (``kernel="full"``, the
   baseline) and the ``reference`` backend, each on the whole run (the
   reference once: about 1.5 min; with ``--quick`` its time per sweep on a
   prefix is extrapolated instead, and said so), and all three on the first
   ``--reference-avalanches`` avalanches, checked identical;
3. the size series (L x L, L = 100 .. 1000) with the fitted exponents of
   time per crack and grains recomputed per crack against L;
4. small alpha (0.5, 1e-3, 1e-12): the time per recomputed grain, to show
   that piston forces driven towards underflow cause no subnormal slowdown;
5. compile time: a fresh interpreter with an empty ``NUMBA_CACHE_DIR``
   runs a tiny scene (import + compile + run), minus the same run warm.

Peak memory is measured two ways: ``traced`` is the peak of Python/NumPy
allocations during the run (``tracemalloc``, a separate run, since tracing
slows it down); ``rss`` is the peak resident size of a fresh interpreter that
runs only that scene (interpreter, numba and LLVM included).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

import attrs
import numpy as np

from granular_crack.components import build
from granular_crack.engine import initial_state, numba_backend, reference
from granular_crack.engine.trace import Limits
from granular_crack.scene import Scene

ROOT = Path(__file__).resolve().parent.parent


def paper(width: int, height: int, avalanches: int | None, seed: int = 1) -> Scene:
    return Scene(width=width, height=height, alpha=0.9, beta=0.25, seed=seed, max_avalanches=avalanches)


def scenes(quick: bool) -> dict[str, Scene]:
    if quick:
        return {
            "paper-500": paper(500, 500, 500),
            "paper-200-full": paper(100, 100, None),
            "tall": paper(100, 1000, 300),
            "wide": paper(1000, 100, 300),
        }
    return {
        "paper-500": paper(500, 500, 5000),
        "paper-200-full": paper(200, 200, None),
        "tall": paper(200, 2000, 2000),
        "wide": paper(2000, 200, 2000),
    }


def size_series(quick: bool) -> list[int]:
    return [100, 200, 300] if quick else [100, 200, 300, 500, 700, 1000]


def run_once(scene: Scene, engine: str, limit: int | None = None) -> dict[str, Any]:
    """One run of ``scene`` (optionally cut at ``limit`` avalanches) on one engine, timed."""
    components = build(scene)
    state, stream = initial_state(scene, components)
    max_av = scene.max_avalanches if limit is None else limit
    limits = Limits(max_av, scene.max_cracked_fraction)
    counters: dict[str, int] = {}
    start = time.perf_counter()
    cpu = time.process_time()
    if engine == "reference":
        trace = reference.run(state, stream, components.crack, components.loading, limits)
    else:
        kernel = "full" if engine == "numba-full" else "incremental"
        trace = numba_backend.run(
            state, stream, components.crack, components.loading, limits, kernel=kernel, counters=counters
        )
    wall = time.perf_counter() - start
    cpu = time.process_time() - cpu
    cracks = int(trace.sizes.sum())
    sweeps = int(trace.sweeps.sum())
    return {
        "wall": wall,
        "cpu": cpu,
        "avalanches": int(trace.force.shape[0]),
        "cracks": cracks,
        "sweeps": sweeps,
        "recomputed": counters.get("recomputed", sweeps * scene.n_grains),
        "blocks_rescanned": counters.get("blocks_rescanned", 0),
        "stop": trace.stop_reason,
        "crack_time": state.crack_time.copy(),
        "sizes": trace.sizes.copy(),
        "force": trace.force.copy(),
    }


def traced_peak(scene: Scene, engine: str = "numba") -> int:
    tracemalloc.start()
    run_once(scene, engine)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def rss_peak(scene: Scene) -> float:
    """Peak RSS (MB) of a fresh interpreter that runs ``scene`` once on the numba backend (warm cache).

    A tiny scene runs first in its own interpreter, through the same ``simulate``
    call: it fills numba's disk cache for these signatures if an edit of the
    kernels emptied it, so that the measured run loads the kernels instead of
    compiling them (LLVM's compile-time memory is not the engine's).
    """
    code = (
        "import resource, sys\n"
        "from granular_crack.scene import Scene\n"
        "from granular_crack.engine import simulate\n"
        "simulate(Scene(width={width}, height={height}, alpha={alpha}, "
        "beta={beta}, seed={seed}, max_avalanches={max_avalanches}))\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    )
    tiny = attrs.evolve(scene, width=20, height=20, max_avalanches=20)
    out = ""
    for run in (tiny, scene):
        fields = {k: getattr(run, k) for k in ("width", "height", "alpha", "beta", "seed", "max_avalanches")}
        out = subprocess.run(
            [sys.executable, "-c", code.format(**fields)], capture_output=True, text=True, check=True
        ).stdout
    return int(out.split()[-1]) / 1024.0


def compile_time() -> dict[str, float]:
    """Cold (empty numba cache) against warm time of the same tiny run, each in a fresh interpreter."""
    code = (
        "import time\n"
        "t0 = time.perf_counter()\n"
        "from granular_crack.scene import Scene\n"
        "from granular_crack.engine import simulate\n"
        "t1 = time.perf_counter()\n"
        "simulate(Scene(width=20, height=20, alpha=0.9, beta=0.25, seed=1, max_avalanches=20))\n"
        "t2 = time.perf_counter()\n"
        "simulate(Scene(width=20, height=20, alpha=0.9, beta=0.25, seed=1, max_avalanches=20))\n"
        "t3 = time.perf_counter()\n"
        "print(t1 - t0, t2 - t1, t3 - t2)\n"
    )
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as cache:
        for label in ("cold", "warm"):
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            res = subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
            )
            imp, first, again = map(float, res.stdout.split())
            out[f"{label}_import"] = imp
            out[f"{label}_first_run"] = first
            out[f"{label}_second_run"] = again
    return out


def measure(scene: Scene, repeats: int, engine: str = "numba") -> dict[str, Any]:
    runs = [run_once(scene, engine) for _ in range(repeats)]
    last = runs[-1]
    for other in runs[:-1]:
        assert np.array_equal(other["crack_time"], last["crack_time"]), "runs differ"
    row = {k: last[k] for k in ("avalanches", "cracks", "sweeps", "recomputed", "blocks_rescanned", "stop")}
    row["wall"] = statistics.median(r["wall"] for r in runs)
    row["cpu"] = statistics.median(r["cpu"] for r in runs)
    row["walls"] = [r["wall"] for r in runs]
    return row


def fit_exponent(x: list[float], y: list[float]) -> float:
    slope, _ = np.polyfit(np.log(x), np.log(y), 1)
    return float(slope)


def _mb(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def fmt_row(name: str, scene: Scene, r: dict[str, Any]) -> str:
    return (
        f"| {name} | {scene.width} x {scene.height} | {r['avalanches']} | {r['cracks']} | "
        f"{r['wall']:.3f} | {r['cpu']:.3f} | {_mb(r.get('traced_mb'), 1)} | "
        f"{_mb(r.get('rss_mb'), 0)} | {r['avalanches'] / r['wall']:.0f} | "
        f"{r['cracks'] / r['wall']:.0f} | {r['recomputed'] / max(r['cracks'], 1):.0f} | "
        f"{r['recomputed'] / max(r['sweeps'], 1) / scene.n_grains:.3f} |"
    )


HEADER = (
    "| scene | L x H | avalanches | cracks | wall s (median) | cpu s | traced MB | rss MB | "
    "avalanches/s | cracks/s | recomputed / crack | recomputed / sweep / N |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="small versions of every scene")
    parser.add_argument("--repeats", type=int, default=None, help="warm runs per scene (default 5, quick 3)")
    parser.add_argument("--reference-avalanches", type=int, default=None, help="default 300, quick 50")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = parser.parse_args()
    started = time.perf_counter()
    repeats = args.repeats or (3 if args.quick else 5)
    ref_av = args.reference_avalanches or (50 if args.quick else 300)
    report: dict[str, Any] = {
        "command": " ".join([".venv/bin/python", "benchmarks/run.py", *sys.argv[1:]]),
        "machine": {
            "nproc": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "numpy": np.__version__,
        },
    }
    try:
        import numba

        report["machine"]["numba"] = numba.__version__
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines()
        report["machine"]["lscpu"] = [
            ln
            for ln in lscpu
            if ln.split(":")[0] in ("Model name", "CPU(s)", "L2 cache", "L3 cache", "Thread(s) per core")
        ]
    except Exception:
        pass
    print(f"# benchmarks/run.py {'--quick' if args.quick else ''}  ({time.strftime('%Y-%m-%d %H:%M:%S %Z')})")
    print(f"machine: {report['machine']}\n")

    # Warm the compiled kernels (cache or compile) before anything is timed.
    run_once(paper(20, 20, 20), "numba")
    run_once(paper(20, 20, 20), "numba-full")

    report["compile"] = compile_time()
    c = report["compile"]
    print(
        f"compile: cold first run {c['cold_first_run']:.2f} s against warm first run "
        f"{c['warm_first_run']:.2f} s (tiny scene; the difference is compilation): "
        f"{c['cold_first_run'] - c['warm_first_run']:.2f} s; import {c['cold_import']:.2f} s\n"
    )

    print("## Scenes (numba backend, incremental kernel)\n")
    print(HEADER)
    report["scenes"] = {}
    for name, scene in scenes(args.quick).items():
        r = measure(scene, 1 if name == "paper-200-full" and not args.quick else repeats)
        r["traced_mb"] = traced_peak(scene) / 2**20
        r["rss_mb"] = rss_peak(scene)
        report["scenes"][name] = r
        print(fmt_row(name, scene, r), flush=True)

    print("\n## paper-500 on three engines, in this process\n")
    scene = scenes(args.quick)["paper-500"]
    inc = report["scenes"]["paper-500"]
    full = measure(scene, max(1, repeats // 2), "numba-full")  # slow: fewer repeats
    prefix = {e: run_once(scene, e, limit=ref_av) for e in ("numba", "numba-full", "reference")}
    same = all(
        np.array_equal(prefix[e]["crack_time"], prefix["numba"]["crack_time"])
        and np.array_equal(prefix[e]["sizes"], prefix["numba"]["sizes"])
        for e in prefix
    )
    ref_per_sweep = prefix["reference"]["wall"] / prefix["reference"]["sweeps"]
    ref_extrapolated = ref_per_sweep * inc["sweeps"]
    ref_whole = None
    if not args.quick:
        ref_run = run_once(scene, "reference")
        assert np.array_equal(ref_run["crack_time"], run_once(scene, "numba")["crack_time"])
        ref_whole = ref_run["wall"]
    report["paper500"] = {
        "incremental_wall": inc["wall"],
        "full_wall": full["wall"],
        "full_walls": full["walls"],
        "prefix_avalanches": ref_av,
        "prefix_wall": {e: prefix[e]["wall"] for e in prefix},
        "prefix_sweeps": prefix["numba"]["sweeps"],
        "reference_extrapolated": ref_extrapolated,
        "reference_whole": ref_whole,
        "reference_over_incremental": None if ref_whole is None else ref_whole / inc["wall"],
        "identical_on_prefix": same,
        "full_over_incremental": full["wall"] / inc["wall"],
        "reference_over_incremental_extrapolated": ref_extrapolated / inc["wall"],
        "reference_over_incremental_prefix": prefix["reference"]["wall"] / prefix["numba"]["wall"],
        "full_over_incremental_prefix": prefix["numba-full"]["wall"] / prefix["numba"]["wall"],
    }
    p = report["paper500"]
    n_full = max(1, repeats // 2)
    print(f"| engine | whole run (s) | first {ref_av} avalanches (s) |")
    print("|---|---|---|")
    print(
        f"| numba, incremental (default) | {inc['wall']:.3f} (median of {repeats}) | "
        f"{prefix['numba']['wall']:.3f} |"
    )
    print(
        f"| numba, full recomputation | {full['wall']:.3f} (median of {n_full}) | "
        f"{prefix['numba-full']['wall']:.3f} |"
    )
    if ref_whole is None:
        whole = (
            f"{ref_extrapolated:.1f} (extrapolated: {ref_per_sweep * 1e3:.2f} ms/sweep x "
            f"{inc['sweeps']} sweeps)"
        )
    else:
        whole = f"{ref_whole:.1f} (one run, identical crack times)"
    print(f"| reference | {whole} | {prefix['reference']['wall']:.3f} |")
    print(f"\nidentical crack times and sizes on the prefix: {same}")
    measured = "" if ref_whole is None else f"{p['reference_over_incremental']:.0f} (whole run), "
    print(
        f"ratios: full / incremental = {p['full_over_incremental']:.1f} (whole run), "
        f"{p['full_over_incremental_prefix']:.1f} (prefix); reference / incremental = {measured}"
        f"{p['reference_over_incremental_prefix']:.0f} (prefix), "
        f"{p['reference_over_incremental_extrapolated']:.0f} (prefix time per sweep x whole run's sweeps)"
    )

    print("\n## Size series (L x L, alpha 0.9, beta 0.25, seed 1, 1000 avalanches)\n")
    print(HEADER)
    series = []
    for size in size_series(args.quick):
        s = paper(size, size, 1000)
        r = measure(s, repeats)
        series.append((size, r))
        print(fmt_row(f"L={size}", s, r), flush=True)
    sizes = [float(L) for L, _ in series]
    t_crack = [r["wall"] / r["cracks"] for _, r in series]
    rec_crack = [r["recomputed"] / r["cracks"] for _, r in series]
    report["series"] = {str(L): r for L, r in series}
    report["series_fit"] = {
        "time_per_crack_exponent": fit_exponent(sizes, t_crack),
        "recomputed_per_crack_exponent": fit_exponent(sizes, rec_crack),
        "time_exponent": fit_exponent(sizes, [r["wall"] for _, r in series]),
    }
    f = report["series_fit"]
    listed = ", ".join(str(int(x)) for x in sizes)
    print(
        f"\nfit over L = {listed}: time per crack ~ L^{f['time_per_crack_exponent']:.2f}, "
        f"grains recomputed per crack ~ L^{f['recomputed_per_crack_exponent']:.2f}, "
        f"time for 1000 avalanches ~ L^{f['time_exponent']:.2f} "
        "(a cone reaching the bottom of an L x L pile has ~ L^1.5 grains; the whole field L^2)"
    )
    print("\n## Small alpha: f driven towards underflow (200 x 200, beta 0.25, until all cracked)\n")
    print("| alpha | avalanches | wall s (median) | grains recomputed | ns per recomputed grain |")
    print("|---|---|---|---|---|")
    report["small_alpha"] = {}
    side = 100 if args.quick else 200
    for alpha in (0.5, 1e-3, 1e-12):
        s = Scene(width=side, height=side, alpha=alpha, beta=0.25, seed=1)
        r = measure(s, repeats)
        report["small_alpha"][str(alpha)] = r
        per = r["wall"] / r["recomputed"] * 1e9
        line = f"| {alpha:g} | {r['avalanches']} | {r['wall']:.3f} | {r['recomputed']} | {per:.2f} |"
        print(line, flush=True)
    report["elapsed_s"] = time.perf_counter() - started
    print(f"\n(this benchmark took {report['elapsed_s']:.0f} s)")
    if args.json:
        for section in ("scenes", "series", "small_alpha"):
            for r in report[section].values():
                for k in ("crack_time", "sizes", "force"):
                    r.pop(k, None)
        args.json.write_text(json.dumps(report, indent=2, default=str))


if __name__ == "__main__":
    main()
