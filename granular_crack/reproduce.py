"""The paper's figures and numbers, regenerated: ``granular-crack reproduce``.

Every figure of F. Slanina's "Cracking Piles of Brittle Grains" comes from a
named *experiment* (a scene); each run is kept as an HDF5 run file in a cache
folder and reused while its scene and the package version are unchanged.
:func:`reproduce` draws the figures as PNG files, measures the paper's
numbers (``F_av`` per ``beta``, ``nu_max``, ``tau`` with its interval, the
oscillation measure, the force changes, morphology) and can write them,
beside the paper's claims, as ``docs/reproduction.md``.

``size_scale`` and ``time_scale`` shrink lattices and avalanche counts (and
the paper's time windows with them) for quick checks; the document says
which scales made it.
"""

from __future__ import annotations

import datetime as _dt
import itertools
import math
import os
import platform
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import attrs
import numpy as np

from granular_crack import analysis as an
from granular_crack._version import __version__
from granular_crack.analysis.force import fit_exponential
from granular_crack.analysis.powerlaw import PAPER_WINDOWS
from granular_crack.result import Result
from granular_crack.scene import Scene

SEED = 1
#: beta values of the F_av(beta) measurement (200 x 200, alpha 0.9).
BETAS = (0.1, 0.25, 0.5, 0.75, 1.0)
#: Runs that measure nu_max go on until this cracked fraction.
NU_END = 0.99
#: Further seeds of the headline runs, for the spread of tau, F_av and nu_max over samples.
EXTRA_SEEDS = (2, 3, 4, 5)
#: Ranges of nu in which the oscillation measure is compared (the paper: pronounced at small nu).
OSC_NU_RANGES = ((0.0, 0.3), (0.3, 0.6), (0.6, 0.9))


@attrs.frozen
class Experiment:
    """A named run: the scene and what it is for."""

    name: str
    scene: Scene
    purpose: str


def experiments(size_scale: float = 1.0, time_scale: float = 1.0) -> dict[str, Experiment]:
    """The runs behind the paper's figures and numbers, by name."""

    def size(n: int) -> int:
        return max(30, round(n * size_scale))

    def steps(n: int) -> int:
        return max(20, round(n * time_scale))

    def scene(
        l_h: int, alpha: float, beta: float, avalanches: int | None, seed: int = SEED, nu_end: float = NU_END
    ) -> Scene:
        return Scene(
            width=size(l_h),
            height=size(l_h),
            alpha=alpha,
            beta=beta,
            seed=seed,
            max_avalanches=steps(avalanches) if avalanches else None,
            max_cracked_fraction=None if avalanches else nu_end,
        )

    out = [
        Experiment("m-9-25", scene(500, 0.9, 0.25, 5000), "morphology (Fig. 1), P^>(s) and tau (Fig. 7)"),
        Experiment("m-9-5", scene(500, 0.9, 0.5, 5000), "morphology (Fig. 2)"),
        Experiment("m-9-1", scene(500, 0.9, 0.1, 5000), "morphology (Fig. 3)"),
        Experiment("m-5-5", scene(500, 0.5, 0.5, 10000), "morphology (Fig. 4)"),
        Experiment("a-9-100", scene(500, 0.9, 1.0, 5000), "P^>(s) at beta = 1 (near-exponential)"),
        Experiment("f-1-25", scene(200, 0.1, 0.25, None), "F and nu (Fig. 6), oscillations, nu_max"),
        Experiment("f-3-25", scene(200, 0.3, 0.25, None), "oscillations gone at alpha = 0.3, nu_max"),
    ]
    for beta in BETAS:
        tag = f"f-9-{round(beta * 100)}"
        purpose = "F_av(beta), nu_max" + (", F and nu (Fig. 5), force changes" if beta == 0.25 else "")
        out.append(Experiment(tag, scene(200, 0.9, beta, None), purpose))
    for seed in EXTRA_SEEDS:
        out.append(Experiment(f"m-9-25-s{seed}", scene(500, 0.9, 0.25, 5000, seed), "tau over seeds"))
        out.append(
            Experiment(f"f-9-25-s{seed}", scene(200, 0.9, 0.25, None, seed), "F_av, nu_max over seeds")
        )
        for alpha in (0.1, 0.3):
            out.append(
                Experiment(
                    f"o-{round(alpha * 10)}-25-s{seed}",
                    scene(200, alpha, 0.25, None, seed, nu_end=0.3),
                    "oscillation measure over seeds",
                )
            )
    return {e.name: e for e in out}


