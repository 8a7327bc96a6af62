"""Finite-size study: F_av(L) and tau(L) in a fixed nu window, and a collapse of P(s)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from granular_crack.studies import Group, Part, Report
from granular_crack.studies import estimators as est
from granular_crack.studies.common import TAU_HEADER, tau_rows, window_note

TITLE = "Finite size: F_av(L), tau(L) and the collapse of P(s)"
QUESTION = (
    "How do the mean force F_av and the exponent tau depend on the size, measured in one "
    f"window of the cracked fraction nu ({est.NU_WINDOW[0]} to {est.NU_WINDOW[1]}) at every size, "
    "and does P(s) collapse as s^-tau G(s / L^D), with which D?"
)
BASE = {"alpha": 0.9, "beta": 0.25, "max_cracked_fraction": est.NU_WINDOW[1], "crack_map": False}


def plan(quick: bool) -> list[Part]:
    """Squares L = 100 to 1000 and two other aspect ratios, 20 seeds.

    Parameters
    ----------
    quick : bool
        The small version: L = 64 to 256, 6 seeds.

    Returns
    -------
    list of Part
        The study's ensembles.
    """
    squares = (64, 128, 256) if quick else (100, 200, 300, 500, 700, 1000)
    other = ((128, 64), (128, 256)) if quick else ((300, 150), (300, 600))
    seeds = tuple(range(1, 7 if quick else 21))
    shapes = [(w, w) for w in squares] + list(other)
    return [Part(f"L{w}-H{h}", {**BASE, "width": w, "height": h}, seeds=seeds) for w, h in shapes]


def _density(sizes: NDArray[np.int64], edges: NDArray[np.float64]) -> NDArray[np.float64]:
    counts, _ = np.histogram(sizes, bins=edges)
    return counts / (np.diff(edges) * max(sizes.size, 1))


def moment_ratio(sizes: NDArray[np.int64]) -> float:
    """``<s^3> / <s^2>``: for ``P(s) = s^-tau G(s / L^D)`` with ``tau < 3`` it grows as ``L^D``.

    Parameters
    ----------
    sizes : ndarray of int64, shape (n,)
        Avalanche sizes (grains).

    Returns
    -------
    float
        The ratio.
    """
    x = sizes.astype(np.float64)
    return float((x**3).mean() / (x**2).mean()) if x.size else float("nan")


def fit_d(groups: list[tuple[float, list[NDArray[np.int64]]]], seed: int = 0) -> tuple[float, float]:
    """``D`` from the slope of ``log <s^3>/<s^2>`` against ``log L``; its sd over bootstraps of the runs.

    Parameters
    ----------
    groups : list of tuple of (float, list of ndarray of int64)
        Per size, ``(L, sizes of each run)``.
    seed : int, optional
        Seed of the 200 bootstrap resamples.

    Returns
    -------
    tuple of (float, float)
        ``(D, sd)``.
    """
    logl = np.log([L for L, _ in groups])

    def slope(sample: list[NDArray[np.int64]]) -> float:
        return float(np.polyfit(logl, np.log([moment_ratio(x) for x in sample]), 1)[0])

    d0 = slope([np.concatenate(runs) for _, runs in groups])
    rng = np.random.default_rng(seed)
    boots = [
        slope(
            [np.concatenate([runs[i] for i in rng.integers(0, len(runs), len(runs))]) for _, runs in groups]
        )
        for _ in range(200)
    ]
    return d0, float(np.std(boots, ddof=1))


SUB_WINDOWS = ((0.15, 0.3), (0.3, 0.5))


def analyse(data: dict[str, list[Group]], report: Report) -> None:
    """Write the study's tables, figures and answer to ``report``.

    Parameters
    ----------
    data : dict of str to list of Group
        :func:`plan`'s runs, by part name.
    report : Report
        The page being written.
    """
    groups = [gs[0] for gs in data.values()]
    rows, fits = tau_rows(groups, lambda g: [g.results[0].scene.width, g.results[0].scene.height])
    report.text(
        f"All runs: alpha = {BASE['alpha']}, beta = {BASE['beta']}, loaded to nu = {est.NU_WINDOW[1]}. "
        + window_note()
    )
    report.table(["L", "H", *TAU_HEADER], rows)
    sub = []
    for g in groups:
        sc = g.results[0].scene
        sub.append([sc.width, sc.height, *(str(est.force_average(g.results, nu)) for nu in SUB_WINDOWS)])
    report.text("F_av in narrower nu windows (the same runs):")
    report.table(["L", "H", *(f"F_av, nu in [{a}, {b}]" for a, b in SUB_WINDOWS)], sub)
    square = sorted(
        ((g.results[0].scene.width, g, f) for g, f in zip(groups, fits, strict=True)
         if g.results[0].scene.width == g.results[0].scene.height),
        key=lambda t: t[0],
    )  # fmt: skip
    ls = np.array([w for w, _, _ in square], dtype=float)
    # F_av of every pile once: the square ones' series below, the others' in the height line.
    fav_of = {
        (g.results[0].scene.width, g.results[0].scene.height): est.force_average(g.results) for g in groups
    }
    favs = [fav_of[(w, w)] for w, _, _ in square]
    fav = np.array([f.value for f in favs]), np.array([f.error for f in favs])
    taus = np.array([f.tau for _, _, f in square]), np.array([f.error for _, _, f in square])
    slope = np.polyfit(np.log(ls), fav[0], 1, w=1 / np.maximum(fav[1], 1e-12))[0] if len(ls) > 2 else np.nan
    report.figure(
        "f-av", lambda fig: _errorbars(fig, ls, fav, "F_av"), "F_av against L (H = L), nu in the window"
    )
    report.figure(
        "tau", lambda fig: _errorbars(fig, ls, taus, "tau"), "tau against L (H = L), nu in the window"
    )
    sizes = [(float(w), est.sizes_in(g.results)) for w, g, _ in square]
    d, d_err = fit_d(sizes)
    tau_ref = float(taus[0][-1])
    report.figure(
        "collapse",
        lambda fig: _collapse(fig, sizes, tau_ref, d),
        f"s^tau P(s) against s / L^D, tau = {tau_ref:.3f} (largest L), D = {d:.2f} (moment ratio)",
    )
    chi2, p, dof = est.consistent(list(taus[0]), list(taus[1]))
    one = "consistent with one value" if p > 0.05 else "not consistent with one value"
    # Local slopes of F_av per unit of ln L between neighbouring sizes: a fall that flattens
    # (slopes shrinking towards 0) hints at convergence, one that steepens does not.
    dlog = np.diff(np.log(ls))
    local = np.diff(fav[0]) / dlog if len(ls) > 1 else np.zeros(0)
    local_err = np.hypot(fav[1][1:], fav[1][:-1]) / dlog if len(ls) > 1 else np.zeros(0)
    steepens = len(local) > 2 and bool(np.all(np.diff(local) < 0))
    falls = len(ls) > 1 and bool(np.all(np.diff(taus[0]) < 0))
    report.text(
        "## Answer\n\n"
        f"- F_av falls with L: {fav[0][0]:.4f} ± {fav[1][0]:.4f} at L = {int(ls[0])} to "
        f"{fav[0][-1]:.4f} ± {fav[1][-1]:.4f} at L = {int(ls[-1])}, a slope of {slope:+.4f} per unit of "
        "ln L (weighted linear fit). Between neighbouring sizes the slope per unit of ln L is "
        + ", ".join(f"{v:+.3f} ± {e:.3f}" for v, e in zip(local, local_err, strict=True))
        + (": the fall steepens as L grows." if steepens else ".")
        + "\n"
        f"- tau over L (H = L, each its own x_min) is {one} (chi2 = {chi2:.1f} for {dof} degrees of "
        f"freedom, p = {p:.2g}): {', '.join(f'{t:.3f}' for t in taus[0])}"
        + (", falling at every step" if falls else "")
        + "; its x_min sensitivity (the x_min/2, 2x_min column) is larger than these errors.\n"
        + _height_note(fav_of)
        + f"- Cutoff: <s^3>/<s^2> grows as L^D with D = {d:.2f} ± {d_err:.2f} (bootstrap over runs); "
        "the figure shows the collapse it gives.\n"
        + (
            f"- Not settled: the large-L limits. Up to L = {int(ls[-1])} neither F_av nor tau levels off"
            + (" (F_av's fall steepens, tau falls at every size)" if steepens and falls else "")
            + ", so the asymptotic F_av and tau lie beyond these sizes, if they exist; values quoted "
            "at one L are that L's, not the model's."
            if ls[-1] >= 1000
            else "- Not settled: whether F_av and tau converge as L grows, and the asymptotic tau; that "
            "needs the full version's sizes (L up to 1000), which were not run."
        )
    )


def _height_note(fav_of: dict[tuple[int, int], Any]) -> str:
    """One answer line on the piles with H != L, each beside the square pile of its L.

    ``fav_of`` maps ``(L, H)`` to that pile's F_av (``est.force_average``).
    """
    clauses = []
    for w in sorted({w for w, h in fav_of if w != h and (w, w) in fav_of}):
        favs = [(h, fav_of[(ww, h)]) for ww, h in sorted(fav_of) if ww == w]
        clauses.append(
            f"at L = {w}, " + ", ".join(f"H = {h}: {f.value:.4f} ± {f.error:.4f}" for h, f in favs)
        )
    if not clauses:
        return ""
    return f"- The height matters at a fixed L: F_av {'; '.join(clauses)} (tau: the table).\n"


def _errorbars(
    fig: Any, x: NDArray[np.float64], y: tuple[NDArray[np.float64], NDArray[np.float64]], label: str
) -> None:
    ax = fig.add_subplot()
    ax.errorbar(x, y[0], yerr=y[1], marker="o", capsize=3)
    ax.set_xscale("log")
    ax.set_xlabel("L")
    ax.set_ylabel(label)


def _collapse(fig: Any, sizes: list[tuple[float, list[NDArray[np.int64]]]], tau: float, d: float) -> None:
    ax = fig.add_subplot()
    for L, runs in sizes:
        x = np.concatenate(runs)
        edges = np.unique(np.round(np.logspace(0, np.log10(x.max() + 1), 30))) - 0.5
        p = _density(x, edges.astype(np.float64))
        s = np.sqrt(edges[:-1] * edges[1:])
        keep = p > 0
        ax.loglog(s[keep] / L**d, s[keep] ** tau * p[keep], marker=".", label=f"L = {int(L)}")
    ax.set_xlabel("s / L^D")
    ax.set_ylabel("s^tau P(s)")
    ax.legend()
