"""Every estimate the studies make, in one place.

The studies call only these functions, so that when the project's ensemble
estimators change (issue 12: nu windows, blocking errors, Vuong comparisons
against more alternatives) a study changes here and nowhere else.

Uncertainties are ensemble ones: the runs of a grid point are independent
(one seed each), so the spread of per-seed values, or a bootstrap over seeds,
contains both the time correlation within a run and the disorder between runs.
"""

from __future__ import annotations

from collections.abc import Sequence

import attrs
import numpy as np
from numpy.typing import NDArray

from granular_crack.analysis.force import spectral_peak
from granular_crack.analysis.powerlaw import AT_TAU_MAX, compare_tail, fit_power_law
from granular_crack.result import Result

__all__ = [
    "NU_WINDOW", "TAU_BOUND", "Estimate", "TauFit", "consistent", "fit_tau", "force_average",
    "oscillation_period", "seed_mean", "sizes_in", "window",
]  # fmt: skip

#: The nu window of the stationary regime the studies compare (issue 12: the
#: transient ends near nu 0.1-0.15 at every size; the final rise starts above 0.6).
NU_WINDOW = (0.15, 0.5)


@attrs.frozen
class Estimate:
    """A value with its standard error and the number of independent runs it comes from.

    Attributes
    ----------
    value : float
        The estimate (NaN without runs).
    error : float
        Its standard error (NaN with fewer than two runs).
    n_runs : int
        How many independent runs it comes from.
    """

    value: float
    error: float
    n_runs: int

    def __str__(self) -> str:
        return f"{self.value:.4g} ± {self.error:.2g}"


def window(result: Result, nu: tuple[float, float] = NU_WINDOW) -> NDArray[np.bool_]:
    """Avalanches whose ``nu`` after them lies in ``nu`` (inclusive).

    Parameters
    ----------
    result : Result
        One run.
    nu : tuple of (float, float), optional
        The window's ends, cracked fractions in ``[0, 1]``; default :data:`NU_WINDOW`.

    Returns
    -------
    numpy.ndarray of bool, shape (T,)
        One flag per avalanche.
    """
    f = result.cracked_fraction
    return (f >= nu[0]) & (f <= nu[1])


def seed_mean(values: Sequence[float]) -> Estimate:
    """Mean over independent runs and its standard error (sample sd / sqrt(n)).

    Parameters
    ----------
    values : sequence of float
        One value per run; NaNs are left out.

    Returns
    -------
    Estimate
        The mean, its standard error and the number of finite values.
    """
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return Estimate(float("nan"), float("nan"), 0)
    err = float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else float("nan")
    return Estimate(float(v.mean()), err, int(v.size))


def force_average(results: Sequence[Result], nu: tuple[float, float] = NU_WINDOW) -> Estimate:
    """``F_av``: the mean force at avalanche starts with ``nu`` in ``nu``, averaged over runs.

    Parameters
    ----------
    results : sequence of Result
        Independent runs (one seed each).
    nu : tuple of (float, float), optional
        The ``nu`` window; default :data:`NU_WINDOW`.

    Returns
    -------
    Estimate
        The mean over runs of each run's mean force, with its seed-to-seed error.
    """
    per_run = [float(r.force[window(r, nu)].mean()) if window(r, nu).any() else float("nan") for r in results]
    return seed_mean(per_run)


def sizes_in(results: Sequence[Result], nu: tuple[float, float] = NU_WINDOW) -> list[NDArray[np.int64]]:
    """The avalanche sizes of each run with ``nu`` in ``nu``.

    Parameters
    ----------
    results : sequence of Result
        The runs.
    nu : tuple of (float, float), optional
        The ``nu`` window; default :data:`NU_WINDOW`.

    Returns
    -------
    list of numpy.ndarray of int64
        Per run, the sizes (grains) of its avalanches in the window.
    """
    return [r.sizes[window(r, nu)] for r in results]


@attrs.frozen
class TauFit:
    """``tau`` of the pooled sizes, its error from a bootstrap over runs, and its tail tests.

    Attributes
    ----------
    tau : float
        Discrete maximum-likelihood exponent above ``x_min`` (KS-chosen).
    error : float
        Sd of ``tau`` over bootstrap resamples of the runs (``x_min`` kept).
    x_min : int
        Start of the fitted tail.
    n_tail : int
        Sizes in the tail.
    n_runs : int
        The runs pooled.
    tau_half, tau_double : float
        ``tau`` with ``x_min`` halved and doubled (its sensitivity).
    ratio, p_value : float
        Vuong's log-likelihood ratio, power law against
        exponential on the tail (> 0 favours the power law), and its p-value.
    """

    tau: float
    error: float
    x_min: int
    n_tail: int
    n_runs: int
    tau_half: float
    tau_double: float
    ratio: float
    p_value: float

    @property
    def favours(self) -> str:
        """``"power law"``, ``"exponential"`` or ``"neither"`` (p >= 0.1)."""
        if not self.p_value < 0.1:
            return "neither"
        return "power law" if self.ratio > 0 else "exponential"


