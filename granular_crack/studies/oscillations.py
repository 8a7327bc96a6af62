"""Oscillations study: the period of the early force oscillations against L, H and alpha."""

from __future__ import annotations

from typing import Any

import numpy as np

from granular_crack.studies import Group, Part, Report
from granular_crack.studies import estimators as est

TITLE = "Force oscillations: period against L, H and alpha"
QUESTION = (
    "The paper sees quasi-regular oscillations of F(t) at alpha = 0.1 but not at 0.3, mostly at small "
    "nu. What is their period against L, H and alpha, and at which alpha do they set in?"
)
NU_EARLY = (0.0, 0.3)


def plan(quick: bool) -> list[Part]:
    """Alpha 0.05 to 0.5 on five shapes L x H, 10 seeds, up to ``NU_EARLY[1]``.

    Parameters
    ----------
    quick : bool
        The small version: fewer, 4 seeds.

    Returns
    -------
    list of Part
        The study's ensembles.
    """
    alphas = (0.1, 0.2, 0.3, 0.5) if quick else (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)
    shapes = (
        ((64, 64), (128, 128), (64, 128))
        if quick
        else ((100, 100), (200, 200), (400, 400), (200, 100), (200, 400))
    )
    seeds = tuple(range(1, 5 if quick else 11))
    base = {"beta": 0.25, "max_cracked_fraction": NU_EARLY[1], "crack_map": False}
    return [
        Part(f"L{w}-H{h}", {**base, "width": w, "height": h}, grid={"alpha": alphas}, seeds=seeds)
        for w, h in shapes
    ]


def analyse(data: dict[str, list[Group]], report: Report) -> None:
    """Write the study's tables, figures and answer to ``report``.

    Parameters
    ----------
    data : dict of str to list of Group
        :func:`plan`'s runs, by part name.
    report : Report
        The page being written.
    """
    rows = []
    onset: dict[tuple[int, int], list[float]] = {}
    curves: dict[tuple[int, int], list[tuple[float, float, float]]] = {}
    ratios: dict[tuple[int, int], list[float]] = {}
    for groups in data.values():
        for g in groups:
            sc = g.results[0].scene
            o = est.oscillation_period(g.results, NU_EARLY)
            per = o["period"]
            rows.append(
                [
                    sc.width,
                    sc.height,
                    sc.alpha,
                    o["ratio"].n_runs,
                    f"{o['significant'].value:.2f}",
                    f"{o['ratio'].value:.1f} ± {o['ratio'].error:.1f}",
                    f"{per.value:.0f} ± {per.error:.0f}" if per.n_runs else "-",
                    f"{per.value / sc.width:.2f}" if per.n_runs else "-",
                ]
            )
            curves.setdefault((sc.width, sc.height), []).append(
                (sc.alpha, o["significant"].value, o["significant"].error)
            )
            # Regular: periodic in most runs, and the period the same in them (within 10 %).
            if o["significant"].value >= 0.5 and per.n_runs > 1 and per.error < 0.1 * per.value:
                onset.setdefault((sc.width, sc.height), []).append(sc.alpha)
                ratios.setdefault((sc.width, sc.height), []).append(per.value / sc.width)
    report.text(
        f"beta = 0.25, loaded to nu = {NU_EARLY[1]}; F(t) over nu in [{NU_EARLY[0]}, {NU_EARLY[1]}], "
        "detrended. "
        "Per run: the periodogram's highest peak over the spectrum of red noise (an AR(1) process "
        "fitted to the same run), its height over that spectrum ('peak / red noise') and its period "
        "(avalanches); a run is 'periodic' when red noise would give so high a peak at any of the "
        "frequencies looked at with probability below 0.01. The period is averaged over the periodic runs."
    )
    header = ["L", "H", "alpha", "runs", "periodic fraction", "peak / red noise", "period", "period / L"]
    report.table(header, rows)

    def draw(fig: Any) -> None:
        ax = fig.add_subplot()
        for (w, h), pts in sorted(curves.items()):
            pts.sort()
            ax.errorbar([a for a, _, _ in pts], [v for _, v, _ in pts], yerr=[e for _, _, e in pts],
                        marker="o", capsize=3, label=f"{w} x {h}")  # fmt: skip
        ax.set_xlabel("alpha")
        ax.set_ylabel("fraction of runs periodic (p < 0.01 against red noise)")
        ax.legend(fontsize="small")

    report.figure("periodic", draw, "Fraction of runs with a significant early periodicity, against alpha")
    lines = [
        f"{w} x {h}: regular (periodic in most runs, period within 10 % between runs) at alpha = "
        f"{', '.join(map(str, sorted(onset[(w, h)])))}, period / L = {min(ratios[(w, h)]):.2f} to "
        f"{max(ratios[(w, h)]):.2f} there"
        for (w, h) in sorted(onset)
    ]
    # Does the period follow L or H? Its log-log slope against each, the other held fixed (the
    # mean period over the alphas where that shape is regular).
    mean_period = {shape: shape[0] * sum(rs) / len(rs) for shape, rs in ratios.items()}
    by_width: dict[int, list[tuple[int, float]]] = {}
    for (w, h), period in mean_period.items():
        by_width.setdefault(w, []).append((h, period))
    squares = sorted((w, period) for (w, h), period in mean_period.items() if w == h)
    slope_l = _slope(squares) if len(squares) > 1 else None
    for w, hs in sorted(by_width.items()):
        if len(hs) > 1:
            where = ", ".join(f"{per:.0f} at H = {h}" for h, per in sorted(hs))
            slope_h = _slope(sorted(hs))
            against = f", against {slope_l:.2f} for L (H = L)" if slope_l is not None else ""
            lines.append(
                f"L = {w}: mean period {where} avalanches, a log-log slope of {slope_h:.2f} for H{against}"
            )
    if slope_l is not None:
        where = ", ".join(f"{per:.0f} at L = {w}" for w, per in squares)
        lines.append(f"L = H: mean period {where} avalanches, a log-log slope of {slope_l:.2f} for L")
    report.text(
        "## Answer\n\n"
        + "\n".join(f"- {x}." for x in lines or ["no shape has regular oscillations at any alpha"])
        + "\n- Compare the period across shapes of equal L and different H, and of different L, in the "
        "table: that says whether it scales with L or H. The test is against red noise, since F(t) is "
        "strongly correlated from one avalanche to the next; a threshold for white noise (such as "
        "2/sqrt(n) on the autocorrelation) calls most red noise periodic. Not settled: the onset as a "
        "sharp alpha, and larger L (longer series at the same nu) would sharpen both the period and the test."
    )


def _slope(points: list[tuple[int, float]]) -> float:
    """The least-squares slope of ``log(period)`` against ``log(size)``."""
    x = np.log([size for size, _ in points])
    y = np.log([per for _, per in points])
    return float(np.polyfit(x, y, 1)[0])
