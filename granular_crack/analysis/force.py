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

The threshold ``2 / sqrt(n)`` assumes white noise, but ``F(t)`` is strongly
correlated from one avalanche to the next, so most red-noise series pass it.
:func:`spectral_peak` is the test to use for "is it periodic": the
periodogram of the detrended force against the spectrum of an AR(1) process
fitted to the same series (red noise, as Torrence and Compo 1998 do for
geophysical series), with a p-value for the highest peak that accounts for
every frequency looked at.
"""

from __future__ import annotations

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ExponentialFit",
    "ForceChanges",
    "Oscillation",
    "SpectralPeak",
    "autocorrelation",
    "fit_exponential",
    "force_changes",
    "oscillation",
    "spectral_peak",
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

    Returns
    -------
    ExponentialFit
        The scale and the test.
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
    """The changes ``F(t+1) - F(t)`` within ``window``, and exponential fits of each sign.

    Parameters
    ----------
    force : array_like, shape (T,)
        ``F(t)``.
    window : tuple of (int, int) or None, default None
        Inclusive avalanche numbers; None: the whole run.
    n_mc : int, default 199
        Monte Carlo samples of the Lilliefors tests of the two exponential fits.

    Returns
    -------
    ForceChanges
        The rises, the drops (as magnitudes) and their fits.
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
    """Normalised autocorrelation of ``x`` at lags ``0 .. max_lag`` (by FFT, biased estimator).

    Parameters
    ----------
    x : array_like, shape (n,)
        The series.
    max_lag : int
        The longest lag.

    Returns
    -------
    ndarray of float64, shape (max_lag + 1,)
        The autocorrelation, 1 at lag 0 (all 0 for a constant series).
    """
    v = np.asarray(x, dtype=np.float64)
    v = v - v.mean()
    n = v.size
    size = 1 << (2 * n - 1).bit_length()
    spec = np.fft.rfft(v, size)
    acf = np.fft.irfft(spec * np.conj(spec), size)[: max_lag + 1]
    return acf / acf[0] if acf[0] > 0 else np.zeros(max_lag + 1)


def _stage(
    force: ArrayLike,
    cracked_fraction: ArrayLike | None,
    nu_range: tuple[float, float],
    window: tuple[int, int] | None,
) -> tuple[NDArray[np.float64], int, int]:
    """``(F over the stage, first, last)``: avalanches ``first..last`` (inclusive, from 1).

    The stage is ``window`` if given, else the avalanches with ``nu`` in
    ``nu_range`` (all of them without ``cracked_fraction``).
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
    return f[lo - 1 : hi], lo, hi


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

    Returns
    -------
    Oscillation
        The measure.
    """
    part, lo, hi = _stage(force, cracked_fraction, nu_range, window)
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


@attrs.frozen
class SpectralPeak:
    """The highest peak of a force series' periodogram over a red-noise (AR(1)) spectrum.

    Attributes
    ----------
    period : float
        ``1 / f`` of the peak, in avalanches.
    ratio : float
        Periodogram over the AR(1) spectrum at the peak; under the null
        each frequency's ratio is exponentially distributed with mean 1.
    p_value : float
        Probability that red noise gives a ratio this high at any of the
        ``n_freq`` frequencies looked at: ``1 - (1 - exp(-ratio))^n_freq``.
    phi : float
        Lag-1 autocorrelation of the AR(1) null, fitted to the series.
    n_freq : int
        Frequencies looked at (periods from 2 to ``n / min_cycles``).
    n : int
        Avalanches used.
    window : tuple of (int, int)
        First and last avalanche used (inclusive).
    """

    period: float
    ratio: float
    p_value: float
    phi: float
    n_freq: int
    n: int
    window: tuple[int, int]

    @property
    def significant(self) -> bool:
        """The peak is unlikely for red noise: ``p_value < 0.01``."""
        return bool(self.p_value < 0.01)


def spectral_peak(
    force: ArrayLike,
    cracked_fraction: ArrayLike | None = None,
    *,
    nu_range: tuple[float, float] = (0.0, 0.3),
    window: tuple[int, int] | None = None,
    min_cycles: float = 3.0,
) -> SpectralPeak:
    """The most significant periodicity of ``F(t)`` against red noise.

    The force over the window is detrended (a straight line), its
    periodogram taken at the Fourier frequencies ``k / n``, and each ordinate
    divided by the one-sided spectrum ``2 s^2 / (1 + phi^2 - 2 phi cos 2 pi f)``
    of an AR(1) process with the series' lag-1 autocorrelation ``phi`` and
    variance (``s^2 = var (1 - phi^2)``). The peak is the largest ratio among
    the periods from 2 avalanches to ``n / min_cycles``.

    Parameters
    ----------
    force : array_like, shape (T,)
        ``F(t)``.
    cracked_fraction : array_like or None, optional
        ``nu(t)``; the avalanches with ``nu`` in ``nu_range`` are used (all if None).
    nu_range : tuple of (float, float), optional
        The ``nu`` window.
    window : tuple of (int, int) or None, optional
        Inclusive avalanche numbers to use instead of ``nu_range``.
    min_cycles : float, optional
        Fewest cycles of a period inside the window for it to be looked at.

    Returns
    -------
    SpectralPeak
        The peak, its period and its p-value.

    Raises
    ------
    ValueError
        If fewer than 32 avalanches fall in the window, or the window holds no
        avalanche.
    """
    part, lo, hi = _stage(force, cracked_fraction, nu_range, window)
    n = part.size
    if n < 32:
        raise ValueError(f"{n} avalanches are too few for a spectral peak (need >= 32)")
    from scipy import signal

    x = signal.detrend(part)
    var = float(x.var())
    if var <= (1e-12 * float(np.abs(part).max())) ** 2:  # a straight line, up to rounding: nothing periodic
        return SpectralPeak(float("nan"), 0.0, 1.0, 0.0, 0, n, (lo, hi))
    phi = float(np.clip(np.dot(x[:-1], x[1:]) / np.dot(x, x), -0.99, 0.99))
    freq, power = signal.periodogram(x, fs=1.0, detrend=False, scaling="density")
    # Periods 2 < 1/f <= n / min_cycles: f = 0 and the Nyquist ordinate are not Exp(1) under the null.
    use = (freq >= min_cycles / n) & (freq < 0.5)
    if not use.any():
        raise ValueError(f"{n} avalanches hold no period of at least {min_cycles:g} cycles")
    freq, power = freq[use], power[use]
    null = 2 * var * (1 - phi**2) / (1 + phi**2 - 2 * phi * np.cos(2 * np.pi * freq))
    ratio = power / null
    k = int(np.argmax(ratio))
    m = int(freq.size)
    # P(max of m Exp(1) >= r) = 1 - (1 - e^-r)^m, computed without cancellation.
    p_value = float(-np.expm1(m * np.log1p(-np.exp(-ratio[k]))))
    return SpectralPeak(float(1 / freq[k]), float(ratio[k]), p_value, phi, m, n, (lo, hi))
