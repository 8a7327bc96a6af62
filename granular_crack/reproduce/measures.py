"""The paper's claims as one table, and their measurement on the ensembles.

:data:`CLAIMS` is the table: each :class:`Claim` names the paper's
statement, its value and the uncertainty the paper states or implies, the
measurement (a key of :func:`measure`'s output) and the test. The report
(``docs/reproduction.md``) and the slow test (``tests/test_reproduction_slow.py``)
both read it; a verdict is :func:`verdict` of a claim and its measurement.

Tests, all at two standard deviations (``Z``):

- ``equal``: ``|measured - paper| <= Z sqrt(err^2 + paper_err^2)``;
- ``decreasing``: every step of a sequence falls by more than ``Z`` of its
  error (agrees); any step rises by more than that (differs); otherwise
  not resolved;
- ``significant`` / ``not_significant``: the ensemble's p-value (the
  seeds' p-values combined by Fisher's method) is below :data:`SIGNIFICANCE`
  (present), or not (not detected);
- ``p_value``: a goodness-of-fit p-value of at least 0.05;
- ``not_power_law``: a likelihood-ratio test does not favour the power law.

The paper's ``~0.55`` implies an uncertainty of half its last digit
(``0.005``), ``~0.3`` one of ``0.05``; ``2.4 +- 0.1`` states its own.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import attrs
import numpy as np

from granular_crack import analysis as an
from granular_crack.analysis.compare import compare_alternatives, tau_vs_x_min
from granular_crack.analysis.force import fit_exponential
from granular_crack.reproduce.cache import Runs
from granular_crack.reproduce.experiments import BETAS, OSC_NU_RANGES, Experiment, members

#: Standard deviations within which a measurement agrees with the paper.
Z = 2.0
#: The p-value below which an effect counts as present (``significant``).
SIGNIFICANCE = 0.01
NAN = float("nan")


@attrs.frozen
class Claim:
    """One of the paper's claims.

    Attributes
    ----------
    key : str
        The measurement it is tested on (a key of :func:`measure`'s output).
    text : str
        The claim, as the paper makes it.
    paper : str
        The paper's value as written.
    test : str
        ``equal``, ``decreasing``, ``significant``, ``not_significant``, ``p_value`` or
        ``not_power_law``.
    value : float
        The paper's value (``equal``).
    err : float
        The paper's stated or implied uncertainty (``equal``).
    """

    key: str
    text: str
    paper: str
    test: str
    value: float = NAN
    err: float = 0.0


@attrs.frozen
class Measurement:
    """An ensemble's value of a claim's quantity.

    Attributes
    ----------
    value : object
        The number (or the sequence, for ``decreasing``).
    err : object
        Its standard error (time noise and disorder), or the errors of the sequence.
    text : str
        What was measured, for the report.
    extra : object
        Anything the test needs beyond the value (the comparison for ``not_power_law``).
    """

    value: Any
    err: Any
    text: str
    extra: Any = None


CLAIMS: tuple[Claim, ...] = (
    Claim("fav_25", "F_av, 200 x 200, alpha 0.9, beta 0.25, t = 1000..5000", "~0.55", "equal", 0.55, 0.005),
    Claim("fav_100", "F_av at beta = 1 (200 x 200, alpha 0.9)", "~0.3", "equal", 0.3, 0.05),
    Claim("fav_10", "F_av at beta = 0.1 (200 x 200, alpha 0.9)", "~0.6", "equal", 0.6, 0.05),
    Claim("fav_falls", "F_av falls with beta", "yes", "decreasing"),
    Claim(
        "nu_max_1", "nu_max at alpha = 0.1 (onset of the final rise of <F>(nu))", "~0.7", "equal", 0.7, 0.05
    ),
    Claim(
        "nu_max_9", "nu_max at alpha = 0.9 (onset of the final rise of <F>(nu))", "~0.4", "equal", 0.4, 0.05
    ),
    Claim("nu_max_order", "nu_max larger at alpha = 0.1 than at 0.9", "yes", "decreasing"),
    Claim("tau", "tau, 500 x 500, alpha 0.9, beta 0.25, t in (1000, 5000]", "2.4 +- 0.1", "equal", 2.4, 0.1),
    Claim("osc_1", "force oscillations at alpha = 0.1 (nu <= 0.3)", "yes", "significant"),
    Claim("osc_3", "no oscillations at alpha = 0.3 (nu <= 0.3)", "none", "not_significant"),
    Claim("early", "early avalanches (t <= 100) typically about 400 grains", "~400", "equal", 400.0, 50.0),
    Claim("beta_1", "beta = 1: near-exponential, not a power law", "yes", "not_power_law"),
    Claim("changes", "upward force changes exponential", "yes", "p_value"),
    Claim("clusters", "smaller beta: fewer, larger clusters", "yes", "decreasing"),
    Claim("depth", "smaller alpha: cracks nearer the top", "yes", "decreasing"),
)


def verdict(claim: Claim, m: Measurement) -> str:
    """Compare a measurement with the paper's claim (see the module docstring).

    Parameters
    ----------
    claim : Claim
        The paper's claim.
    m : Measurement
        The ensemble's value of its quantity.

    Returns
    -------
    str
        ``"agrees"``, ``"differs"`` or ``"not resolved"``.
    """
    if claim.test == "equal":
        if not (math.isfinite(m.value) and math.isfinite(m.err)):
            return "not resolved"
        bound = Z * math.hypot(m.err, claim.err)
        return "agrees" if abs(m.value - claim.value) <= bound else "differs"
    if claim.test == "decreasing":
        v, e = np.asarray(m.value, float), np.asarray(m.err, float)
        steps, errs = v[:-1] - v[1:], np.hypot(e[:-1], e[1:])
        if np.all(steps > Z * errs):
            return "agrees"
        return "differs" if np.any(steps < -Z * errs) else "not resolved"
    if claim.test in ("significant", "not_significant"):
        if not math.isfinite(m.value):
            return "not resolved"
        present = m.value < SIGNIFICANCE
        return "agrees" if present == (claim.test == "significant") else "differs"
    if claim.test == "p_value":
        return "agrees" if m.value >= 0.05 else "differs"
    if claim.test == "not_power_law":
        return "agrees" if m.extra != "power law" else "differs"
    raise ValueError(f"claim {claim.key!r} has the unknown test {claim.test!r}")


def combined_p(p_values: Sequence[float]) -> float:
    """Fisher's combination of independent p-values (one per seed); NaN for none.

    scipy's ``combine_pvalues``, with a p-value of 0 (a peak beyond float64's
    range) taken as ``1e-300`` so that it does not make the statistic infinite.

    Parameters
    ----------
    p_values : sequence of float
        The seeds' p-values, each in ``[0, 1]``.

    Returns
    -------
    float
        The probability, if no seed's series held the effect, of a statistic
        ``-2 sum(ln p)`` this large (chi-squared with ``2 k`` degrees of freedom).
    """
    from scipy.stats import combine_pvalues

    p = np.clip(np.asarray(p_values, dtype=np.float64), 1e-300, 1.0)
    if p.size == 0:
        return NAN
    return float(combine_pvalues(p, method="fisher").pvalue)


def _ensemble(values: Sequence[float], errors: Sequence[float] | None = None) -> an.EnsembleMean:
    return an.ensemble_mean(np.asarray(values, float), None if errors is None else np.asarray(errors, float))


def _window_mean(force: np.ndarray, lo: int, hi: int) -> tuple[float, float]:
    part = force[lo:hi]
    if part.size < 8:
        return NAN, NAN
    b = an.blocking(part)
    return b.mean, b.err


def _weighted_median(sizes: np.ndarray) -> float:
    """The size of the avalanche a randomly chosen cracked grain belongs to (median over grains)."""
    s = np.sort(np.asarray(sizes, dtype=np.float64))
    if s.size == 0:
        return NAN
    cum = np.cumsum(s)
    return float(s[np.searchsorted(cum, cum[-1] / 2)])


def measure(
    runs: Runs, exps: dict[str, Experiment], *, time_scale: float = 1.0, n_boot: int = 200
) -> dict[str, Any]:
    """Every claim's measurement on the ensembles, and details.

    Parameters
    ----------
    runs : Runs
        The experiments' results.
    exps : dict of str to Experiment
        The experiments by name.
    time_scale : float, optional
        The factor the avalanche counts were shrunk by (the measuring windows follow it).
    n_boot : int, optional
        Bootstrap resamples for the uncertainties.

    Returns
    -------
    dict of str to Any
        :class:`Measurement` by claim key, and the details the report shows.
    """
    lo, hi = round(1000 * time_scale), round(5000 * time_scale)
    early_hi = round(100 * time_scale)
    out: dict[str, Any] = {}
    seeds = len(members(exps, "f-9-25"))

    # F_av over the paper's window t = 1000..5000, per beta.
    fav: dict[float, an.EnsembleMean] = {}
    fav_nu: dict[float, an.EnsembleMean] = {}
    for beta in BETAS:
        rs = [runs[n] for n in members(exps, f"f-9-{round(beta * 100)}")]
        means = [_window_mean(r.force, lo, hi) for r in rs]
        fav[beta] = _ensemble([m for m, _ in means], [e for _, e in means])
        nu_w = []
        for r in rs:
            try:
                w = an.nu_window(r.force, r.cracked_fraction, an.NU_WINDOW, check=False)
                nu_w.append((w.force_mean, w.force_err))
            except ValueError:
                nu_w.append((NAN, NAN))
        fav_nu[beta] = _ensemble([m for m, _ in nu_w], [e for _, e in nu_w])
    out["fav_table"], out["fav_nu_table"] = fav, fav_nu
    what = f"mean over t = {lo}..{hi}, {seeds} seeds"
    for key, beta in (("fav_25", 0.25), ("fav_100", 1.0), ("fav_10", 0.1)):
        out[key] = Measurement(fav[beta].mean, fav[beta].err, what)
    out["fav_falls"] = Measurement(
        [fav[b].mean for b in BETAS],
        [fav[b].err for b in BETAS],
        "F_av for beta = " + ", ".join(f"{b:g}" for b in BETAS),
    )

    # nu_max: the onset of the final rise of <F>(nu), bootstrap over seeds.
    onsets: dict[float, Any] = {}
    for alpha, tag in ((0.1, "f-1-25"), (0.3, "f-3-25"), (0.9, "f-9-25")):
        rs = [runs[n] for n in members(exps, tag)]
        try:
            onsets[alpha] = an.rise_onset(
                [r.force for r in rs], [r.cracked_fraction for r in rs], n_boot=n_boot, seed=1
            )
        except ValueError:
            onsets[alpha] = None
    out["onsets"] = onsets
    for key, alpha in (("nu_max_1", 0.1), ("nu_max_9", 0.9)):
        o = onsets[alpha]
        out[key] = Measurement(
            o.nu_max if o else NAN, o.err if o else NAN, f"two-segment fit to <F>(nu), {seeds} seeds"
        )
    o1, o9 = onsets[0.1], onsets[0.9]
    out["nu_max_order"] = Measurement(
        [o1.nu_max if o1 else NAN, o9.nu_max if o9 else NAN],
        [o1.err if o1 else NAN, o9.err if o9 else NAN],
        "nu_max at alpha = 0.1 and 0.9",
    )

    # tau: one fit to every seed's avalanches of the window, and the fits per seed.
    for tag in ("m-9-25", "a-9-100"):
        rs = [runs[n] for n in members(exps, tag)]
        pooled = np.concatenate([r.sizes[lo:hi] for r in rs])
        info: dict[str, Any] = {"n": int(pooled.size)}
        try:
            fit = an.fit_power_law(pooled, n_boot=n_boot, seed=1, min_tail=50)
            per_seed = []
            for r in rs:
                try:
                    per_seed.append(an.fit_power_law(r.sizes[lo:hi], n_boot=0).tau)
                except ValueError:
                    per_seed.append(NAN)
            seed_mean = _ensemble(per_seed)
            info.update(
                fit=fit,
                per_seed=seed_mean,
                sensitivity=tau_vs_x_min(pooled),
                compare=compare_alternatives(pooled, x_min=fit.x_min, tau=fit.tau),
            )
        except ValueError:
            info.update(fit=None)
        out[f"tau_{tag}"] = info
    t25 = out["tau_m-9-25"]
    if t25.get("fit") is not None:
        fit, seed_mean = t25["fit"], t25["per_seed"]
        # The bootstrap treats the avalanches as independent; the spread of the seeds' own fits
        # holds the disorder too: the larger of the two is the error.
        err = max(fit.boot_std, seed_mean.err) if math.isfinite(seed_mean.err) else fit.boot_std
        s = t25["sensitivity"]
        out["tau"] = Measurement(
            fit.tau,
            err,
            f"one fit to {seeds} seeds' {fit.n} avalanches, x_min = {fit.x_min} ({fit.n_tail} in the tail); "
            f"tau moves over {s.spread[0]:.2f}..{s.spread[1]:.2f} for x_min in [x_min / 2, 2 x_min]",
        )
    else:
        out["tau"] = Measurement(NAN, NAN, "too few avalanches for a fit")
    b1 = out["tau_a-9-100"]
    if b1.get("fit") is not None:
        c = b1["compare"]
        expo, cut = c["exponential"], c["truncated_power_law"]
        out["beta_1"] = Measurement(
            expo.ratio,
            expo.p_value,
            f"above x_min = {expo.x_min} ({expo.n_tail} of {b1['n']} avalanches, {seeds} seeds): "
            f"power law vs exponential R = {expo.ratio:.1f} (p = {expo.p_value:.2g}, favours "
            f"{expo.favours()}); vs power law with cutoff R = {cut.ratio:.1f} (p = {cut.p_value:.2g})",
            extra=expo.favours(),
        )
    else:
        out["beta_1"] = Measurement(NAN, NAN, "too few avalanches", extra="neither")

    # Oscillations, nu <= 0.3: each seed's highest periodogram peak against red noise (an AR(1)
    # spectrum fitted to the same series), the seeds' p-values combined by Fisher's method.
    osc: dict[float, dict[tuple[float, float], list[an.SpectralPeak | None]]] = {}
    for alpha, tag in ((0.1, "f-1-25"), (0.3, "f-3-25"), (0.9, "f-9-25")):
        osc[alpha] = {}
        for nu_range in OSC_NU_RANGES:
            row: list[an.SpectralPeak | None] = []
            for n in members(exps, tag):
                r = runs[n]
                try:
                    row.append(an.spectral_peak(r.force, r.cracked_fraction, nu_range=nu_range))
                except ValueError:
                    row.append(None)
            osc[alpha][nu_range] = row
    out["oscillations"] = osc
    for key, alpha in (("osc_1", 0.1), ("osc_3", 0.3)):
        good = [o for o in osc[alpha][OSC_NU_RANGES[0]] if o is not None]
        combined = combined_p([o.p_value for o in good])
        periods = _ensemble([o.period for o in good])
        hits = sum(o.p_value < SIGNIFICANCE for o in good)
        out[key] = Measurement(
            combined,
            NAN,
            f"periodogram peak over red noise at a period of {periods.mean:.0f} +- {periods.err:.0f} "
            f"avalanches; p < {SIGNIFICANCE:g} in {hits} of {len(good)} seeds, combined p = {combined:.2g} "
            "(Fisher)",
        )

    # Early avalanches: where the cracked grains go (the size-weighted median), t <= 100.
    rs = [runs[n] for n in members(exps, "m-9-25")]
    wmed = _ensemble([_weighted_median(r.sizes[:early_hi]) for r in rs])
    med = _ensemble([float(np.median(r.sizes[:early_hi])) for r in rs])
    out["early"] = Measurement(
        wmed.mean,
        wmed.err,
        f"size of the avalanche a cracked grain of t <= {early_hi} belongs to (median over grains), "
        f"{seeds} seeds; the median avalanche is {med.mean:.1f} grains",
    )

    # Force changes over the window, Lilliefors-tested per seed, p-values combined (Fisher).
    fits = [fit_exponential(np.diff(runs[n].force[lo:hi])[np.diff(runs[n].force[lo:hi]) > 0], seed=i)
            for i, n in enumerate(members(exps, "f-9-25"))]  # fmt: skip
    ps = [f.p_value for f in fits if math.isfinite(f.p_value)]
    combined = combined_p(ps)
    out["changes_fits"] = fits
    out["changes"] = Measurement(
        combined,
        NAN,
        f"Lilliefors p per seed {', '.join(f'{p:.2g}' for p in ps)}; Fisher's combination p = {combined:.2g}",
    )

    # Morphology, per seed.
    morph: dict[str, dict[str, an.EnsembleMean]] = {}
    for tag in ("m-9-1", "m-9-25", "m-9-5", "m-5-5"):
        ms = [an.morphology(runs[n]) for n in members(exps, tag)]
        morph[tag] = {
            key: _ensemble([float(m[key]) for m in ms])
            for key in ("cracked", "clusters", "largest", "weighted_mean_size", "mean_depth")
        }
    out["morphology"] = morph
    sizes = [morph[t]["weighted_mean_size"] for t in ("m-9-1", "m-9-25", "m-9-5")]
    out["clusters"] = Measurement(
        [s.mean for s in sizes],
        [s.err for s in sizes],
        "weighted mean cluster size for beta = 0.1, 0.25, 0.5",
    )
    d9, d5 = morph["m-9-5"]["mean_depth"], morph["m-5-5"]["mean_depth"]
    out["depth"] = Measurement(
        [d9.mean, d5.mean],
        [d9.err, d5.err],
        "mean crack depth at alpha 0.9 and 0.5 (beta 0.5; 0 top, 1 bottom)",
    )
    return out
