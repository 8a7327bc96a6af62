"""Speed against accuracy: every knob setting against the exact default, on the same scenes.

    .venv/bin/python benchmarks/tradeoffs.py            # writes out/tradeoffs/tradeoffs.table.md and .png
    .venv/bin/python benchmarks/tradeoffs.py --docs     # refreshes docs/tradeoffs.table.md and .png
    .venv/bin/python benchmarks/tradeoffs.py --quick    # smaller, prints only

Scene: the paper's 200 x 200 pile (alpha 0.9, beta 0.25), 5000 avalanches,
seeds 1..4 (``--seeds``). For each setting (``tolerance``, ``recompute_every``,
``precision``, ``force_step``)
and seed it records the wall time, ``F_av`` over avalanches 1001..5000, the
avalanche sizes of that window (pooled over seeds for ``tau``), the first
avalanche whose size, trigger or force differs from the exact run, and,
for the final pile, the largest error of the kept stress field against a
fresh exact recomputation (relative to the largest stress) and the worst
row-total (conservation) error.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from granular_crack.analysis import fit_power_law
from granular_crack.components import build
from granular_crack.engine import initial_state, numba_backend
from granular_crack.engine.trace import Limits
from granular_crack.scene import Scene

ROOT = Path(__file__).resolve().parent.parent

# (label, tolerance, recompute_every, precision, force_step)
SETTINGS: list[tuple[str, float, int | None, str, float]] = [
    ("exact (default)", 0.0, None, "float64", 0.0),
    ("recompute_every=10", 0.0, 10, "float64", 0.0),
    ("tolerance=1e-9", 1e-9, None, "float64", 0.0),
    ("tolerance=1e-6", 1e-6, None, "float64", 0.0),
    ("tolerance=1e-6, recompute_every=20", 1e-6, 20, "float64", 0.0),
    ("tolerance=1e-4", 1e-4, None, "float64", 0.0),
    ("tolerance=1e-4, recompute_every=20", 1e-4, 20, "float64", 0.0),
    ("tolerance=1e-3", 1e-3, None, "float64", 0.0),
    ("tolerance=1e-3, recompute_every=20", 1e-3, 20, "float64", 0.0),
    ("precision=float32", 0.0, None, "float32", 0.0),
    ("precision=float32, tolerance=1e-6", 1e-6, None, "float32", 0.0),
    ("precision=float32, tolerance=1e-4", 1e-4, None, "float32", 0.0),
    ("force_step=1e-3", 0.0, None, "float64", 1e-3),
    ("force_step=1e-2", 0.0, None, "float64", 1e-2),
]


def one_run(
    scene: Scene, tolerance: float, recompute_every: int | None, precision: str, force_step: float = 0.0
) -> dict[str, Any]:
    components = build(scene)
    state, stream = initial_state(scene, components)
    limits = Limits(scene.max_avalanches, None)
    counters: dict[str, int] = {}
    start = time.perf_counter()
    trace = numba_backend.run(
        state, stream, components.crack, components.loading, limits,
        tolerance=tolerance, recompute_every=recompute_every, precision=precision,
        force_step=force_step, counters=counters,
    )  # fmt: skip
    wall = time.perf_counter() - start
    kept = state.stress.copy()
    exact = np.empty_like(kept)
    numba_backend.initial_field(state.graph, state.f, state.share, exact)
    rows = kept.reshape(state.graph.shape).sum(axis=1)
    total = float(state.f.sum())
    return {
        "wall": wall,
        "recomputed": counters["recomputed"],
        "force": trace.force.copy(),
        "sizes": trace.sizes.copy(),
        "trigger": trace.trigger.copy(),
        "field_error": float(np.abs(kept - exact).max() / np.abs(exact).max()),
        "row_error": float(np.abs(rows - total).max() / total) if total > 0 else 0.0,
    }


def first_difference(a: dict[str, Any], b: dict[str, Any]) -> tuple[int | None, float]:
    """The first avalanche (1-based) whose size or trigger differs (None if none does), and the
    largest relative force difference before it (forces of an approximate run are never exact)."""
    n = min(len(a["sizes"]), len(b["sizes"]))
    differs = (a["sizes"][:n] != b["sizes"][:n]) | (a["trigger"][:n] != b["trigger"][:n])
    idx = np.flatnonzero(differs)
    first = int(idx[0]) + 1 if idx.size else (None if len(a["sizes"]) == len(b["sizes"]) else n + 1)
    upto = (first - 1) if first is not None else n
    dev = np.abs(a["force"][:upto] - b["force"][:upto]) / np.abs(b["force"][:upto])
    return first, float(dev.max()) if upto > 0 else 0.0


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="100 x 100, 2000 avalanches, 2 seeds; no files")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per setting and seed (median)")
    parser.add_argument(
        "--out", type=Path, default=ROOT / "out" / "tradeoffs", help="folder of the table and the figure"
    )
    parser.add_argument(
        "--docs", action="store_true", help="write them into docs/ instead (what docs/tradeoffs.md shows)"
    )
    args = parser.parse_args()
    out = ROOT / "docs" if args.docs else args.out
    side, avalanches, window = (100, 2000, 500) if args.quick else (200, 5000, 1000)
    seeds = list(range(1, (2 if args.quick else args.seeds) + 1))
    scenes = [
        Scene(width=side, height=side, alpha=0.9, beta=0.25, seed=s, max_avalanches=avalanches) for s in seeds
    ]
    for precision in ("float64", "float32"):  # compile or load the kernels
        one_run(Scene(width=20, height=20, alpha=0.9, beta=0.25, max_avalanches=20), 1e-6, 5, precision)
    results: dict[str, list[dict[str, Any]]] = {}
    for label, tol, every, precision, step in SETTINGS:
        runs = []
        for scene in scenes:
            timed = [one_run(scene, tol, every, precision, step) for _ in range(args.repeats)]
            best = timed[-1]
            best["wall"] = statistics.median(r["wall"] for r in timed)
            runs.append(best)
        results[label] = runs
        print(f"{label}: {sum(r['wall'] for r in runs):.2f} s", file=sys.stderr, flush=True)

    exact = results[SETTINGS[0][0]]
    exact_wall = sum(r["wall"] for r in exact)
    rows = []
    for label, *_ in SETTINGS:
        runs = results[label]
        wall = sum(r["wall"] for r in runs)
        f_av = np.array([r["force"][window:].mean() for r in runs])
        sizes = np.concatenate([r["sizes"][window:] for r in runs])
        fit = fit_power_law(sizes, n_boot=100, seed=0)
        diffs = [first_difference(r, e) for r, e in zip(runs, exact, strict=True)]
        firsts = [d[0] for d in diffs]
        rows.append(
            {
                "label": label,
                "wall": wall,
                "speedup": exact_wall / wall,
                "recomputed": sum(r["recomputed"] for r in runs),
                "f_av": float(f_av.mean()),
                "f_av_err": float(f_av.std(ddof=1) / np.sqrt(len(f_av))) if len(f_av) > 1 else float("nan"),
                "f_av_diff": float(np.mean(f_av - np.array([e["force"][window:].mean() for e in exact]))),
                "tau": fit.tau,
                "tau_sigma": fit.boot_std if np.isfinite(fit.boot_std) else fit.sigma,
                "x_min": fit.x_min,
                "first": firsts,
                "force_dev": max(d[1] for d in diffs),
                "field_error": max(r["field_error"] for r in runs),
                "row_error": max(r["row_error"] for r in runs),
            }
        )
    base = rows[0]
    lines = [
        "| setting | wall s (all seeds) | speed-up | grains recomputed | F_av (± s.e. over seeds) | "
        "F_av - exact | tau (± bootstrap s.d.) | first avalanche with another size or trigger, per seed | "
        "max rel. force error before it | max field error | max row-total error |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        firsts = ", ".join("none" if x is None else str(x) for x in r["first"])
        lines.append(
            f"| {r['label']} | {r['wall']:.2f} | {r['speedup']:.2f} | {r['recomputed']:.3g} | "
            f"{r['f_av']:.5f} ± {r['f_av_err']:.5f} | {r['f_av_diff']:+.2e} | "
            f"{r['tau']:.3f} ± {r['tau_sigma']:.3f} (x_min {r['x_min']}) | {firsts} | "
            f"{r['force_dev']:.1e} | {r['field_error']:.1e} | {r['row_error']:.1e} |"
        )
    table = "\n".join(lines)
    print(table)
    if args.quick:
        return
    out.mkdir(parents=True, exist_ok=True)
    png = out / "tradeoffs.png"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for r in rows[1:]:
        err = abs(r["f_av_diff"]) / base["f_av"]
        ax[0].scatter(max(err, 1e-12), r["speedup"])
        ax[0].annotate(r["label"], (max(err, 1e-12), r["speedup"]), fontsize=7, xytext=(3, 3),
                       textcoords="offset points")  # fmt: skip
        dtau = abs(r["tau"] - base["tau"])
        ax[1].scatter(max(dtau, 1e-6), r["speedup"])
        ax[1].annotate(r["label"], (max(dtau, 1e-6), r["speedup"]), fontsize=7, xytext=(3, 3),
                       textcoords="offset points")  # fmt: skip
    ax[0].axvline(base["f_av_err"] / base["f_av"], color="grey", ls="--", lw=1, label="exact F_av s.e.")
    ax[1].axvline(base["tau_sigma"], color="grey", ls="--", lw=1, label="exact tau s.d.")
    for a, xl in zip(ax, ("|F_av - exact| / F_av", "|tau - exact tau|"), strict=True):
        a.set_xscale("log")
        a.set_xlabel(xl + " (exact results plotted at the left edge)")
        a.set_ylabel("speed-up over exact")
        a.legend(fontsize=8)
    fig.suptitle(
        f"{side} x {side}, alpha 0.9, beta 0.25, {avalanches} avalanches, seeds {seeds[0]}..{seeds[-1]}"
    )
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    report = {
        "table": table,
        "machine": f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
        f"python {platform.python_version()}",
        "when": time.strftime("%Y-%m-%d %H:%M %Z"),
        "exact_f_av": base["f_av"],
        "exact_f_av_err": base["f_av_err"],
        "exact_tau": base["tau"],
        "exact_tau_sigma": base["tau_sigma"],
    }
    command = " ".join([".venv/bin/python", "benchmarks/tradeoffs.py", *sys.argv[1:]])
    (out / "tradeoffs.table.md").write_text(
        f"<!-- generated by: {command} ({report['when']}, {report['machine']}) -->\n\n{table}\n"
    )
    print(
        f"\nwrote {png} and {out / 'tradeoffs.table.md'}; exact F_av {base['f_av']:.5f} ± "
        f"{base['f_av_err']:.5f}, tau {base['tau']:.3f} ± {base['tau_sigma']:.3f}"
    )


if __name__ == "__main__":
    main()
