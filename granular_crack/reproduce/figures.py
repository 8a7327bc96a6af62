"""The figures of ``granular-crack reproduce``: what each draws, from which runs."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import attrs
import numpy as np

from granular_crack import analysis as an
from granular_crack.analysis.powerlaw import PAPER_WINDOWS
from granular_crack.reproduce.cache import Runs
from granular_crack.reproduce.experiments import BETAS, SEED
from granular_crack.result import Result


@attrs.frozen
class Figure:
    """A figure to draw: its file name, the paper's caption and how to draw it.

    Attributes
    ----------
    name : str
        The file name, without ``.png``.
    caption : str
        The paper's caption (or what the text says).
    draw : callable
        ``draw(runs, context)`` -> a matplotlib figure; ``runs`` is a
        :class:`~granular_crack.reproduce.cache.Runs`, ``context`` has ``time_scale`` and ``n_boot``.
    paper : bool
        Whether the paper shows it as a figure (``False``: a number its text gives).
    """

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