def run_experiment(
    exp: Experiment, runs_dir: Path, *, fresh: bool = False, quiet: bool = True, ran: list[str] | None = None
) -> Result:
    """The experiment's result: from the cache if its scene and version match, else run and cache it.

    ``ran``, if given, gets the experiment's name appended when it was run (not reused).
    """
    from granular_crack.engine import simulate
    from granular_crack.io import load, save

    path = runs_dir / f"{exp.name}.h5"
    if path.exists() and not fresh:
        try:
            cached = load(path)
        except (OSError, ValueError, KeyError):
            cached = None
        if cached is not None and cached.scene == exp.scene and cached.version == __version__:
            return cached
    if not quiet:
        s = exp.scene
        print(f"running {exp.name}: {s.width} x {s.height}, alpha={s.alpha}, beta={s.beta} ...", flush=True)
    result = simulate(exp.scene)
    if ran is not None:
        ran.append(exp.name)
    runs_dir.mkdir(parents=True, exist_ok=True)
    save(result, path)
    return result


class Runs:
    """Lazy access to the experiments' results (each run at most once)."""

    def __init__(self, exps: dict[str, Experiment], runs_dir: Path, *, fresh: bool, quiet: bool) -> None:
        self.exps = exps
        self.runs_dir = runs_dir
        self.fresh = fresh
        self.quiet = quiet
        self._done: dict[str, Result] = {}
        self.ran: list[str] = []

    def __getitem__(self, name: str) -> Result:
        if name not in self._done:
            self._done[name] = run_experiment(
                self.exps[name], self.runs_dir, fresh=self.fresh, quiet=self.quiet, ran=self.ran
            )
        return self._done[name]


# --- the figures ------------------------------------------------------------------


@attrs.frozen
class Figure:
    """A figure to draw: its file name, the paper's caption and how to draw it."""

    name: str
    caption: str
    draw: Callable[[Runs, dict[str, Any]], Any]
    paper: bool = True


def _window(r: Result) -> an.StationaryWindow:
    # A reduced run may have no window free of drift: take the band's and let the verdicts say so.
    return an.stationary_window(r.force, r.cracked_fraction, check=False)


def _paper_edges(time_scale: float) -> list[int]:
    return [round(e * time_scale) for e in PAPER_WINDOWS]


def _draw_morph(name: str) -> Callable[[Runs, dict[str, Any]], Any]:
    def draw(runs: Runs, _ctx: dict[str, Any]) -> Any:
        from granular_crack.figures import morphology_figure

        return morphology_figure(runs[name])

    return draw


def _draw_force(name: str) -> Callable[[Runs, dict[str, Any]], Any]:
    def draw(runs: Runs, ctx: dict[str, Any]) -> Any:
        from granular_crack.figures import _plt, force_figure

        r = runs[name]
        zoom = round(5000 * ctx["time_scale"])
        if r.n_avalanches <= zoom:
            return force_figure(r, window=_window(r))
        # The whole run (to nu = 0.99), and its first 5000 avalanches as the paper shows them.
        fig, (whole, first) = _plt().subplots(2, 1, figsize=(8, 7), layout="constrained")
        force_figure(r, whole, window=_window(r))
        force_figure(r, first, window=_window(r), t_max=zoom)
        return fig

    return draw


def _draw_aval(name: str) -> Callable[[Runs, dict[str, Any]], Any]:
    def draw(runs: Runs, ctx: dict[str, Any]) -> Any:
        from granular_crack.figures import avalanche_figure

        r = runs[name]
        edges = _paper_edges(ctx["time_scale"])
        fit = an.fit_power_law(r.sizes[edges[-2] : edges[-1]], n_boot=ctx["n_boot"], seed=SEED)
        return avalanche_figure(r, edges=edges, fit=fit)

    return draw


def _draw_fav(runs: Runs, _ctx: dict[str, Any]) -> Any:
    from granular_crack.figures import _axes

    fig, ax = _axes(None, (6, 4))
    windows = [_window(runs[f"f-9-{round(b * 100)}"]) for b in BETAS]
    ax.errorbar(
        BETAS,
        [w.force_mean for w in windows],
        yerr=[w.force_err for w in windows],
        fmt="o-",
        color="k",
        capsize=3,
        label="measured (stationary window)",
    )
    ax.plot([0.1, 0.25, 1.0], [0.6, 0.55, 0.3], "s", color="tab:red", label="paper")
    ax.set_xlabel("beta")
    ax.set_ylabel("F_av")
    ax.set_ylim(0, 0.8)
    ax.legend(fontsize=8)
    ax.set_title("stationary force against disorder, 200 x 200, alpha = 0.9", fontsize=9)
    return fig


def _draw_changes(runs: Runs, _ctx: dict[str, Any]) -> Any:
    from granular_crack.figures import force_changes_figure

    r = runs["f-9-25"]
    w = _window(r)
    return force_changes_figure(r, (w.start, w.stop))


