"""A power-law tail against its alternatives, as the field does it.

On the tail ``s >= x_min`` (``x_min`` from the KS scan of
:func:`~granular_crack.analysis.powerlaw.fit_power_law`), the discrete power
law ``P(s) = s^-tau / zeta(tau, x_min)`` is compared with three discrete
alternatives, each fitted by maximum likelihood to the same tail:

- ``exponential``: ``(1 - e^-lam) e^(-lam (s - x_min))``;
- ``lognormal``: the lognormal's mass on ``[s - 1/2, s + 1/2)``, normalised
  on ``s >= x_min``;
- ``truncated_power_law`` (a power law with an exponential cutoff):
  ``s^-a e^(-lam s) / Z(a, lam)``, ``lam >= 0``.

The test is Vuong's likelihood ratio, computed as the ``powerlaw`` package's
``distribution_compare`` does it (J. Alstott, E. Bullmore, D. Plenz, PLoS
ONE 9, e85777 (2014); Clauset, Shalizi and Newman 2009, section 5):
``R = sum_i (ln p_power(s_i) - ln p_alt(s_i))``; for non-nested models the
two-sided ``p = erfc(|R| / sqrt(2 n var))`` with ``var`` the (population)
variance of the pointwise differences; the power law is nested in the
truncated one, so there ``p = chi2_1.sf(2 |R|)``. ``R > 0`` favours the
power law; ``p`` says whether the sign of ``R`` can be trusted.

:func:`tau_vs_x_min` is the sensitivity of ``tau`` to the choice of ``x_min``.
"""

from __future__ import annotations

import math

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from granular_crack.analysis.powerlaw import fit_power_law, zeta

__all__ = ["ALTERNATIVES", "Comparison", "XminSensitivity", "compare_alternatives", "tau_vs_x_min"]

#: The alternatives compared with the power law.
ALTERNATIVES = ("exponential", "lognormal", "truncated_power_law")
#: The most terms summed explicitly in the cutoff power law's normaliser.
_TERMS = 100_000


@attrs.frozen
class Comparison:
    """The power law against one alternative on the same tail.

    Attributes
    ----------
    alternative : str
        Its name (one of :data:`ALTERNATIVES`).
    ratio : float
        ``R``, the log-likelihood ratio; > 0 favours the power law.
    normalized_ratio : float
        ``R / sqrt(n var)``.
    p_value : float
        The significance of the sign of ``R`` (small: trust it).
    nested : bool
        The power law is a special case of the alternative.
    params : dict of str to float
        The alternative's fitted parameters.
    x_min, n_tail : int
        The tail compared.
    """

    alternative: str
    ratio: float
    normalized_ratio: float
    p_value: float
    nested: bool
    params: dict[str, float]
    x_min: int
    n_tail: int

    def favours(self, level: float = 0.1) -> str:
        """Which law the comparison favours at ``level``.

        For the nested comparison only the alternative can win: a power law
        is never significantly better than a law that contains it.

        Parameters
        ----------
        level : float, optional
            The significance level.

        Returns
        -------
        str
            ``"power law"``, the alternative's name, or ``"neither"`` (``p >= level``).
        """
        if not self.p_value < level:
            return "neither"
        if self.nested:
            return self.alternative if self.ratio < 0 else "neither"
        return "power law" if self.ratio > 0 else self.alternative


def _vuong(ll_power: NDArray[np.float64], ll_alt: NDArray[np.float64], nested: bool) -> tuple[float, ...]:
    """``(R, R / sqrt(n var), p)`` of pointwise log-likelihoods, as ``powerlaw.loglikelihood_ratio``."""
    from scipy.special import erfc
    from scipy.stats import chi2

    diff = ll_power - ll_alt
    n = diff.size
    r = float(diff.sum())
    var = float(diff.var())
    normalized = r / math.sqrt(n * var) if var > 0 else 0.0
    if nested:
        p = float(chi2.sf(abs(2 * r), 1))
    else:
        p = float(erfc(abs(r) / math.sqrt(2 * n * var))) if var > 0 else 1.0
    return r, normalized, p


def _ll_exponential(tail: NDArray[np.float64], x_min: int) -> tuple[NDArray[np.float64], dict[str, float]]:
    excess = tail - x_min
    m = float(excess.mean())
    if m == 0:
        return np.zeros(tail.size), {"lam": math.inf}
    lam = math.log1p(1 / m)  # the maximum-likelihood rate of a geometric law from 0
    return np.log(-np.expm1(-lam)) - lam * excess, {"lam": lam}


