"""Honest error bars: blocking for time-correlated series, seeds for the disorder.

The force ``F(t)`` of a run is correlated over many avalanches, so the naive
standard error ``std / sqrt(n)`` of its mean is too small. :func:`blocking`
is the Flyvbjerg-Petersen blocking transformation (J. Chem. Phys. 91, 461
(1989)): the series is repeatedly halved by averaging neighbouring pairs;
once the blocks are longer than the correlation, the naive error of the
block means stops growing and is the error of the mean. The level used is
the smallest block length ``B = 2^k`` with ``B^3 > 2 n g_k^2``, where
``g_k`` is the statistical inefficiency estimated at that level (R. M. Lee
et al., Phys. Rev. E 83, 066706 (2011), the criterion of the ``pyblock``
package): longer blocks for a longer correlation, but enough of them that
their variance is still well estimated. (Jonsson's automated test, Phys.
Rev. E 98, 043304 (2018), stops at shorter blocks and gives 1-sigma
intervals that cover the mean of an AR(1) series with ``phi = 0.9`` only
about 61 % of the time; this criterion, 67 %; see ``tests/test_analysis.py``.)

The correlation time reported is the integrated autocorrelation time
``tau_int = g / 2`` with the statistical inefficiency
``g = n err^2 / var`` (``g = 1`` for independent values; for an AR(1)
process with coefficient ``phi``, ``g = (1 + phi) / (1 - phi)`` and
``tau_int ~ -1 / ln(phi)`` when ``phi`` is near 1), in units of the series'
step (avalanches).

An ensemble of runs (seeds) has two sources of scatter: the time noise
within a run and the disorder between samples. :func:`ensemble_mean`
combines them: the error of the mean over seeds is the seed-to-seed
standard deviation over ``sqrt(n_seeds)`` (it contains both), never less
than the runs' own blocking errors allow, and for a single run it is that
run's blocking error alone (the disorder is then unknown, which the result
says).

:func:`linear_drift` tests a window for a trend, with the slope's error
inflated by ``g`` for the correlation of the residuals.
"""

from __future__ import annotations

import math

import attrs
import numpy as np
from numpy.typing import ArrayLike

__all__ = ["BlockingError", "Drift", "EnsembleMean", "blocking", "ensemble_mean", "linear_drift"]

NAN = float("nan")


@attrs.frozen
class BlockingError:
    """The mean of a correlated series and its blocking error.

    Attributes
    ----------
    mean : float
        The mean of the series.
    err : float
        The standard error of the mean (blocking).
    naive_err : float
        ``std / sqrt(n)``, the error if the values were independent.
    tau_int : float
        The integrated autocorrelation time ``g / 2``, in steps.
    inefficiency : float
        ``g = n err^2 / var``: values per independent value.
    level : int
        The chosen blocking level (blocks of ``2**level`` values).
    converged : bool
        False when no level passed the test (too short a series
        for its correlation; ``err`` is then the coarsest level's and a
        lower bound).
    n : int
        Values in the series.
    levels : tuple of float
        The naive error at every level, ``(levels,)``: it grows and
        levels off at ``err`` when the blocks outgrow the correlation.
    """

    mean: float
    err: float
    naive_err: float
    tau_int: float
    inefficiency: float
    level: int
    converged: bool
    n: int
    levels: tuple[float, ...] = ()

    @property
    def effective_n(self) -> float:
        """``n / g``, the number of independent values the series is worth."""
        return self.n / self.inefficiency if self.inefficiency > 0 else NAN


def blocking(x: ArrayLike, *, min_blocks: int = 4) -> BlockingError:
    """The blocking (Flyvbjerg-Petersen) error of the mean of ``x``; see the module docstring.

    Parameters
    ----------
    x : array_like, shape (n,)
        The series, in time order (finite values).
    min_blocks : int, default 4
        The coarsest level kept has at least this many blocks.

    Returns
    -------
    BlockingError
        The error, its levels and whether it converged.

    Raises
    ------
    ValueError
        Fewer than 2 values, or a value that is not finite.
    """
    v = np.asarray(x, dtype=np.float64).ravel()
    n = v.size
    if n < 2:
        raise ValueError(f"a series of {n} values has no error: at least 2 are needed")
    if not np.isfinite(v).all():
        raise ValueError("the series has a NaN or an infinity: blocking needs finite values")
    mean = float(v.mean())
    naive_levels: list[float] = []
    level = v
    # Level 0 always (a series shorter than min_blocks still has its naive error); coarser
    # levels while they keep min_blocks blocks.
    while level.size >= (2 if not naive_levels else max(min_blocks, 2)):
        m = level.size
        naive_levels.append(math.sqrt(float(level.var()) / (m - 1)))
        level = 0.5 * (level[0 : m - 1 : 2] + level[1:m:2])  # pairs; an odd last value is dropped
    naive = np.array(naive_levels)
    if naive[0] == 0:
        return BlockingError(mean, 0.0, 0.0, 0.5, 1.0, 0, True, n, tuple(naive.tolist()))
    g_levels = (naive / naive[0]) ** 2
    block = 2.0 ** np.arange(naive.size)
    passed = np.nonzero(block**3 > 2 * n * g_levels**2)[0]
    converged = passed.size > 0
    chosen = int(passed[0]) if converged else naive.size - 1
    err = float(naive[chosen])
    g = float(g_levels[chosen])
    return BlockingError(
        mean=mean,
        err=err,
        naive_err=float(naive[0]),
        tau_int=g / 2,
        inefficiency=g,
        level=chosen,
        converged=converged,
        n=n,
        levels=tuple(naive.tolist()),
    )


