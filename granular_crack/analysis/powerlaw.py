"""Avalanche size distributions and the exponent ``tau``.

The paper fits ``P^>(s) ~ s^(1 - tau)`` and reports ``tau = 2.4 +- 0.1``
(500 x 500, alpha 0.9, beta 0.25, the stationary windows). Here ``tau`` is
the exponent of the size distribution ``P(s) ~ s^-tau``, fitted as Clauset,
Shalizi and Newman (SIAM Review 51, 661 (2009)) recommend:

- discrete maximum likelihood for ``s >= x_min``: the model is
  ``P(s) = s^-tau / zeta(tau, x_min)`` with the Hurwitz zeta function
  (:func:`scipy.special.zeta`); the log-likelihood is convex in ``tau``, so
  a golden-section search finds its maximum (all ``x_min`` candidates at
  once);
- ``x_min`` minimises the Kolmogorov-Smirnov distance between the tail's
  empirical distribution and the fitted model;
- the interval is a nonparametric bootstrap: resample the sizes, repeat both
  steps, take percentiles of ``tau``.

No log-log slope is fitted anywhere.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "PAPER_WINDOWS",
    "PowerLawFit",
    "TailComparison",
    "compare_tail",
    "fit_power_law",
    "sample_power_law",
    "size_distributions",
    "survival",
]

_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def zeta(s: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """The Hurwitz zeta function :func:`scipy.special.zeta` (scipy imported only when a fit needs it).

    Parameters
    ----------
    s : array_like
        The exponent.
    q : array_like
        The offset.

    Returns
    -------
    ndarray of float64
        ``zeta(s, q)``, broadcast.
    """
    from scipy.special import zeta as hurwitz

    return np.asarray(hurwitz(s, q), dtype=np.float64)


#: The paper's time windows for P^>(s): (0, 100], (100, 300], (300, 1000], (1000, 5000].
PAPER_WINDOWS = (0, 100, 300, 1000, 5000)


def survival(sizes: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The empirical ``P^>(s)``: distinct sizes ``s`` and the fraction of avalanches of size ``>= s``.

    (The paper's ``P^>(s)`` is "larger than s"; on integers ``P(S >= s)`` is
    ``P(S > s - 1)``, and unlike ``P(S > s)`` it is never 0 at the largest
    size, so it can be drawn on log axes.)

    Parameters
    ----------
    sizes : array_like
        Avalanche sizes (whole numbers).

    Returns
    -------
    s : ndarray of int64, shape (k,)
        The distinct sizes, ascending (empty for no sizes).
    p : ndarray of float64, shape (k,)
        The fraction of avalanches of size ``>= s``.
    """
    x = np.asarray(sizes, dtype=np.int64)
    if x.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    values, counts = np.unique(x, return_counts=True)
    at_least = np.cumsum(counts[::-1])[::-1] / x.size
    return values, at_least


def size_distributions(
    sizes: ArrayLike, edges: Sequence[int] = PAPER_WINDOWS
) -> list[tuple[tuple[int, int], NDArray[np.int64], NDArray[np.float64]]]:
    """``P^>(s)`` in the time windows ``(edges[l-1], edges[l]]`` of avalanche numbers.

    Parameters
    ----------
    sizes : array_like, shape (T,)
        Avalanche sizes in time order.
    edges : sequence of int, default PAPER_WINDOWS
        Window edges in avalanche numbers, ascending.

    Returns
    -------
    list of tuple
        ``[((t_lo, t_hi), s, P), ...]``, ``s`` and ``P`` as in
        :func:`survival`; a window past the end of the run is cut to the run
        (and left out if empty).
    """
    x = np.asarray(sizes, dtype=np.int64)
    out = []
    for lo, hi in itertools.pairwise(edges):
        part = x[lo:hi]
        if part.size:
            s, p = survival(part)
            out.append(((int(lo), int(min(hi, x.size))), s, p))
    return out


