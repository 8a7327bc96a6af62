"""The force between avalanches: its up and down changes, and its oscillations.

The paper: "the distribution of upward changes can be very well fitted by an
exponential, while the downward changes do not have any clear form"; and for
alpha = 0.1 (not 0.3) "quasi-regular force oscillations occur, which are
especially pronounced in the early stages of the cracking process (small nu)".

The change is ``dF(t) = F(t+1) - F(t)``, between the forces that start two
consecutive avalanches. The oscillation measure is the autocorrelation of the
detrended force over the early stage ``nu`` in ``nu_range``: after the
autocorrelation first crosses zero, its highest peak (``strength``, how
regular) and where it is (``period``), and the relative size of the swings,
``amplitude = std(detrended F) / mean(F)``. Noise, or a force that only
relaxes, gives a peak of the order of ``2 / sqrt(n)``; a quasi-periodic force
gives a clear one at its period. ``measure = strength * amplitude`` combines
both: it is large only for regular *and* large swings.
"""

from __future__ import annotations

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ExponentialFit",
    "ForceChanges",
    "Oscillation",
    "autocorrelation",
    "fit_exponential",
    "force_changes",
    "oscillation",
]


@attrs.frozen
class ExponentialFit:
    """``P(x) = exp(-x / scale) / scale``, ``x > 0``, fitted by maximum likelihood (``scale = mean``).

    Attributes
    ----------
    scale : float
        The mean change.
    n : int
        Changes fitted.
    ks : float
        Kolmogorov-Smirnov distance to the fitted exponential.
    p_value : float
        Lilliefors-corrected p-value of ``ks``: the scale is fitted on
        the same data, so the distance is compared with that of samples
        drawn from the fitted law and refitted
        (:func:`scipy.stats.goodness_of_fit`, ``n_mc`` samples; its
        smallest value is ``1 / (n_mc + 1)``).
    n_mc : int
        The Monte Carlo samples of the test (0: not tested).
    """

    scale: float
    n: int
    ks: float
    p_value: float
    n_mc: int = 0


def fit_exponential(x: ArrayLike, *, n_mc: int = 999, seed: int = 0) -> ExponentialFit:
    """Fit an exponential with its origin at 0 to positive values ``x``, with the Lilliefors test.

    Parameters
    ----------
    x : array_like, shape (n,)
        Positive values.
    n_mc : int, optional
        Monte Carlo samples of the Lilliefors test (0: only the distance).
    seed : int, optional
        Seed of the test's generator.
    """
    from scipy import stats

    v = np.asarray(x, dtype=np.float64)
    if v.size < 2:
        return ExponentialFit(float("nan"), int(v.size), float("nan"), float("nan"))
    scale = float(v.mean())
    ks = float(stats.kstest(v, "expon", args=(0.0, scale)).statistic)
    p = float("nan")
    if n_mc:
        test = stats.goodness_of_fit(
            stats.expon,
            v,
            known_params={"loc": 0.0},
            statistic="ks",
            n_mc_samples=n_mc,
            rng=np.random.default_rng(seed),
        )
        p = float(test.pvalue)
    return ExponentialFit(scale=scale, n=int(v.size), ks=ks, p_value=p, n_mc=n_mc)


@attrs.frozen(eq=False)
class ForceChanges:
    """Up and down changes of the force between consecutive avalanches.

    Attributes
    ----------
    up : ndarray of float64, shape (n_up,)
        ``dF > 0``.
    down : ndarray of float64, shape (n_down,)
        ``-dF`` for ``dF < 0`` (magnitudes).
    up_fit : ExponentialFit
        The exponential fit of ``up`` (the paper's).
    down_fit : ExponentialFit
        The same fit of ``down``, for comparison (the paper finds none fits).
    """

    up: NDArray[np.float64]
    down: NDArray[np.float64]
    up_fit: ExponentialFit
    down_fit: ExponentialFit


def force_changes(
    force: ArrayLike, window: tuple[int, int] | None = None, *, n_mc: int = 199
) -> ForceChanges:
    """The changes ``F(t+1) - F(t)`` within ``window`` (inclusive avalanche numbers; default all).

    ``n_mc``: Monte Carlo samples of the Lilliefors tests of the two exponential fits.
    """
    f = np.asarray(force, dtype=np.float64)
    if window is not None:
        f = f[max(window[0], 1) - 1 : window[1]]
    d = np.diff(f)
    up, down = d[d > 0], -d[d < 0]
    return ForceChanges(
        up=up, down=down, up_fit=fit_exponential(up, n_mc=n_mc), down_fit=fit_exponential(down, n_mc=n_mc)
    )