@attrs.frozen
class EnsembleMean:
    """A number averaged over runs (seeds), with an error that holds both the time noise and the disorder.

    Attributes
    ----------
    mean : float
        The mean over runs.
    err : float
        The error of ``mean``: ``max(seed sd, rms run error) / sqrt(runs)``;
        the run's own error for a single run.
    seed_sd : float
        The seed-to-seed standard deviation (NaN for one run).
    run_err : float
        The root mean square of the runs' own (blocking) errors.
    disorder_sd : float
        The part of ``seed_sd`` the time noise does not explain,
        ``sqrt(max(seed_sd^2 - run_err^2, 0))`` (NaN for one run).
    runs : int
        The runs averaged (finite values only).
    """

    mean: float
    err: float
    seed_sd: float
    run_err: float
    disorder_sd: float
    runs: int


def ensemble_mean(values: ArrayLike, errors: ArrayLike | None = None) -> EnsembleMean:
    """Combine one number per run, each with its error; see the module docstring.

    Runs whose value is NaN are left out (a run too short for the window).

    Parameters
    ----------
    values : array_like, shape (runs,)
        One number per run.
    errors : array_like, shape (runs,), or None, default None
        Each run's own (time-noise) error; None: unknown.

    Returns
    -------
    EnsembleMean
        The mean, its error and the parts of the spread.

    Raises
    ------
    ValueError
        ``errors`` of another length than ``values``.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    e = np.full(v.shape, NAN) if errors is None else np.asarray(errors, dtype=np.float64).ravel()
    if e.shape != v.shape:
        raise ValueError(f"errors has {e.size} values for {v.size} values: one error per value is needed")
    if (e < 0).any() or np.isposinf(e).any():  # NaN stays "no error known"
        bad = float(e[(e < 0) | np.isposinf(e)][0])
        raise ValueError(f"errors holds {bad!r}: an error must be >= 0 and finite (NaN: unknown)")
    keep = np.isfinite(v)
    v, e = v[keep], e[keep]
    n = v.size
    if n == 0:
        return EnsembleMean(NAN, NAN, NAN, NAN, NAN, 0)
    good = e[np.isfinite(e)]
    run_err = float(np.sqrt(np.mean(good**2))) if good.size else NAN
    if n == 1:
        return EnsembleMean(float(v[0]), run_err, NAN, run_err, NAN, 1)
    sd = float(v.std(ddof=1))
    spread = max(sd, run_err) if math.isfinite(run_err) else sd
    disorder = math.sqrt(max(sd**2 - run_err**2, 0.0)) if math.isfinite(run_err) else NAN
    return EnsembleMean(float(v.mean()), spread / math.sqrt(n), sd, run_err, disorder, n)


@attrs.frozen
class Drift:
    """A linear trend over a window and whether it is significant.

    Attributes
    ----------
    change : float
        The fitted change of the series over the window (slope times its length).
    err : float
        Its error, allowing for the correlation of the residuals.
    z : float
        ``change / err``.
    p_value : float
        Two-sided (normal) p-value of ``z``.
    tau_int : float
        Integrated autocorrelation time of the residuals (steps).
    mean : float
        The mean of the series.
    """

    change: float
    err: float
    z: float
    p_value: float
    tau_int: float
    mean: float

    @property
    def relative(self) -> float:
        """``change / mean``."""
        return self.change / self.mean if self.mean else NAN

    def significant(self, level: float = 0.01) -> bool:
        """The trend is significant at ``level`` (two-sided).

        Parameters
        ----------
        level : float, optional
            The significance level.

        Returns
        -------
        bool
            ``p_value < level``.
        """
        return bool(self.p_value < level)


def linear_drift(y: ArrayLike, x: ArrayLike | None = None) -> Drift:
    """Least-squares line through ``y`` against ``x``, and whether its slope is significant.

    The slope's ordinary least-squares variance ``s^2 / S_xx`` is multiplied
    by the residuals' statistical inefficiency ``g`` (their blocking error):
    for a slowly varying regressor that is the variance of the slope of a
    correlated series. ``change = slope * (x[-1] - x[0])``.

    Parameters
    ----------
    y : array_like, shape (n,)
        The series (at least 8 values).
    x : array_like, shape (n,), or None, default None
        The regressor; None: the step number ``0 .. n-1``.

    Returns
    -------
    Drift
        The fitted change over the window, its error and p-value.

    Raises
    ------
    ValueError
        Fewer than 8 values, ``x`` of another length, or an ``x`` that does
        not vary.
    """
    v = np.asarray(y, dtype=np.float64).ravel()
    n = v.size
    if n < 8:
        raise ValueError(f"a window of {n} values is too short for a drift test (need >= 8)")
    t = np.arange(n, dtype=np.float64) if x is None else np.asarray(x, dtype=np.float64).ravel()
    if t.shape != v.shape:
        raise ValueError(f"x has {t.size} values for {n} values of y")
    tc = t - t.mean()
    sxx = float(tc @ tc)
    if sxx == 0:
        raise ValueError("x does not vary over the window: no slope can be fitted")
    slope = float(tc @ (v - v.mean())) / sxx
    resid = v - v.mean() - slope * tc
    b = blocking(resid)
    s2 = float(resid @ resid) / (n - 2)
    err_slope = math.sqrt(b.inefficiency * s2 / sxx)
    span = float(t[-1] - t[0])
    change, err = slope * span, err_slope * abs(span)
    z = change / err if err > 0 else (0.0 if change == 0 else math.copysign(math.inf, change))
    p = math.erfc(abs(z) / math.sqrt(2))
    return Drift(change, err, z, p, b.tau_int, float(v.mean()))