def _log_mass_lognormal(
    lo: NDArray[np.float64], hi: NDArray[np.float64], mu: float, sigma: float
) -> NDArray[np.float64]:
    """``ln(Phi(u(hi)) - Phi(u(lo)))`` for the lognormal, accurate in both tails."""
    from scipy.special import log_ndtr

    a = (np.log(lo) - mu) / sigma
    b = (np.log(hi) - mu) / sigma
    # Above the median use the upper tail Q(a) - Q(b) = Phi(-a) - Phi(-b), else Phi(b) - Phi(a).
    upper = a > 0
    big = np.where(upper, log_ndtr(-a), log_ndtr(b))
    small = np.where(upper, log_ndtr(-b), log_ndtr(a))
    return big + np.log1p(-np.exp(small - big))


def _ll_lognormal(tail: NDArray[np.float64], x_min: int) -> tuple[NDArray[np.float64], dict[str, float]]:
    from scipy.optimize import minimize

    values, counts = np.unique(tail, return_counts=True)
    lo0 = np.array([x_min - 0.5])
    inf = np.array([np.inf])

    def ll_values(mu: float, sigma: float) -> NDArray[np.float64]:
        norm = _log_mass_lognormal(lo0, inf, mu, sigma)[0]
        return _log_mass_lognormal(values - 0.5, values + 0.5, mu, sigma) - norm

    def nll(p: NDArray[np.float64]) -> float:
        v = ll_values(float(p[0]), math.exp(float(p[1])))
        total = float(counts @ v)
        return -total if math.isfinite(total) else 1e300

    logs = np.log(tail)
    start = np.array([float(logs.mean()), math.log(max(float(logs.std()), 0.1))])
    # A heavy tail drives mu far below ln(x_min) (the lognormal mimics a power law there): bound it.
    bounds = [(-30.0, float(logs.max()) + 5.0), (math.log(0.05), math.log(20.0))]
    best = minimize(nll, start, method="L-BFGS-B", bounds=bounds)
    mu, sigma = float(best.x[0]), math.exp(float(best.x[1]))
    per_value = dict(zip(values.tolist(), ll_values(mu, sigma).tolist(), strict=True))
    return np.array([per_value[v] for v in tail.tolist()]), {"mu": mu, "sigma": sigma}


def _log_z_cutoff(a: float, lam: float, x_min: int) -> float:
    """``ln sum_{s >= x_min} s^-a e^(-lam s)``.

    Summed term by term until ``e^(-lam s)`` is below ``e^-40`` (at most
    :data:`_TERMS` terms); a rest beyond that is
    ``e^(-lam K) zeta(a, K)``, exact at ``lam = 0`` and never further off
    than the rest itself, which is then below ``K^(1 - a) / (a - 1)``.
    """
    if lam == 0:
        return float(np.log(zeta(a, x_min))) if a > 1 else math.inf
    count = int(min(_TERMS, math.ceil(40.0 / lam) + 1))
    k = np.arange(x_min, x_min + count, dtype=np.float64)
    logs = -a * np.log(k) - lam * k
    top = float(logs.max())
    total = float(np.exp(logs - top).sum())
    end = float(x_min + count)
    if lam * end < 40.0:
        if a <= 1:
            return math.inf  # the cutoff is too weak for a sum that diverges without it
        total += math.exp(-lam * end - top) * float(zeta(a, end))
    return top + math.log(total)


def _ll_cutoff(
    tail: NDArray[np.float64], x_min: int, tau: float
) -> tuple[NDArray[np.float64], dict[str, float]]:
    from scipy.optimize import minimize

    logs = np.log(tail)
    sum_log, total, n = float(logs.sum()), float(tail.sum()), tail.size

    def nll(p: NDArray[np.float64]) -> float:
        a, lam = float(p[0]), float(p[1])
        z = _log_z_cutoff(a, lam, x_min)
        return a * sum_log + lam * total + n * z if math.isfinite(z) else 1e300

    starts = [np.array([tau, 1e-6]), np.array([max(tau - 0.5, 1.05), 1.0 / float(tail.mean())])]
    best = min(
        (minimize(nll, s, method="L-BFGS-B", bounds=[(0.0, 8.0), (0.0, 10.0)]) for s in starts),
        key=lambda res: float(res.fun),
    )
    a, lam = float(best.x[0]), float(best.x[1])
    # Never worse than the power law it contains (lam = 0, a = tau).
    if nll(np.array([tau, 0.0])) < float(best.fun):
        a, lam = tau, 0.0
    return -a * logs - lam * tail - _log_z_cutoff(a, lam, x_min), {"a": a, "lam": lam}