@attrs.frozen
class PowerLawFit:
    """A discrete power-law fit ``P(s) = s^-tau / zeta(tau, x_min)``, ``s >= x_min``.

    Attributes
    ----------
    tau : float
        The maximum-likelihood exponent.
    x_min : int
        Where the power law starts.
    n_tail : int
        Sizes ``>= x_min`` used in the fit.
    n : int
        All sizes given.
    ks : float
        Kolmogorov-Smirnov distance of the tail to the fitted model.
    sigma : float
        The asymptotic standard error ``(tau - 1) / sqrt(n_tail)``.
    ci : tuple of (float, float)
        ``(low, high)`` bootstrap interval of ``tau`` (NaN without bootstrap).
    ci_level : float
        Its confidence level.
    boot_std : float
        Standard deviation of the bootstrap ``tau`` values.
    n_boot : int
        Bootstrap resamples.
    """

    tau: float
    x_min: int
    n_tail: int
    n: int
    ks: float
    sigma: float
    ci: tuple[float, float] = (float("nan"), float("nan"))
    ci_level: float = 0.95
    boot_std: float = float("nan")
    n_boot: int = 0

    def model_survival(self, s: ArrayLike) -> NDArray[np.float64]:
        """Model ``P(S >= s | S >= x_min)`` for ``s >= x_min``.

        Parameters
        ----------
        s : array_like
            Sizes, ``>= x_min``.

        Returns
        -------
        ndarray of float64
            The survival function, the shape of ``s``.
        """
        s = np.asarray(s, dtype=np.float64)
        return zeta(self.tau, s) / zeta(self.tau, self.x_min)


def _mle_tau(
    n: NDArray[np.float64], sum_log: NDArray[np.float64], x_min: NDArray[np.float64], lo: float, hi: float
) -> NDArray[np.float64]:
    """Maximum-likelihood ``tau`` for each candidate ``x_min`` (vectorised golden section)."""

    def nll(tau: NDArray[np.float64]) -> NDArray[np.float64]:
        return n * np.log(zeta(tau, x_min)) + tau * sum_log

    a = np.full(x_min.shape, lo)
    b = np.full(x_min.shape, hi)
    for _ in range(60):  # the bracket shrinks by 0.618 per step: 7 * 0.618^60 ~ 2e-12
        c = b - _GOLDEN * (b - a)
        d = a + _GOLDEN * (b - a)
        left = nll(c) < nll(d)  # the minimum lies in [a, d], else in [c, b]
        b = np.where(left, d, b)
        a = np.where(left, a, c)
    return (a + b) / 2


def _scan(
    x: NDArray[np.int64],
    x_min: int | None,
    min_tail: int,
    max_candidates: int,
    tau_bounds: tuple[float, float],
) -> tuple[float, int, int, float]:
    """``(tau, x_min, n_tail, ks)`` of the best fit of sorted sizes ``x``."""
    values, counts = np.unique(x, return_counts=True)
    tail_n = np.cumsum(counts[::-1])[::-1]  # sizes >= values[i]
    log_sum = np.cumsum((counts * np.log(values))[::-1])[::-1]
    if x_min is not None:
        idx = np.array([np.searchsorted(values, x_min)])
        if idx[0] >= values.size:
            raise ValueError(f"x_min={x_min} is larger than every size")
    else:
        idx = np.nonzero(tail_n >= min_tail)[0]
        if idx.size == 0:
            raise ValueError(f"fewer than min_tail={min_tail} sizes: cannot fit a power law")
        if idx.size > max_candidates:
            # Candidates evenly spaced in log(x_min) (small x_min are all kept).
            grid = np.unique(np.geomspace(values[idx[0]], values[idx[-1]], max_candidates).round())
            idx = np.unique(np.searchsorted(values, grid).clip(idx[0], idx[-1]))
    cand = values[idx].astype(np.float64) if x_min is None else np.array([float(x_min)])
    n = tail_n[idx].astype(np.float64)
    taus = _mle_tau(n, log_sum[idx], cand, *tau_bounds)
    ks = np.empty(idx.size)
    for j, (i, tau, xm) in enumerate(zip(idx, taus, cand, strict=True)):
        v = values[i:].astype(np.float64)
        emp_cdf = np.cumsum(counts[i:]) / n[j]
        model_cdf = 1.0 - zeta(tau, v + 1.0) / zeta(tau, xm)
        # Both CDFs jump at the tail's values; compare just before each jump too.
        before = np.concatenate([[0.0], emp_cdf[:-1]])
        model_before = 1.0 - zeta(tau, v) / zeta(tau, xm)
        ks[j] = max(np.abs(emp_cdf - model_cdf).max(), np.abs(before - model_before).max())
    best = int(np.argmin(ks))
    return float(taus[best]), int(cand[best]), int(n[best]), float(ks[best])


