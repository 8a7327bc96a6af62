"""Alpha-independence study: is tau independent of the ductility alpha, as the paper says."""

from __future__ import annotations

from granular_crack.studies import Group, Part, Report
from granular_crack.studies import estimators as est
from granular_crack.studies.common import TAU_HEADER, common_x_min, survival_figure, tau_rows, window_note

TITLE = "Alpha independence of tau"
QUESTION = "The paper says that tau does not depend on the ductility alpha. Is that so?"


def plan(quick: bool) -> list[Part]:
    """Alpha 0.1 to 0.9 at beta 0.25, 200 x 200 and 20 seeds.

    Parameters
    ----------
    quick : bool
        The small version: 128 x 128, 6 seeds.

    Returns
    -------
    list of Part
        The study's ensembles.
    """
    w = 128 if quick else 200
    base = {
        "beta": 0.25,
        "width": w,
        "height": w,
        "max_cracked_fraction": est.NU_WINDOW[1],
        "crack_map": False,
    }
    alphas = (0.1, 0.3, 0.5, 0.7, 0.9)
    return [Part("alpha", base, grid={"alpha": alphas}, seeds=tuple(range(1, 7 if quick else 21)))]


def analyse(data: dict[str, list[Group]], report: Report) -> None:
    """Write the study's tables, figures and answer to ``report``.

    Parameters
    ----------
    data : dict of str to list of Group
        :func:`plan`'s runs, by part name.
    report : Report
        The page being written.
    """
    groups = data["alpha"]
    rows, fits = tau_rows(groups, lambda g: [g.point["alpha"]])
    w = groups[0].results[0].scene.width
    report.text(f"beta = 0.25, L = H = {w}, loaded to nu = {est.NU_WINDOW[1]}. " + window_note())
    report.table(["alpha", *TAU_HEADER], rows)
    survival_figure(report, "survival", groups, lambda g: f"alpha = {g.point['alpha']}", f"P>(s), L = {w}")
    chi2, p, dof = est.consistent([f.tau for f in fits], [f.error for f in fits])
    (chi2_c, p_c, dof_c), refits = common_x_min(
        report, groups, fits, "alpha", [str(g.point["alpha"]) for g in groups]
    )
    verdict = "consistent with one value" if p > 0.05 else "not consistent with one value"
    verdict_c = "consistent with one value" if p_c > 0.05 else "not consistent with one value"
    report.text(
        "## Answer\n\n"
        f"- At L = {w}, with each alpha's own KS-chosen x_min, the values of tau are {verdict} "
        f"(chi2 = {chi2:.1f} for {dof} degrees of freedom, p = {p:.2g}); with one tail for all "
        f"they are {verdict_c} (chi2 = {chi2_c:.1f} for {dof_c}, p = {p_c:.2g}).\n"
        f"- That common tail (s >= {max(f.x_min for f in fits)}) holds "
        + ", ".join(f"{f.n_tail} (alpha {g.point['alpha']})" for g, f in zip(groups, refits, strict=True))
        + " avalanches: where it holds few, that alpha has no power-law range to compare at this size.\n"
        "- Settled at this size: the fitted exponent, as the field fits it, is what the tables say. "
        "Not settled: the claim is about the asymptotic exponent, and at this size the tails above x_min "
        "hold a few hundred avalanches for most alpha and move with x_min by more than their errors "
        "(the x_min/2, 2x_min column), so neither a common tau nor a dependence on alpha is established "
        "by a single size: that needs more sizes (the finite-size study measures tau against L at "
        "alpha 0.9 only)."
    )