def compare_alternatives(
    sizes: ArrayLike,
    x_min: int | None = None,
    tau: float | None = None,
    alternatives: tuple[str, ...] = ALTERNATIVES,
) -> dict[str, Comparison]:
    """The power law against each alternative on ``s >= x_min``; see the module docstring.

    Parameters
    ----------
    sizes : array_like
        Avalanche sizes (whole numbers >= 1).
    x_min : int or None, optional
        Start of the tail; default the KS choice of
        :func:`~granular_crack.analysis.powerlaw.fit_power_law`.
    tau : float or None, optional
        The power law's exponent; default its maximum-likelihood fit on the tail.
    alternatives : tuple of str, optional
        A subset of :data:`ALTERNATIVES`.

    Returns
    -------
    dict of str to Comparison
        Alternative's name -> its comparison.

    Raises
    ------
    ValueError
        An unknown alternative, or fewer than 10 sizes in the tail.
    """
    unknown = [a for a in alternatives if a not in ALTERNATIVES]
    if unknown:
        raise ValueError(
            f"unknown alternative {unknown[0]!r}: the alternatives are {', '.join(ALTERNATIVES)}"
        )
    x = np.asarray(sizes)
    if x_min is None or tau is None:
        fit = fit_power_law(x, x_min=x_min, n_boot=0)
        x_min, tau = fit.x_min, fit.tau if tau is None else tau
    tail = x[x >= x_min].astype(np.float64)
    if tail.size < 10:
        raise ValueError(f"only {tail.size} sizes are >= x_min = {x_min}: at least 10 are needed to compare")
    ll_power = -tau * np.log(tail) - float(np.log(zeta(tau, x_min)))
    out = {}
    for name in alternatives:
        if name == "exponential":
            ll, params = _ll_exponential(tail, x_min)
        elif name == "lognormal":
            ll, params = _ll_lognormal(tail, x_min)
        else:
            ll, params = _ll_cutoff(tail, x_min, tau)
        nested = name == "truncated_power_law"
        r, norm, p = _vuong(ll_power, ll, nested)
        out[name] = Comparison(name, r, norm, p, nested, params, int(x_min), int(tail.size))
    return out


@attrs.frozen(eq=False)
class XminSensitivity:
    """``tau`` fitted with ``x_min`` held at each of several values.

    Attributes
    ----------
    x_min, tau, sigma, n_tail, ks : ndarray, shape (k,)
        Per ``x_min`` (``x_min`` and ``n_tail`` int64, the others float64).
    best : int
        The KS choice of ``x_min``.
    spread : tuple of (float, float)
        ``(min, max)`` of ``tau`` over ``x_min`` in ``[best / 2, 2 best]``.
    """

    x_min: NDArray[np.int64]
    tau: NDArray[np.float64]
    sigma: NDArray[np.float64]
    n_tail: NDArray[np.int64]
    ks: NDArray[np.float64]
    best: int
    spread: tuple[float, float]


def tau_vs_x_min(sizes: ArrayLike, x_mins: ArrayLike | None = None, *, min_tail: int = 50) -> XminSensitivity:
    """How ``tau`` moves with ``x_min``.

    Parameters
    ----------
    sizes : array_like
        Avalanche sizes (whole numbers >= 1).
    x_mins : array_like or None, default None
        The values of ``x_min`` to fit at; None: log-spaced from 1 to where
        ``min_tail`` sizes remain.
    min_tail : int, default 50
        The fewest sizes a tail may have.

    Returns
    -------
    XminSensitivity
        ``tau`` and its error at each ``x_min``, and the KS choice.
    """
    x = np.sort(np.asarray(sizes).astype(np.int64))
    best = fit_power_law(x, n_boot=0, min_tail=min_tail).x_min
    if x_mins is None:
        top = int(x[-min_tail]) if x.size >= min_tail else int(x[-1])
        grid = np.unique(np.concatenate([np.geomspace(1, max(top, 1), 16).round(), [best]])).astype(np.int64)
    else:
        grid = np.unique(np.asarray(x_mins, dtype=np.int64))
    rows = []
    for xm in grid:
        try:
            f = fit_power_law(x, x_min=int(xm), n_boot=0)
        except ValueError:
            continue
        if f.n_tail >= min(min_tail, x.size):
            rows.append((int(xm), f.tau, f.sigma, f.n_tail, f.ks))
    if not rows:
        raise ValueError(f"no x_min leaves {min_tail} sizes in the tail")
    xm_a, tau_a, sig_a, n_a, ks_a = (np.array(c) for c in zip(*rows, strict=True))
    near = (xm_a >= best / 2) & (xm_a <= 2 * best)
    spread = (float(tau_a[near].min()), float(tau_a[near].max()))
    return XminSensitivity(xm_a.astype(np.int64), tau_a, sig_a, n_a.astype(np.int64), ks_a, int(best), spread)