#: The upper end of :func:`fit_power_law`'s default search interval for ``tau``.
TAU_MAX = 8.0
#: A fit at or above this sits at that end: it found no power law in the range (all sizes
#: equal, two distinct sizes, a tail steeper than any tau searched). Callers report NaN.
AT_TAU_MAX = 7.99


def fit_power_law(
    sizes: ArrayLike,
    *,
    x_min: int | None = None,
    min_tail: int = 50,
    max_candidates: int = 80,
    n_boot: int = 200,
    ci_level: float = 0.95,
    tau_bounds: tuple[float, float] = (1.0001, TAU_MAX),
    seed: int = 0,
) -> PowerLawFit:
    """Fit ``tau`` (and ``x_min``) to avalanche sizes; see the module docstring.

    Parameters
    ----------
    sizes : array_like
        Positive integers.
    x_min : int or None, optional
        Fix ``x_min`` instead of choosing it by the KS distance.
    min_tail : int, optional
        The fewest sizes a tail may have when choosing ``x_min``.
    max_candidates : int, optional
        ``x_min`` candidates (log-spaced among the distinct sizes).
    n_boot : int, optional
        Bootstrap resamples (0: no interval).
    ci_level : float, optional
        Confidence level of the interval.
    tau_bounds : tuple of (float, float), optional
        Where ``tau`` is looked for.
    seed : int, optional
        Seed of the bootstrap's ``numpy.random.Generator``.

    Returns
    -------
    PowerLawFit
        The fit.
    """
    raw = np.asarray(sizes)
    if raw.dtype.kind == "f" and not (np.isfinite(raw).all() and (raw == np.round(raw)).all()):
        raise ValueError("sizes must be whole numbers >= 1 (found a fraction, NaN or infinity)")
    if raw.dtype.kind not in "iuf" and raw.size:
        raise ValueError(f"sizes must be whole numbers >= 1, not {raw.dtype}")
    if not 0 < ci_level < 1:
        raise ValueError(f"ci_level={ci_level!r} is not allowed: ci_level must be in (0, 1)")
    if not (isinstance(n_boot, int | np.integer) and n_boot >= 0):
        raise ValueError(f"n_boot={n_boot!r} is not allowed: n_boot must be an integer >= 0")
    if x_min is not None and not (isinstance(x_min, int | np.integer) and x_min >= 1):
        raise ValueError(f"x_min={x_min!r} is not allowed: x_min must be None or an integer >= 1")
    if raw.size and raw.max() > 2**62:  # the cast to int64 below would wrap
        raise ValueError(f"sizes must be at most 2**62 (found {raw.max()!r})")
    x = raw.astype(np.int64)
    if x.size == 0:
        raise ValueError("sizes is empty: cannot fit a power law")
    if (x < 1).any():
        raise ValueError(f"sizes must be integers >= 1 (found {int(x.min())})")
    x = np.sort(x)
    tau, xm, n_tail, ks = _scan(x, x_min, min_tail, max_candidates, tau_bounds)
    boots = np.full(n_boot, np.nan)
    if n_boot:
        rng = np.random.default_rng(seed)
        for b in range(n_boot):
            resample = np.sort(rng.choice(x, size=x.size, replace=True))
            try:
                boots[b] = _scan(resample, x_min, min_tail, max_candidates, tau_bounds)[0]
            except ValueError:
                boots[b] = np.nan
    good = boots[np.isfinite(boots)]
    if good.size:
        q = (1 - ci_level) / 2
        ci = (float(np.quantile(good, q)), float(np.quantile(good, 1 - q)))
        boot_std = float(good.std(ddof=1)) if good.size > 1 else float("nan")
    else:
        ci, boot_std = (float("nan"), float("nan")), float("nan")
    return PowerLawFit(
        tau=tau,
        x_min=xm,
        n_tail=n_tail,
        n=int(x.size),
        ks=ks,
        sigma=float((tau - 1) / np.sqrt(n_tail)),
        ci=ci,
        ci_level=ci_level,
        boot_std=boot_std,
        n_boot=n_boot,
    )