def _draw_osc(runs: Runs, _ctx: dict[str, Any]) -> Any:
    from granular_crack.figures import _plt

    plt = _plt()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), layout="constrained")
    for name, alpha in (("f-1-25", 0.1), ("f-3-25", 0.3), ("f-9-25", 0.9)):
        r = runs[name]
        o = an.oscillation(r.force, r.cracked_fraction)
        t = np.arange(1, r.n_avalanches + 1)
        lo, hi = o.window
        top.plot(t[lo - 1 : hi], r.force[lo - 1 : hi], lw=0.5, label=f"alpha = {alpha}")
        bottom.plot(
            o.acf,
            lw=1,
            label=f"alpha = {alpha}: measure {o.measure:.4f} (peak {o.strength:.2f} "
            f"at lag {o.period}, amplitude {o.amplitude:.3f})",
        )
    top.set_xlabel("t (avalanches), nu <= 0.3")
    top.set_ylabel("F")
    top.legend(fontsize=8)
    bottom.axhline(0, color="k", lw=0.5)
    bottom.set_xlabel("lag (avalanches)")
    bottom.set_ylabel("autocorrelation of detrended F")
    bottom.legend(fontsize=8)
    return fig


def _draw_depth(runs: Runs, _ctx: dict[str, Any]) -> Any:
    from granular_crack.figures import depth_figure

    names = {
        "alpha 0.9, beta 0.25": "m-9-25",
        "alpha 0.9, beta 0.5": "m-9-5",
        "alpha 0.9, beta 0.1": "m-9-1",
        "alpha 0.5, beta 0.5": "m-5-5",
    }
    return depth_figure({k: runs[v] for k, v in names.items()})


def _draw_clusters(runs: Runs, _ctx: dict[str, Any]) -> Any:
    from granular_crack.figures import cluster_figure

    names = {"beta 0.1": "m-9-1", "beta 0.25": "m-9-25", "beta 0.5": "m-9-5"}
    return cluster_figure({k: runs[v] for k, v in names.items()})


FIGURES: dict[str, Figure] = {
    f.name: f
    for f in [
        Figure(
            "morph-9-25",
            "Morphology, L = H = 500, 5000 steps, alpha = 0.9, beta = 0.25 (Fig. 1)",
            _draw_morph("m-9-25"),
        ),
        Figure(
            "morph-9-5",
            "Morphology, 500 x 500, 5000 steps, alpha = 0.9, beta = 0.5 (Fig. 2)",
            _draw_morph("m-9-5"),
        ),
        Figure(
            "morph-9-1",
            "Morphology, 500 x 500, 5000 steps, alpha = 0.9, beta = 0.1 (Fig. 3)",
            _draw_morph("m-9-1"),
        ),
        Figure(
            "morph-5-5",
            "Morphology, 500 x 500, 10000 steps, alpha = 0.5, beta = 0.5 (Fig. 4)",
            _draw_morph("m-5-5"),
        ),
        Figure(
            "force-9-25",
            "F (full) and nu (dashed), 200 x 200, alpha = 0.9, beta = 0.25 (Fig. 5)",
            _draw_force("f-9-25"),
        ),
        Figure(
            "force-1-25",
            "F (full) and nu (dashed), 200 x 200, alpha = 0.1, beta = 0.25 (Fig. 6)",
            _draw_force("f-1-25"),
        ),
        Figure(
            "aval-9-25",
            "P^>(s) in (0,100], (100,300], (300,1000], (1000,5000], 500 x 500, "
            "alpha = 0.9, beta = 0.25 (Fig. 7)",
            _draw_aval("m-9-25"),
        ),
        Figure(
            "aval-9-100",
            "P^>(s) as Fig. 7 at beta = 1 (text: near-exponential)",
            _draw_aval("a-9-100"),
            paper=False,
        ),
        Figure("fav-beta", "F_av against beta (text)", _draw_fav, paper=False),
        Figure(
            "force-changes",
            "Upward and downward force changes (text: upward exponential)",
            _draw_changes,
            paper=False,
        ),
        Figure("oscillations", "Force oscillations at alpha = 0.1, 0.3, 0.9 (text)", _draw_osc, paper=False),
        Figure(
            "depth",
            "Depth profile of cracks (text: brittle at the top, ductile in the bulk)",
            _draw_depth,
            paper=False,
        ),
        Figure(
            "clusters",
            "Cluster sizes against beta (text: smaller beta, larger clusters)",
            _draw_clusters,
            paper=False,
        ),
    ]
}


# --- the numbers --------------------------------------------------------------------