@attrs.frozen(eq=False)
class Oscillation:
    """The oscillation measure of a force series.

    Attributes
    ----------
    strength : float
        Highest autocorrelation after its first zero crossing (in [-1, 1]).
    period : int
        The lag of that peak, in avalanches.
    amplitude : float
        ``std`` of the detrended force over its mean, the size of the swings.
    noise : float
        ``2 / sqrt(n)``, the size of a peak noise would give.
    n : int
        Avalanches used.
    window : tuple of (int, int)
        First and last avalanche used (inclusive).
    acf : ndarray of float64
        The autocorrelation, lags ``0 .. max_lag``.
    """

    strength: float
    period: int
    amplitude: float
    noise: float
    n: int
    window: tuple[int, int]
    acf: NDArray[np.float64]

    @property
    def measure(self) -> float:
        """``strength * amplitude``: regular and large swings."""
        return self.strength * self.amplitude

    @property
    def significant(self) -> bool:
        """``strength`` stands well above the noise level (more than twice it)."""
        return bool(self.strength > 2 * self.noise)


def autocorrelation(x: ArrayLike, max_lag: int) -> NDArray[np.float64]:
    """Normalised autocorrelation of ``x`` at lags ``0 .. max_lag`` (by FFT, biased estimator)."""
    v = np.asarray(x, dtype=np.float64)
    v = v - v.mean()
    n = v.size
    size = 1 << (2 * n - 1).bit_length()
    spec = np.fft.rfft(v, size)
    acf = np.fft.irfft(spec * np.conj(spec), size)[: max_lag + 1]
    return acf / acf[0] if acf[0] > 0 else np.zeros(max_lag + 1)


def oscillation(
    force: ArrayLike,
    cracked_fraction: ArrayLike | None = None,
    *,
    nu_range: tuple[float, float] = (0.0, 0.3),
    window: tuple[int, int] | None = None,
    max_lag: int | None = None,
) -> Oscillation:
    """The oscillation measure of ``F(t)`` over the early stage (see the module docstring).

    Parameters
    ----------
    force : array_like, shape (T,)
        ``F(t)``.
    cracked_fraction : array_like or None, optional
        ``nu(t)``; the avalanches with ``nu`` in
        ``nu_range`` are used (all if None).
    nu_range : tuple of (float, float), default (0.0, 0.3)
        The early stage, as an inclusive range of ``nu``.
    window : tuple of (int, int) or None, optional
        Inclusive avalanche numbers to use instead of ``nu_range``.
    max_lag : int or None, optional
        Longest lag looked at (default a quarter of the series).
    """
    f = np.asarray(force, dtype=np.float64)
    if window is not None:
        lo, hi = max(window[0], 1), min(window[1], f.size)
    elif cracked_fraction is not None:
        nu = np.asarray(cracked_fraction, dtype=np.float64)
        inside = np.nonzero((nu >= nu_range[0]) & (nu <= nu_range[1]))[0]
        if inside.size == 0:
            raise ValueError(f"no avalanche has nu in {nu_range}")
        lo, hi = int(inside[0]) + 1, int(inside[-1]) + 1
    else:
        lo, hi = 1, f.size
    part = f[lo - 1 : hi]
    n = part.size
    if n < 16:
        raise ValueError(f"{n} avalanches are too few for an oscillation measure (need >= 16)")
    from scipy import signal

    max_lag = max_lag or n // 4
    detrended = signal.detrend(part)
    amplitude = float(detrended.std() / part.mean()) if part.mean() > 0 else float("nan")
    acf = autocorrelation(detrended, max_lag)
    below = np.nonzero(acf <= 0)[0]
    if below.size == 0:
        return Oscillation(0.0, 0, amplitude, 2 / np.sqrt(n), n, (lo, hi), acf)
    first_zero = int(below[0])
    peak = first_zero + int(np.argmax(acf[first_zero:]))
    return Oscillation(float(acf[peak]), peak, amplitude, 2 / np.sqrt(n), n, (lo, hi), acf)
