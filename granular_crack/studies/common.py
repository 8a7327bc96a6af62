"""What several studies share: a table of tau and F_av per grid point, and its figure."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from granular_crack.studies import Group, Report
from granular_crack.studies import estimators as est

TAU_HEADER = ["runs", "avalanches in window", "F_av", "tau", "x_min", "tail"]
TAU_HEADER += ["tau at x_min/2, 2x_min", "tail favours", "p"]


def tau_cell(fit: est.TauFit) -> str:
    """``tau ± error``, or why there is none.

    Parameters
    ----------
    fit : TauFit
        A fit of :func:`~granular_crack.studies.estimators.fit_tau`.

    Returns
    -------
    str
        The table cell.
    """
    if not np.isfinite(fit.tau):
        return "no power law (fit at the bound)" if fit.n_runs else "no data"
    return f"{fit.tau:.3f} ± {fit.error:.3f}"


def tau_rows(
    groups: list[Group], label: Callable[[Group], list[Any]]
) -> tuple[list[list[Any]], list[est.TauFit]]:
    """One row per group: ``label(group)``, then the columns of :data:`TAU_HEADER`.

    Parameters
    ----------
    groups : list of Group
        The grid points.
    label : callable
        ``label(group)`` -> the row's first cells.

    Returns
    -------
    tuple of (list of list, list of TauFit)
        The rows, and the fit of each group.
    """
    rows, fits = [], []
    for g in groups:
        sizes = est.sizes_in(g.results)
        fit = est.fit_tau(sizes)
        f_av = est.force_average(g.results)
        cells = [
            fit.n_runs,
            sum(len(s) for s in sizes),
            f"{f_av.value:.4f} ± {f_av.error:.4f}",
            tau_cell(fit),
            fit.x_min,
            fit.n_tail,
            f"{fit.tau_half:.3f} / {fit.tau_double:.3f}",
            fit.favours,
            f"{fit.p_value:.2g}",
        ]
        rows.append([*label(g), *cells])
        fits.append(fit)
    return rows, fits


def common_x_min(
    report: Report, groups: list[Group], fits: list[est.TauFit], label: str, names: list[str]
) -> tuple[tuple[float, float, int], list[est.TauFit]]:
    """Refit every group at the largest of their x_min (one tail for all), as a table.

    Parameters
    ----------
    report : Report
        Where the table goes.
    groups : list of Group
        The grid points.
    fits : list of TauFit
        Their fits, as :func:`tau_rows` gives them.
    label : str
        The header of the groups' column.
    names : list of str
        Each group's name in that column.

    Returns
    -------
    tuple of (tuple of (float, float, int), list of TauFit)
        :func:`~granular_crack.studies.estimators.consistent` of the refitted values, and the refits.
    """
    x_min = max(f.x_min for f in fits)
    refits = [est.fit_tau(est.sizes_in(g.results), x_min=x_min) for g in groups]
    rows = [
        [n, tau_cell(f), f.n_tail, f.favours, f"{f.p_value:.2g}"] for n, f in zip(names, refits, strict=True)
    ]
    report.text(f"The same sizes refitted with one tail for all, s >= {x_min} (the largest x_min above):")
    report.table([label, f"tau (s >= {x_min})", "tail", "tail favours", "p"], rows)
    return est.consistent([f.tau for f in refits], [f.error for f in refits]), refits


def survival_figure(
    report: Report, tag: str, groups: list[Group], name: Callable[[Group], str], caption: str
) -> None:
    """``P^>(s)`` of each group's pooled window sizes, log-log.

    Parameters
    ----------
    report : Report
        Where the figure goes.
    tag : str
        The figure's part of the file name.
    groups : list of Group
        The grid points.
    name : callable
        ``name(group)`` -> its legend entry.
    caption : str
        The figure's caption.
    """

    def draw(fig: Any) -> None:
        ax = fig.add_subplot()
        for g in groups:
            x = np.sort(np.concatenate(est.sizes_in(g.results)))
            if x.size:
                ax.loglog(x, 1.0 - np.arange(x.size) / x.size, label=name(g))
        ax.set_xlabel("s")
        ax.set_ylabel("P>(s)")
        ax.legend(fontsize="small")

    report.figure(tag, draw, caption)


def window_note() -> str:
    """The paragraph that says how every number of a study's tables is estimated.

    Returns
    -------
    str
        Markdown.
    """
    return (
        f"Every number uses the avalanches with nu in [{est.NU_WINDOW[0]}, {est.NU_WINDOW[1]}] after them. "
        "tau: discrete MLE of the sizes pooled over runs, above the KS-chosen x_min; its error resamples "
        "whole runs (x_min kept); 'tail' is the number of sizes >= x_min; 'x_min/2, 2x_min' is tau "
        "refitted there (its x_min sensitivity; nan: no power law there); the last two columns are Vuong's "
        "test of the tail, power law against exponential (p < 0.1 to favour either)."
    )