#: A fit at the upper end of fit_power_law's search interval found no power law.
TAU_BOUND = AT_TAU_MAX


def _tau_at(x: NDArray[np.int64], x_min: int) -> float:
    try:
        tau = float(fit_power_law(x, x_min=max(1, x_min), n_boot=0).tau)
    except ValueError:
        return float("nan")
    return tau if tau < TAU_BOUND else float("nan")


def fit_tau(
    per_run: Sequence[NDArray[np.int64]], *, x_min: int | None = None, n_boot: int = 100, seed: int = 0
) -> TauFit:
    """Fit ``tau`` to the sizes of several runs pooled; the error resamples whole runs.

    Parameters
    ----------
    per_run : sequence of numpy.ndarray of int64
        The avalanche sizes of each run (empty runs are left out).
    x_min : int or None, optional
        Fix the tail's start instead of choosing it by the KS distance.
    n_boot : int, optional
        Bootstrap resamples of the runs for the error.
    seed : int, optional
        Seed of the bootstrap.

    Returns
    -------
    TauFit
        The fit; NaN values when no power law is found below :data:`TAU_BOUND`.
    """
    runs = [np.asarray(s, dtype=np.int64) for s in per_run if len(s)]
    nan = float("nan")
    if not runs:
        return TauFit(nan, nan, 0, 0, 0, nan, nan, nan, nan)
    x = np.concatenate(runs)
    try:
        fit = fit_power_law(x, x_min=x_min, n_boot=0, min_tail=30)
    except ValueError:
        return TauFit(nan, nan, 0, 0, len(runs), nan, nan, nan, nan)
    if not fit.tau < TAU_BOUND:  # no power law in the range searched
        return TauFit(nan, nan, int(fit.x_min), int(fit.n_tail), len(runs), nan, nan, nan, nan)
    rng = np.random.default_rng(seed)
    boots = []
    for _ in range(n_boot if len(runs) > 1 else 0):
        pick = rng.integers(0, len(runs), len(runs))
        boots.append(_tau_at(np.concatenate([runs[i] for i in pick]), fit.x_min))
    good = np.asarray([b for b in boots if np.isfinite(b)])
    error = float(good.std(ddof=1)) if good.size > 1 else nan
    cmp = compare_tail(x, fit.x_min, fit.tau)
    return TauFit(
        tau=float(fit.tau),
        error=error,
        x_min=int(fit.x_min),
        n_tail=int(fit.n_tail),
        n_runs=len(runs),
        tau_half=_tau_at(x, fit.x_min // 2),
        tau_double=_tau_at(x, 2 * fit.x_min),
        ratio=float(cmp.ratio),
        p_value=float(cmp.p_value),
    )


def oscillation_period(
    results: Sequence[Result], nu: tuple[float, float] = (0.0, 0.3)
) -> dict[str, Estimate]:
    """Period (avalanches), peak height and significance of the early force oscillations, over runs.

    Per run, :func:`granular_crack.analysis.force.spectral_peak` on ``nu`` in
    ``nu``: the periodogram's highest peak over a red-noise (AR(1)) spectrum
    fitted to the run. ``"significant"`` is the fraction of runs whose peak has
    ``p < 0.01``, ``"ratio"`` the peak's height over red noise, and the period
    is averaged over the significant runs.

    Parameters
    ----------
    results : sequence of Result
        Independent runs (one seed each).
    nu : tuple of (float, float), optional
        The ``nu`` window of the early stage.

    Returns
    -------
    dict of str to Estimate
        ``"period"``, ``"ratio"`` and ``"significant"``.
    """
    periods, ratios, significant = [], [], []
    for r in results:
        try:
            peak = spectral_peak(r.force, r.cracked_fraction, nu_range=nu)
        except ValueError:
            continue
        ratios.append(peak.ratio)
        significant.append(1.0 if peak.significant else 0.0)
        if peak.significant:
            periods.append(peak.period)
    return {
        "period": seed_mean(periods),
        "ratio": seed_mean(ratios),
        "significant": seed_mean(significant),
    }


def consistent(values: Sequence[float], errors: Sequence[float]) -> tuple[float, float, int]:
    """Test the hypothesis that all ``values`` are one number (weighted mean).

    Parameters
    ----------
    values : sequence of float
        The estimates.
    errors : sequence of float
        Their standard errors; pairs with a non-finite or zero error are left out.

    Returns
    -------
    tuple of (float, float, int)
        ``(chi2, p, dof)``; NaN, NaN, 0 with fewer than two usable values.
    """
    from scipy import stats

    v, e = np.asarray(values, dtype=np.float64), np.asarray(errors, dtype=np.float64)
    ok = np.isfinite(v) & np.isfinite(e) & (e > 0)
    v, e = v[ok], e[ok]
    if v.size < 2:
        return float("nan"), float("nan"), 0
    w = 1 / e**2
    mean = float((w * v).sum() / w.sum())
    chi2 = float((((v - mean) / e) ** 2).sum())
    dof = int(v.size - 1)
    return chi2, float(stats.chi2.sf(chi2, dof)), dof