def measure(runs: Runs, *, time_scale: float = 1.0, n_boot: int = 200) -> dict[str, Any]:
    """The paper's numbers, measured on the experiments' runs."""
    out: dict[str, Any] = {}
    lo1000, hi5000 = round(1000 * time_scale), round(5000 * time_scale)
    fav = {}
    for beta in BETAS:
        r = runs[f"f-9-{round(beta * 100)}"]
        w = _window(r)
        fixed = r.force[lo1000 : min(hi5000, r.n_avalanches)]
        fav[beta] = {
            "window": w,
            "paper_window_mean": float(fixed.mean()) if fixed.size else float("nan"),
            "paper_window_std": float(fixed.std()) if fixed.size else float("nan"),
            "n_avalanches": r.n_avalanches,
        }
    out["fav"] = fav
    out["nu_max"] = {
        alpha: _window(runs[name]) for alpha, name in ((0.1, "f-1-25"), (0.3, "f-3-25"), (0.9, "f-9-25"))
    }
    taus = {}
    for name in ("m-9-25", "a-9-100"):
        r = runs[name]
        edges = _paper_edges(time_scale)
        per_window = {}
        for lo, hi in itertools.pairwise(edges):
            part = r.sizes[lo:hi]
            if part.size >= 60:
                boots = n_boot if (lo, hi) == (edges[-2], edges[-1]) else 0
                per_window[(lo, hi)] = an.fit_power_law(part, n_boot=boots, seed=SEED, min_tail=50)
        stationary = r.sizes[edges[-2] : edges[-1]]
        taus[name] = {
            "fits": per_window,
            "exponential": fit_exponential(stationary.astype(float)),
            "vs_exponential": an.compare_tail(stationary, 1),
            "vs_exponential_tail": (
                an.compare_tail(stationary, per_window[(edges[-2], edges[-1])].x_min)
                if (edges[-2], edges[-1]) in per_window
                else None
            ),
            "mean_size": float(stationary.mean()) if stationary.size else float("nan"),
            "max_size": int(stationary.max()) if stationary.size else 0,
        }
    out["tau"] = taus
    out["oscillation"] = {
        alpha: an.oscillation(runs[name].force, runs[name].cracked_fraction)
        for alpha, name in ((0.1, "f-1-25"), (0.3, "f-3-25"), (0.9, "f-9-25"))
    }
    by_nu: dict[tuple[float, float], dict[float, an.Oscillation | None]] = {}
    for nu_range in OSC_NU_RANGES:
        by_nu[nu_range] = {}
        for alpha, name in ((0.1, "f-1-25"), (0.3, "f-3-25")):
            try:
                by_nu[nu_range][alpha] = an.oscillation(
                    runs[name].force, runs[name].cracked_fraction, nu_range=nu_range
                )
            except ValueError:
                by_nu[nu_range][alpha] = None
    out["oscillation_by_nu"] = by_nu
    r = runs["f-9-25"]
    w = out["nu_max"][0.9]
    out["changes"] = an.force_changes(r.force, (w.start, w.stop))
    out["morphology"] = {name: an.morphology(runs[name]) for name in ("m-9-1", "m-9-25", "m-9-5", "m-5-5")}
    out["early_sizes"] = {}
    r = runs["m-9-25"]
    edges = _paper_edges(time_scale)
    for lo, hi in itertools.pairwise(edges[:3]):
        part = r.sizes[lo:hi]
        out["early_sizes"][(lo, hi)] = {
            "median": float(np.median(part)) if part.size else float("nan"),
            "mean": float(part.mean()) if part.size else float("nan"),
            "share_100_1000": float(((part >= 100) & (part <= 1000)).mean()) if part.size else float("nan"),
        }
    lo, hi = edges[-2], edges[-1]
    spread: dict[str, list[float]] = {
        "tau": [],
        "fav": [],
        "fav_paper_window": [],
        "nu_max": [],
        "osc_1": [],
        "osc_3": [],
        "osc_ratio": [],
    }
    for seed in (SEED, *EXTRA_SEEDS):
        m = runs["m-9-25" if seed == SEED else f"m-9-25-s{seed}"]
        spread["tau"].append(an.fit_power_law(m.sizes[lo:hi], n_boot=0).tau)
        f = runs["f-9-25" if seed == SEED else f"f-9-25-s{seed}"]
        w = _window(f)
        spread["fav"].append(w.force_mean)
        spread["fav_paper_window"].append(float(f.force[lo1000:hi5000].mean()))
        spread["nu_max"].append(w.nu_max)
        o1 = (
            out["oscillation"][0.1]
            if seed == SEED
            else an.oscillation(runs[f"o-1-25-s{seed}"].force, runs[f"o-1-25-s{seed}"].cracked_fraction)
        )
        o3 = (
            out["oscillation"][0.3]
            if seed == SEED
            else an.oscillation(runs[f"o-3-25-s{seed}"].force, runs[f"o-3-25-s{seed}"].cracked_fraction)
        )
        spread["osc_1"].append(o1.measure)
        spread["osc_3"].append(o3.measure)
        spread["osc_ratio"].append(o1.measure / o3.measure if o3.measure else float("nan"))
    out["seeds"] = spread
    return out


# --- the document -------------------------------------------------------------------


def _f(x: float, digits: int = 3) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _verdict(ok: bool | None) -> str:
    return {True: "agrees", False: "differs", None: "see text"}[ok]


