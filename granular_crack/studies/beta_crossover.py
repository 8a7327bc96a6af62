"""Beta-crossover study: where the power law of avalanche sizes breaks down between beta 0.5 and 1."""

from __future__ import annotations

from granular_crack.studies import Group, Part, Report
from granular_crack.studies import estimators as est
from granular_crack.studies.common import TAU_HEADER, common_x_min, survival_figure, tau_rows, window_note

TITLE = "Beta crossover: the power law between beta 0.5 and 1"
QUESTION = (
    "The paper finds a power law of avalanche sizes at small disorder beta and an exponential at "
    "beta = 1: where between beta 0.5 and 1 does the power law break down?"
)


def plan(quick: bool) -> list[Part]:
    """Beta 0.5 to 1 in steps of 0.05 at alpha 0.9, 200 x 200, 20 seeds.

    Parameters
    ----------
    quick : bool
        The small version: steps of 0.1, 128 x 128, 6 seeds.

    Returns
    -------
    list of Part
        The study's ensembles.
    """
    betas = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0) if quick else tuple(round(0.5 + 0.05 * i, 2) for i in range(11))
    w = 128 if quick else 200
    base = {
        "alpha": 0.9,
        "width": w,
        "height": w,
        "max_cracked_fraction": est.NU_WINDOW[1],
        "crack_map": False,
    }
    return [Part("beta", base, grid={"beta": betas}, seeds=tuple(range(1, 7 if quick else 21)))]


def analyse(data: dict[str, list[Group]], report: Report) -> None:
    """Write the study's tables, figures and answer to ``report``.

    Parameters
    ----------
    data : dict of str to list of Group
        :func:`plan`'s runs, by part name.
    report : Report
        The page being written.
    """
    groups = data["beta"]
    rows, fits = tau_rows(groups, lambda g: [g.point["beta"]])
    w = groups[0].results[0].scene.width
    report.text(f"alpha = 0.9, L = H = {w}, loaded to nu = {est.NU_WINDOW[1]}. " + window_note())
    report.table(["beta", *TAU_HEADER], rows)
    survival_figure(report, "survival", groups, lambda g: f"beta = {g.point['beta']}", f"P>(s), L = {w}")
    betas = [g.point["beta"] for g in groups]
    _, refits = common_x_min(report, groups, fits, "beta", [str(b) for b in betas])
    x_c = max(f.x_min for f in fits)
    tail = {
        f.favours: [b for b, r in zip(betas, refits, strict=True) if r.favours == f.favours] for f in refits
    }
    power = [b for b, f in zip(betas, fits, strict=True) if f.favours == "power law"]
    expo = [b for b, f in zip(betas, fits, strict=True) if f.favours == "exponential"]
    whole = [b for b, f in zip(betas, fits, strict=True) if f.x_min == 1]
    report.text(
        "## Answer\n\n"
        f"- With its own KS-chosen x_min, the tail test favours the power law at beta = "
        f"{', '.join(map(str, power)) or 'none'} and the exponential at beta = "
        f"{', '.join(map(str, expo)) or 'none'} (at L = {w}).\n"
        f"- The KS distance puts x_min at 1 (the whole distribution, no separate tail) at beta = "
        f"{', '.join(map(str, whole)) or 'none'}: there the fitted tau is that of the bulk, not of a tail, "
        "which is where the shape of P(s) changes.\n"
        f"- On one tail for all (s >= {x_c}) the test favours the power law at beta = "
        f"{', '.join(map(str, tail.get('power law', []))) or 'none'}, the exponential at beta = "
        f"{', '.join(map(str, tail.get('exponential', []))) or 'none'}, neither at "
        f"{', '.join(map(str, tail.get('neither', []))) or 'none'}; tails of a few hundred avalanches "
        "decide little either way.\n"
        "- Not settled: where the crossover lies as L grows (the power law's range grows with L, so this "
        "is a statement at one size) and whether a lognormal or a truncated power law fits the tails "
        "better (only the exponential is compared here)."
    )