def sample_power_law(
    tau: float, x_min: int, size: int, rng: np.random.Generator, *, x_max: int = 10**6
) -> NDArray[np.int64]:
    """Draw from the discrete power law ``P(s) = s^-tau / zeta(tau, x_min)`` by inversion.

    Exact for ``s <= x_max``; the mass above ``x_max`` (``~ x_max^(1 - tau)``)
    is put at ``x_max``. For testing the estimator.

    Parameters
    ----------
    tau : float
        The exponent, > 1.
    x_min : int
        The smallest size.
    size : int
        How many to draw.
    rng : numpy.random.Generator
        The generator to draw from.
    x_max : int, default 10**6
        Where the law is cut.

    Returns
    -------
    ndarray of int64, shape (size,)
        The sizes drawn.

    Raises
    ------
    ValueError
        ``tau <= 1``.
    """
    if tau <= 1:
        raise ValueError(f"tau={tau} is not allowed: tau must be > 1")
    s = np.arange(x_min, x_max + 1, dtype=np.float64)
    cdf = 1.0 - zeta(tau, s + 1.0) / zeta(tau, x_min)
    u = rng.random(size)
    idx = np.searchsorted(cdf, u, side="left").clip(0, s.size - 1)
    return (x_min + idx).astype(np.int64)


@attrs.frozen
class TailComparison:
    """Power law against exponential on the same tail ``s >= x_min`` (Vuong's likelihood-ratio test).

    Attributes
    ----------
    ratio : float
        Log-likelihood ratio ``sum(log P_power - log P_exp)``: > 0
        favours the power law, < 0 the exponential (discrete: geometric).
    p_value : float
        Two-sided p-value of the sign of ``ratio`` (small: the sign is meaningful).
    x_min : int
        Start of the tail compared.
    n_tail : int
        Sizes compared.
    """

    ratio: float
    p_value: float
    x_min: int
    n_tail: int

    @property
    def favours(self) -> str:
        """``"power law"``, ``"exponential"`` or ``"neither"`` (p >= 0.1)."""
        if not self.p_value < 0.1:
            return "neither"
        return "power law" if self.ratio > 0 else "exponential"


def compare_tail(sizes: ArrayLike, x_min: int, tau: float | None = None) -> TailComparison:
    """Compare a power law and an exponential on ``s >= x_min`` (Clauset et al. 2009, section 5).

    Both are fitted by maximum likelihood to the tail: the power law
    ``s^-tau / zeta(tau, x_min)`` (``tau`` fitted unless given) and the
    discrete exponential ``(1 - r) r^(s - x_min)``.

    Parameters
    ----------
    sizes : array_like
        Avalanche sizes (whole numbers >= 1).
    x_min : int
        Start of the tail.
    tau : float or None, default None
        The power law's exponent; None: fitted to the tail.

    Returns
    -------
    TailComparison
        The log-likelihood ratio and its p-value (NaN for fewer than 2 sizes
        in the tail, or a tail of one size).
    """
    from scipy.special import erfc

    x = np.asarray(sizes, dtype=np.int64)
    tail = x[x >= x_min].astype(np.float64)
    n = tail.size
    if n < 2:
        return TailComparison(float("nan"), float("nan"), int(x_min), int(n))
    if tau is None:
        tau = fit_power_law(tail.astype(np.int64), x_min=x_min, n_boot=0).tau
    log_power = -tau * np.log(tail) - np.log(zeta(tau, x_min))
    excess = tail - x_min
    m = excess.mean()
    if m == 0:
        log_exp = np.zeros(n)
    else:
        r = m / (1 + m)
        log_exp = np.log1p(-r) + excess * np.log(r)
    diff = log_power - log_exp
    ratio = float(diff.sum())
    sd = float(diff.std(ddof=1)) * np.sqrt(n)
    # A tail of one size gives no spread to judge the ratio by (its sd is 0, or rounding): no
    # p-value; 0.0 claimed significance.
    one_size = bool(tail.min() == tail.max())
    p = float(erfc(abs(ratio) / (sd * np.sqrt(2)))) if sd > 0 and not one_size else float("nan")
    return TailComparison(ratio, p, int(x_min), int(n))