def render(
    numbers: dict[str, Any],
    exps: dict[str, Experiment],
    *,
    command: str,
    figures_rel: str,
    drawn: Iterable[str],
    size_scale: float,
    time_scale: float,
    seconds: float,
) -> str:
    """``docs/reproduction.md``: the paper's claims beside the measured numbers."""
    drawn = list(drawn)
    edges = _paper_edges(time_scale)
    lines: list[str] = []
    add = lines.append
    add("# Reproduction of the paper's figures and numbers")
    add("")
    add("<!-- Generated by `granular-crack reproduce`; edit granular_crack/reproduce.py, not this file. -->")
    add("")
    add(
        f"Generated with granular-crack {__version__} on {_dt.date.today().isoformat()} "
        f"(Python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} CPU cores; the runs "
        "use one core each, on the CPU), by"
    )
    add("")
    add("```bash")
    add(command)
    add("```")
    add("")
    made = numbers.get("ran", [])
    if len(made) == len(exps):
        how = f"It ran all {len(exps)} runs below"
    elif not made:
        how = f"It reused all {len(exps)} runs below from its cache (their own wall times are listed)"
    else:
        how = f"It ran {len(made)} of the {len(exps)} runs below and reused the others from its cache"
    add(f"{how}; this took {seconds:.0f} s.")
    if size_scale != 1.0 or time_scale != 1.0:
        add(
            f"**Reduced sizes:** lattices scaled by {size_scale:g} and avalanche counts and time windows by "
            f"{time_scale:g} relative to the paper."
        )
    add(
        f"Each number in the summary is one run (seed {SEED}); its uncertainty is that of the run (batch "
        "means for F_av, bootstrap for tau). The spread over samples, from the same runs with seeds "
        f"{', '.join(str(x) for x in (SEED, *EXTRA_SEEDS))}, is in the section *Over seeds*."
    )
    add("")
    add("## Summary")
    add("")
    add("| claim (paper) | paper | measured | verdict |")
    add("| --- | --- | --- | --- |")
    fav = numbers["fav"]
    w25 = fav[0.25]["window"]
    ok25 = abs(w25.force_mean - 0.55) <= 0.05
    add(
        f"| F_av, 200 x 200, alpha 0.9, beta 0.25, t = 1000..5000 | ~0.55 | "
        f"{_f(fav[0.25]['paper_window_mean'])} over t = 1000..5000; {_f(w25.force_mean)} +- "
        f"{_f(w25.force_err)} over the detected window t = {w25.start}..{w25.stop} | {_verdict(ok25)} |"
    )
    w1, w10 = fav[1.0]["window"], fav[0.1]["window"]
    add(
        f"| F_av at beta = 1 | ~0.3 | {_f(w1.force_mean)} +- {_f(w1.force_err)} | "
        f"{_verdict(abs(w1.force_mean - 0.3) <= 0.05)} |"
    )
    add(
        f"| F_av at beta = 0.1 | ~0.6 | {_f(w10.force_mean)} +- {_f(w10.force_err)} | "
        f"{_verdict(abs(w10.force_mean - 0.6) <= 0.05)} |"
    )
    means = [fav[b]["window"].force_mean for b in BETAS]
    falling = all(a > b for a, b in itertools.pairwise(means))
    add(
        f"| F_av falls with beta | yes | {', '.join(_f(m) for m in means)} for beta = "
        f"{', '.join(f'{b:g}' for b in BETAS)} | {_verdict(falling)} |"
    )
    nm = numbers["nu_max"]
    for alpha, paper in ((0.1, 0.7), (0.9, 0.4)):
        w = nm[alpha]
        bound = " (lower bound: stationary to the end)" if w.reaches_end else ""
        add(
            f"| nu_max at alpha = {alpha:g} | ~{paper} | {_f(w.nu_max, 2)}{bound} | "
            f"{_verdict(abs(w.nu_max - paper) <= 0.1)} |"
        )
    add(
        f"| nu_max larger at alpha = 0.1 than at 0.9 | yes | {_f(nm[0.1].nu_max, 2)} vs "
        f"{_f(nm[0.9].nu_max, 2)} | "
        f"{_verdict(nm[0.1].nu_max > nm[0.9].nu_max)} |"
    )
    tau = numbers["tau"]["m-9-25"]["fits"]
    last = list(tau)[-1] if tau else None
    if last is not None:
        fit = tau[last]
        overlap = fit.ci[0] <= 2.5 and fit.ci[1] >= 2.3
        add(
            f"| tau, 500 x 500, alpha 0.9, beta 0.25, t in ({last[0]}, {last[1]}] | 2.4 +- 0.1 | "
            f"{_f(fit.tau, 2)}, 95 % bootstrap interval [{_f(fit.ci[0], 2)}, {_f(fit.ci[1], 2)}], "
            f"x_min = {fit.x_min}, {fit.n_tail} of {fit.n} avalanches | {_verdict(overlap)} |"
        )
    osc = numbers["oscillation"]
    o1, o3 = osc[0.1], osc[0.3]
    ratio = o1.measure / o3.measure if o3.measure else float("nan")
    add(
        f"| oscillations at alpha = 0.1, gone at 0.3 | yes | measure {_f(o1.measure, 4)} at 0.1 vs "
        f"{_f(o3.measure, 4)} at 0.3 (ratio {_f(ratio, 1)}) "
        f"| {_verdict(o1.measure > 3 * o3.measure and o1.significant)} in amplitude; alpha = 0.3 still "
        f"oscillates regularly (ACF peak {_f(o3.strength, 2)} vs {_f(o1.strength, 2)}) |"
    )
    early = numbers["early_sizes"]
    first = next(iter(early.items()), None)
    if first is not None:
        (lo, hi), v = first
        add(
            f"| early windows: most avalanches about 400 grains | yes | window ({lo}, {hi}]: median "
            f"{_f(v['median'], 0)}, mean {_f(v['mean'], 0)}, {_f(100 * v['share_100_1000'], 0)} % of "
            "them of 100..1000 grains | "
            f"{_verdict(200 <= v['median'] <= 800)} |"
        )
    b1 = numbers["tau"]["a-9-100"]
    b1_fit = list(b1["fits"].values())[-1] if b1["fits"] else None
    v1 = b1["vs_exponential"]
    if b1_fit is not None:
        add(
            f"| beta = 1: near-exponential, not a power law | yes | tau {_f(b1_fit.tau, 2)} "
            f"[{_f(b1_fit.ci[0], 2)}, {_f(b1_fit.ci[1], 2)}] from x_min = {b1_fit.x_min}; largest "
            f"{b1['max_size']} vs {numbers['tau']['m-9-25']['max_size']} at beta 0.25; likelihood ratio "
            f"favours the {v1.favours} (p = {v1.p_value:.2g}) | {_verdict(v1.favours == 'exponential')} |"
        )
    ch = numbers["changes"]
    add(
        f"| upward force changes exponential | yes | KS distance {_f(ch.up_fit.ks)} (p = "
        f"{ch.up_fit.p_value:.2g}); downward: KS {_f(ch.down_fit.ks)} (p = {ch.down_fit.p_value:.2g}) | "
        f"{_verdict(ch.up_fit.ks < 0.05)} |"
    )
    morph = numbers["morphology"]
    w_sizes = [morph[n]["weighted_mean_size"] for n in ("m-9-1", "m-9-25", "m-9-5")]
    add(
        f"| smaller beta: fewer, larger clusters | yes | clusters {morph['m-9-1']['clusters']}, "
        f"{morph['m-9-25']['clusters']}, {morph['m-9-5']['clusters']} and weighted mean size "
        f"{', '.join(_f(x, 0) for x in w_sizes)} for beta = 0.1, 0.25, 0.5 | "
        f"{_verdict(w_sizes[0] > w_sizes[1] > w_sizes[2])} |"
    )
    d9, d5 = morph["m-9-5"]["mean_depth"], morph["m-5-5"]["mean_depth"]
    add(
        f"| smaller alpha: cracks nearer the top | yes | mean crack depth {_f(d5)} at alpha 0.5 vs {_f(d9)} "
        f"at alpha 0.9 (beta 0.5; 0 top, 1 bottom) | {_verdict(d5 < d9)} |"
    )
    add("")
    add(
        "A verdict is mechanical: F_av within 0.05 of the paper's value, nu_max within 0.1, the tau "
        "interval overlapping 2.3..2.5, the oscillation measure at alpha 0.1 above three times that at "
        "0.3, the KS distance of the upward changes below 0.05, the median size in the first window "
        "within 200..800, and the stated orderings."
    )
    add("")
    add(
        "Where a verdict says *differs*, the reading matters: nu_max here is nu at the end of the detected "
        "window (the last point where the smoothed force stays within the tolerance), while the paper "
        "gives a qualitative bound, 'nu < nu_max is sufficient'; the early-window sizes are the medians "
        "of the sizes, while the paper describes the shape of P^>(s). The figures below show both."
    )
    add("")
    small, big = exps["f-9-25"].scene.width, exps["m-9-25"].scene.width
    seeds = numbers["seeds"]
    add("## Over seeds")
    add("")
    add(
        f"The headline numbers for seeds {', '.join(str(x) for x in (SEED, *EXTRA_SEEDS))} "
        f"(tau: {big} x {big}, alpha 0.9, beta 0.25, t in ({edges[-2]}, {edges[-1]}]; F_av and nu_max: "
        f"{small} x {small}, alpha 0.9, beta 0.25; oscillations: {small} x {small}, beta 0.25, nu <= 0.3):"
    )
    add("")
    add("| number | per seed | mean | standard deviation |")
    add("| --- | --- | --- | --- |")
    for key, label in (
        ("tau", "tau"),
        ("fav", "F_av (detected window)"),
        ("fav_paper_window", "F over t = 1000..5000"),
        ("nu_max", "nu_max"),
        ("osc_1", "oscillation measure, alpha 0.1 (nu <= 0.3)"),
        ("osc_3", "oscillation measure, alpha 0.3 (nu <= 0.3)"),
        ("osc_ratio", "ratio of the two"),
    ):
        v = np.asarray(seeds[key])
        add(
            f"| {label} | {', '.join(_f(x) for x in v)} | {_f(float(v.mean()))} | "
            f"{_f(float(v.std(ddof=1)) if v.size > 1 else float('nan'))} |"
        )
    add("")
    add(f"## Stationary force F_av against beta ({small} x {small}, alpha = 0.9)")
    add("")
    add("| beta | F_av (detected window) | window | nu at its ends | F over t = 1000..5000 (mean, std) |")
    add("| --- | --- | --- | --- | --- |")
    for beta in BETAS:
        w = fav[beta]["window"]
        add(
            f"| {beta:g} | {_f(w.force_mean)} +- {_f(w.force_err)} | {w.start}..{w.stop} | "
            f"{_f(w.nu_start, 2)}..{_f(w.nu_end, 2)} | {_f(fav[beta]['paper_window_mean'])}, "
            f"{_f(fav[beta]['paper_window_std'])} |"
        )
    add("")
    add(
        f"The window is detected from block means of {w25.block} avalanches smoothed over {w25.smooth} "
        f"blocks, all within {100 * w25.rel_tol:g} % of the window's mean force "
        "(`granular_crack.analysis.stationary`). The error is the "
        "batch-means standard error. nu_max is nu at the window's end:"
    )
    add("")
    add("| alpha | nu_max | window | F_av |")
    add("| --- | --- | --- | --- |")
    for alpha, w in nm.items():
        add(
            f"| {alpha:g} | {_f(w.nu_max, 2)}{' (lower bound)' if w.reaches_end else ''} | "
            f"{w.start}..{w.stop} | {_f(w.force_mean)} +- {_f(w.force_err)} |"
        )
    add("")
    add("## Avalanche sizes and tau")
    add("")
    for name, label in (("m-9-25", "beta = 0.25"), ("a-9-100", "beta = 1")):
        info = numbers["tau"][name]
        add(f"{label} (`{name}`, {exps[name].scene.width} x {exps[name].scene.height}, alpha = 0.9):")
        add("")
        add("| window (t) | tau | interval | x_min | tail / all | KS |")
        add("| --- | --- | --- | --- | --- | --- |")
        for (lo, hi), fit in info["fits"].items():
            ci = f"[{_f(fit.ci[0], 2)}, {_f(fit.ci[1], 2)}]" if fit.n_boot else "(no bootstrap)"
            add(
                f"| ({lo}, {hi}] | {_f(fit.tau, 2)} | {ci} | {fit.x_min} | {fit.n_tail} / {fit.n} | "
                f"{_f(fit.ks)} |"
            )
        v1, vt = info["vs_exponential"], info["vs_exponential_tail"]
        add("")
        tail_text = (
            f"; from x_min = {vt.x_min} ({vt.n_tail} sizes): ratio {vt.ratio:.1f}, p = {vt.p_value:.2g}, "
            f"favours {vt.favours}"
            if vt is not None
            else ""
        )
        add(
            f"Window ({edges[-2]}, {edges[-1]}]: mean size {_f(info['mean_size'], 1)}, largest "
            f"{info['max_size']}. Power law against discrete exponential (Vuong's likelihood ratio, > 0 "
            f"favours the power law): all sizes: ratio {v1.ratio:.1f}, p = {v1.p_value:.2g}, favours "
            f"{v1.favours}{tail_text}."
        )
        add("")
    early = numbers["early_sizes"]
    add(
        "Early windows of `m-9-25` (the paper: most avalanches about 400 grains): "
        + "; ".join(
            f"({lo}, {hi}]: median {_f(v['median'], 0)}, mean {_f(v['mean'], 0)}, "
            f"{_f(100 * v['share_100_1000'], 0)} % between 100 and 1000"
            for (lo, hi), v in early.items()
        )
        + "."
    )
    add("")
    add(
        "tau is fitted by discrete maximum likelihood with x_min chosen by the Kolmogorov-Smirnov distance "
        "and a percentile bootstrap (`granular_crack.analysis.powerlaw`); P^>(s) ~ s^(1 - tau)."
    )
    add("")
    add(f"## Oscillations ({small} x {small}, beta = 0.25, nu <= 0.3)")
    add("")
    add("| alpha | measure | ACF peak | period (avalanches) | amplitude | noise level |")
    add("| --- | --- | --- | --- | --- | --- |")
    for alpha, o in osc.items():
        add(
            f"| {alpha:g} | {_f(o.measure, 4)} | {_f(o.strength, 2)} | {o.period} | {_f(o.amplitude)} | "
            f"{_f(o.noise, 3)} |"
        )
    add("")
    add(
        "The measure is the autocorrelation peak of the detrended force after its first zero (how regular) "
        "times its relative standard deviation (how large) (`granular_crack.analysis.force`)."
    )
    add("")
    add("The same measure in later stages (the paper: the oscillations gradually disappear as nu grows):")
    add("")
    add("| nu range | alpha = 0.1: measure (ACF peak, period) | alpha = 0.3: measure (ACF peak, period) |")
    add("| --- | --- | --- |")
    for (lo, hi), row in numbers["oscillation_by_nu"].items():
        cells = [
            f"{_f(o.measure, 4)} ({_f(o.strength, 2)}, {o.period})" if o is not None else "n/a"
            for o in (row.get(0.1), row.get(0.3))
        ]
        add(f"| {lo:g}..{hi:g} | {cells[0]} | {cells[1]} |")
    add("")
    add(f"## Morphology ({big} x {big})")
    add("")
    add(
        "| run | alpha | beta | avalanches | cracked | clusters | largest | weighted mean size | mean depth |"
    )
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, m in morph.items():
        s = exps[name].scene
        add(
            f"| `{name}` | {s.alpha:g} | {s.beta:g} | {s.max_avalanches} | {m['cracked']} | "
            f"{m['clusters']} | {m['largest']} | {_f(m['weighted_mean_size'], 0)} | {_f(m['mean_depth'])} |"
        )
    add("")
    add(
        "Clusters are connected cracked grains on the contact graph (`granular_crack.analysis.morphology`); "
        "the weighted mean size is that of the cluster a random cracked grain belongs to."
    )
    add("")
    for title, paper in (("Figures of the paper", True), ("Further figures (claims of the text)", False)):
        names = [n for n in drawn if FIGURES[n].paper == paper]
        if not names:
            continue
        add(f"## {title}")
        add("")
        for name in names:
            f = FIGURES[name]
            add(f"### {f.caption}")
            add("")
            add(f"![{name}]({figures_rel}/{name}.png)")
            add("")
    add("## Runs")
    add("")
    add("| name | scene | purpose | avalanches | wall time of the run (s) |")
    add("| --- | --- | --- | --- | --- |")
    for e in exps.values():
        s = e.scene
        stop = (
            f"{s.max_avalanches} avalanches" if s.max_avalanches else f"until nu = {s.max_cracked_fraction}"
        )
        wall, count, backend = numbers.get("runs", {}).get(e.name, (float("nan"), 0, ""))
        add(
            f"| `{e.name}` | {s.width} x {s.height}, alpha {s.alpha:g}, beta {s.beta:g}, seed {s.seed}, "
            f"{stop} | {e.purpose} | {count} | {_f(wall, 1)} ({backend}) |"
        )
    add("")
    return "\n".join(lines)


def reproduce(
    figures: Iterable[str] | None = None,
    *,
    out_dir: str | Path = "out/figures",
    runs_dir: str | Path = "out/runs",
    doc: str | Path | None = None,
    size_scale: float = 1.0,
    time_scale: float = 1.0,
    n_boot: int = 200,
    fresh: bool = False,
    quiet: bool = True,
    command: str = "granular-crack reproduce",
) -> dict[str, Any]:
    """Draw ``figures`` (default all) into ``out_dir``; with ``doc``, also measure and write the document.

    Returns ``{"figures": [paths], "numbers": {...} or None}``.
    """
    import time

    from granular_crack.figures import save_figure

    start = time.perf_counter()
    names = list(figures) if figures else list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figure {unknown[0]!r}: the figures are {', '.join(FIGURES)}")
    exps = experiments(size_scale, time_scale)
    runs = Runs(exps, Path(runs_dir), fresh=fresh, quiet=quiet)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ctx = {"time_scale": time_scale, "n_boot": n_boot}
    paths = []
    for name in names:
        paths.append(save_figure(FIGURES[name].draw(runs, ctx), out / f"{name}.png"))
        if not quiet:
            print(f"wrote {paths[-1]}", flush=True)
    numbers = None
    if doc is not None:
        from granular_crack.io import atomic_path

        numbers = measure(runs, time_scale=time_scale, n_boot=n_boot)
        numbers["ran"] = list(runs.ran)
        numbers["runs"] = {
            name: (runs[name].wall_time, runs[name].n_avalanches, runs[name].backend) for name in exps
        }
        doc = Path(doc)
        try:
            rel = str(out.resolve().relative_to(doc.resolve().parent))
        except ValueError:
            rel = str(out.resolve())
        text = render(
            numbers,
            exps,
            command=command,
            figures_rel=rel,
            drawn=names,
            size_scale=size_scale,
            time_scale=time_scale,
            seconds=time.perf_counter() - start,
        )
        with atomic_path(doc) as tmp:
            tmp.write_text(text, encoding="utf-8")
        if not quiet:
            print(f"wrote {doc}", flush=True)
    return {"figures": paths, "numbers": numbers}
