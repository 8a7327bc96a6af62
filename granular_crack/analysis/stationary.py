"""The stationary cracking regime: where the force fluctuates around a constant ``F_av``.

The paper (200 x 200, alpha 0.9, beta 0.25): "the force fluctuates around a
nearly time-independent value F_av ~ 0.55 ... at least from t = 1000 to
t = 5000", after a transient where it drops and rises again, and the regime
holds while the cracked fraction ``nu < nu_max``.

Detection, in avalanche time ``t``:

1. cut the force series ``F(t)`` into blocks of ``block`` avalanches and take
   each block's mean;
2. smooth the block means with a centred running mean over ``smooth`` blocks
   (default 9: the force rises slowly after every drop, and at alpha = 0.1
   it oscillates with a period of about 170 avalanches; smoothing over ~900
   avalanches keeps one deep drop, or the phase of an oscillation, from
   cutting the window);
3. the stationary window is the longest run of consecutive blocks whose
   smoothed means all lie within ``rel_tol`` (relative) of the mean force
   over the run (ties: the earliest).

4. the detector refuses a window in which ``F`` still drifts: a straight
   line through ``F(t)`` over the window must not change significantly
   (:func:`~granular_crack.analysis.errors.linear_drift`, the slope's error
   allowing for the correlation; level 0.01). While it does, the window
   loses a block at whichever end leaves the smaller drift; when fewer than
   ``min_blocks`` remain, no window is found.

``F_av`` is the mean force over the window; its uncertainty is the blocking
error (:func:`~granular_crack.analysis.errors.blocking`), with the
correlation time of ``F`` reported beside it.

**Windows by nu.** A window of fixed avalanche numbers means different
stages at different sizes (avalanches 1000-5000 are nu 0.14-0.60 at
L = 200 but 0.03-0.11 at L = 500); the transient ends near nu 0.1-0.15 at
every size. :func:`nu_window` takes the avalanches whose cracked fraction
lies in a range of nu (default ``NU_WINDOW = (0.15, 0.5)``), with the same
error and drift test; it is the window to use when runs of different sizes
are compared.

**nu_max.** The paper's "the regime holds while nu < nu_max" is read as the
onset of the final rise of ``<F>(nu)``: :func:`rise_onset` bins ``F`` by nu,
averages over runs and fits a continuous two-segment line (a slow drift,
then the final rise) whose breakpoint is ``nu_max``; its error is a
bootstrap over runs. (The older ``StationaryWindow.nu_end``, where the 5 %
band of one run ends, is kept for reference.)
"""

from __future__ import annotations

from collections.abc import Sequence

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from granular_crack.analysis.errors import Drift, blocking, linear_drift

#: The nu range of ``F_av`` when runs of different sizes are compared.
NU_WINDOW = (0.15, 0.5)
#: The level below which the drift over a window counts as significant.
DRIFT_LEVEL = 0.01


class NonStationaryError(ValueError):
    """The force still drifts significantly over the window asked for."""


__all__ = [
    "DRIFT_LEVEL",
    "NU_WINDOW",
    "NonStationaryError",
    "RiseOnset",
    "StationaryWindow",
    "force_by_nu",
    "nu_window",
    "rise_onset",
    "stationary_window",
]


@attrs.frozen
class StationaryWindow:
    """The stationary window of one run.

    Attributes
    ----------
    start, stop : int
        First and last avalanche of the window (1-based, inclusive).
    force_mean : float
        ``F_av``, the mean force over the window.
    force_err : float
        Its blocking error (see the module docstring).
    force_std : float
        The standard deviation of ``F`` over the window (the fluctuations).
    nu_start, nu_end : float
        Cracked fraction after avalanches ``start`` and ``stop``.
    reaches_end : bool
        True when the window runs to the last block of the run:
        ``nu_end`` is then a lower bound of where the regime ends.
    block, smooth, rel_tol : int, int, float
        The detection settings (0 for a window by nu).
    tau_int : float
        The integrated autocorrelation time of ``F`` in the window (avalanches).
    drift : Drift or None
        The linear trend of ``F`` over the window (:class:`~granular_crack.analysis.errors.Drift`).
    """

    start: int
    stop: int
    force_mean: float
    force_err: float
    force_std: float
    nu_start: float
    nu_end: float
    reaches_end: bool
    block: int
    smooth: int
    rel_tol: float
    tau_int: float = float("nan")
    drift: Drift | None = None

    @property
    def nu_max(self) -> float:
        """``nu_end``: where this run's window ends (see :func:`rise_onset` for the fitted ``nu_max``)."""
        return self.nu_end

    @property
    def stationary(self) -> bool:
        """No significant drift over the window (at :data:`DRIFT_LEVEL`)."""
        return self.drift is None or not self.drift.significant(DRIFT_LEVEL)

    @property
    def length(self) -> int:
        """Avalanches in the window."""
        return self.stop - self.start + 1


def _running_mean(x: np.ndarray, width: int) -> np.ndarray:
    if width <= 1 or x.size == 0:
        return x.copy()
    half = width // 2
    padded = np.concatenate([np.full(half, x[0]), x, np.full(width - 1 - half, x[-1])])
    kernel = np.ones(width) / width
    return np.convolve(padded, kernel, mode="valid")


def _longest_without_drift(
    f: NDArray[np.float64],
    means: NDArray[np.float64],
    block: int,
    candidates: list[tuple[int, int, int]],
    check: bool,
) -> tuple[int, int, Drift | None]:
    """The first (longest, earliest) candidate window of blocks ``i..j`` whose force does not drift.

    A quick screen first: the slope of the block means with its error from
    prefix sums (the blocks' correlation from their high-pass residuals),
    then the full :func:`~granular_crack.analysis.errors.linear_drift` of
    the window's avalanches confirms.
    """
    k = np.arange(means.size, dtype=np.float64)
    c1, ck, ckk = (np.concatenate([[0.0], np.cumsum(v)]) for v in (np.ones_like(k), k, k * k))
    cy, cky, cyy = (np.concatenate([[0.0], np.cumsum(v)]) for v in (means, k * means, means * means))
    # The blocks' own correlation, with the slow trend taken out (a centred running mean of 9 blocks).
    g = max(blocking(means - _running_mean(means, 9)).inefficiency, 1.0) if means.size > 2 else 1.0
    checked = 0
    last: Drift | None = None
    for _, i, j in candidates:
        if (j + 1 - i) * block < 8:
            return i, j, None
        m = j + 1 - i
        if m > 3:
            s1, sk, skk = c1[j + 1] - c1[i], ck[j + 1] - ck[i], ckk[j + 1] - ckk[i]
            sy, sky, syy = cy[j + 1] - cy[i], cky[j + 1] - cky[i], cyy[j + 1] - cyy[i]
            sxx = skk - sk * sk / s1
            sxy = sky - sk * sy / s1
            slope = sxy / sxx
            resid = max(syy - sy * sy / s1 - slope * sxy, 0.0) / (m - 2)
            z = slope * np.sqrt(sxx / (g * resid)) if resid > 0 else np.inf
            if abs(z) > 3.5:  # well past the 1 % level: skip without the full test
                continue
        last = linear_drift(f[i * block : (j + 1) * block])
        checked += 1
        if not last.significant(DRIFT_LEVEL):
            return i, j, last
        if checked >= 200:
            break
    if not check:  # the longest window in the band, drift and all
        _, i, j = candidates[0]
        return i, j, linear_drift(f[i * block : (j + 1) * block])
    change = f"by {last.change:+.4g} +- {last.err:.2g} (p = {last.p_value:.2g}) " if last else ""
    raise NonStationaryError(
        f"no stationary window: F still drifts {change}over every window within the band"
    )


def stationary_window(
    force: ArrayLike,
    cracked_fraction: ArrayLike | None = None,
    *,
    block: int | None = None,
    smooth: int = 9,
    rel_tol: float = 0.05,
    min_blocks: int = 3,
    check: bool = True,
) -> StationaryWindow:
    """Find the stationary window of a force series (see the module docstring).

    Parameters
    ----------
    force : array_like, shape (T,)
        ``F(t)``, the force when avalanche ``t`` starts.
    cracked_fraction : array_like, shape (T,), or None, optional
        ``nu(t)``; needed for ``nu_start``, ``nu_end`` (NaN without it).
    block : int or None, optional
        Avalanches per block; default ``clip(T // 20, 10, 100)``.
    smooth : int, optional
        Blocks in the running mean (odd is centred; 1: none).
    rel_tol : float, optional
        Half-width of the band, relative to the window's mean force.
    min_blocks : int, optional
        The fewest blocks a window may have.
    check : bool, optional
        Refuse a drifting window; with False, when every window in
        the band drifts, the longest is returned and ``stationary`` is False.

    Returns
    -------
    StationaryWindow
        The window and ``F_av`` on it.

    Raises
    ------
    NonStationaryError
        ``check`` and every candidate window drifts significantly.
    ValueError
        Fewer than ``min_blocks`` blocks, or bad settings.
    """
    f = np.asarray(force, dtype=np.float64)
    t = f.size
    if cracked_fraction is not None and np.size(cracked_fraction) != t:  # (was a bare IndexError)
        raise ValueError(
            f"force has {t} values and cracked_fraction {np.size(cracked_fraction)}: they must match"
        )
    if block is None:
        block = int(np.clip(t // 20, 10, 100))
    if block < 1:
        raise ValueError(f"block={block} is not allowed: block must be an integer >= 1")
    if not 0 < rel_tol < 1:
        raise ValueError(f"rel_tol={rel_tol} is not allowed: rel_tol must be in (0, 1)")
    n_blocks = t // block
    if n_blocks < min_blocks:
        raise ValueError(
            f"the run has {t} avalanches: at least min_blocks * block = {min_blocks * block} are needed"
        )
    means = f[: n_blocks * block].reshape(n_blocks, block).mean(axis=1)
    smoothed = _running_mean(means, smooth)
    prefix = np.concatenate([[0.0], np.cumsum(means)])
    if not np.isfinite(f).all():
        raise ValueError("force has a NaN or an infinity: the force of a run is finite")
    candidates = []  # (length, start block, stop block) of every window inside its band
    for i in range(n_blocks):
        lo = hi = smoothed[i]
        for j in range(i, n_blocks):
            lo = min(lo, smoothed[j])
            hi = max(hi, smoothed[j])
            mean = (prefix[j + 1] - prefix[i]) / (j + 1 - i)
            if hi > mean * (1 + rel_tol) or lo < mean * (1 - rel_tol):
                # The band only widens as j grows, but the mean moves: keep looking a little.
                continue
            if j + 1 - i >= min_blocks:
                candidates.append((j + 1 - i, i, j))
    if not candidates:
        candidates = [(min_blocks, 0, min_blocks - 1)]
    candidates.sort(key=lambda c: (-c[0], c[1]))
    # Refuse a drifting window: the longest one in its band that does not drift.
    i, j, drift = _longest_without_drift(f, means, block, candidates, check)
    start, stop = i * block + 1, (j + 1) * block
    part = f[start - 1 : stop]
    err = blocking(part)
    if cracked_fraction is not None:
        nu = np.asarray(cracked_fraction, dtype=np.float64)
        nu_start, nu_end = float(nu[start - 1]), float(nu[stop - 1])
    else:
        nu_start = nu_end = float("nan")
    return StationaryWindow(
        start=start,
        stop=stop,
        force_mean=float(part.mean()),
        force_err=err.err,
        force_std=float(part.std()),
        nu_start=nu_start,
        nu_end=nu_end,
        reaches_end=j == n_blocks - 1,
        block=block,
        smooth=smooth,
        rel_tol=rel_tol,
        tau_int=err.tau_int,
        drift=drift,
    )


def nu_window(
    force: ArrayLike,
    cracked_fraction: ArrayLike,
    nu_range: tuple[float, float] = NU_WINDOW,
    *,
    check: bool = True,
) -> StationaryWindow:
    """``F_av`` over the avalanches whose cracked fraction ``nu(t)`` lies in ``nu_range`` (inclusive).

    Parameters
    ----------
    force : array_like, shape (T,)
        ``F(t)``.
    cracked_fraction : array_like, shape (T,)
        ``nu(t)``, after avalanche ``t`` (non-decreasing).
    nu_range : tuple of (float, float), optional
        ``(lo, hi)`` with ``0 <= lo < hi <= 1``.
    check : bool, optional
        Raise when ``F`` drifts significantly over the window
        (:data:`DRIFT_LEVEL`); with False the window is returned and
        ``stationary`` says so.

    Returns
    -------
    StationaryWindow
        ``F_av`` on the window, with its error.

    Raises
    ------
    ValueError
        The run does not reach ``hi`` (the window would be cut
        short), fewer than 8 avalanches fall in the window, or a bad range.
    NonStationaryError
        ``check`` and the force drifts over the window.
    """
    lo, hi = (float(v) for v in nu_range)
    if not 0 <= lo < hi <= 1:
        raise ValueError(f"nu_range={nu_range!r} is not allowed: it must be (lo, hi) with 0 <= lo < hi <= 1")
    f = np.asarray(force, dtype=np.float64)
    nu = np.asarray(cracked_fraction, dtype=np.float64)
    if f.shape != nu.shape:
        raise ValueError(f"force has {f.size} values and cracked_fraction {nu.size}: they must match")
    if nu.size == 0 or nu[-1] < hi:
        end = float(nu[-1]) if nu.size else 0.0
        raise ValueError(f"the run ends at nu = {end:.3g}, before the window's end nu = {hi:g}")
    inside = np.nonzero((nu >= lo) & (nu <= hi))[0]
    if inside.size < 8:
        raise ValueError(f"only {inside.size} avalanches have nu in {nu_range}: at least 8 are needed")
    start, stop = int(inside[0]) + 1, int(inside[-1]) + 1
    part = f[start - 1 : stop]
    err = blocking(part)
    drift = linear_drift(part)
    if check and drift.significant(DRIFT_LEVEL):
        raise NonStationaryError(
            f"F drifts by {drift.change:+.4g} +- {drift.err:.2g} ({100 * drift.relative:+.1f} %, "
            f"p = {drift.p_value:.2g}) over nu in [{lo:g}, {hi:g}] (avalanches {start}..{stop}): "
            "not a stationary window"
        )
    return StationaryWindow(
        start=start,
        stop=stop,
        force_mean=float(part.mean()),
        force_err=err.err,
        force_std=float(part.std()),
        nu_start=float(nu[start - 1]),
        nu_end=float(nu[stop - 1]),
        reaches_end=stop == f.size,
        block=0,
        smooth=0,
        rel_tol=0.0,
        tau_int=err.tau_int,
        drift=drift,
    )


def force_by_nu(force: ArrayLike, cracked_fraction: ArrayLike, edges: ArrayLike) -> NDArray[np.float64]:
    """Mean ``F`` in each nu bin ``[edges[b], edges[b+1])``; NaN when empty.

    Parameters
    ----------
    force : array_like, shape (T,)
        ``F(t)``.
    cracked_fraction : array_like, shape (T,)
        ``nu(t)``.
    edges : array_like, shape (bins + 1,)
        The bin edges in ``nu``, ascending.

    Returns
    -------
    ndarray of float64, shape (bins,)
        The mean force of the avalanches in each bin.
    """
    f = np.asarray(force, dtype=np.float64)
    nu = np.asarray(cracked_fraction, dtype=np.float64)
    e = np.asarray(edges, dtype=np.float64)
    idx = np.searchsorted(e, nu, side="right") - 1
    ok = (idx >= 0) & (idx < e.size - 1)
    sums = np.bincount(idx[ok], weights=f[ok], minlength=e.size - 1)
    counts = np.bincount(idx[ok], minlength=e.size - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


@attrs.frozen(eq=False)
class RiseOnset:
    """``nu_max``: the onset of the final rise of ``<F>(nu)``, from a two-segment fit.

    Attributes
    ----------
    nu_max : float
        The breakpoint of the fit.
    err : float
        Its bootstrap standard error over runs (NaN for one run).
    ci : tuple of (float, float)
        68 % bootstrap interval ``(lo, hi)`` (NaN for one run).
    force_at : float
        The fitted ``<F>`` at the breakpoint.
    slopes : tuple of (float, float)
        ``d<F>/dnu`` before and after it.
    runs : int
        The runs averaged.
    nu_range : tuple of (float, float)
        The range of nu fitted.
    centers, mean : ndarray of float64, shape (bins,)
        The binned curve that was fitted.
    """

    nu_max: float
    err: float
    ci: tuple[float, float]
    force_at: float
    slopes: tuple[float, float]
    runs: int
    nu_range: tuple[float, float]
    centers: NDArray[np.float64]
    mean: NDArray[np.float64]


def _segmented(
    x: NDArray[np.float64], y: NDArray[np.float64], grid: NDArray[np.float64]
) -> tuple[float, ...]:
    """Least-squares continuous two-segment line; the breakpoint from ``grid``: ``(x0, y0, b1, b2)``.

    For each breakpoint the line is linear in ``(y0, b1, b2)``: all of them
    are solved at once from their 3 x 3 normal equations.
    """
    # Each segment needs two points of its own (and a bin of sparse runs may be empty).
    grid = grid[
        ((x[None, :] < grid[:, None]).sum(axis=1) >= 2) & ((x[None, :] > grid[:, None]).sum(axis=1) >= 2)
    ]
    if grid.size == 0:
        raise ValueError("too few nu bins hold avalanches for a two-segment fit")
    d = x[None, :] - grid[:, None]  # (grid, points)
    design = np.stack([np.ones_like(d), np.minimum(d, 0.0), np.maximum(d, 0.0)], axis=-1)
    gram = np.einsum("gpi,gpj->gij", design, design)
    rhs = np.einsum("gpi,p->gi", design, y)
    coef = np.linalg.solve(gram, rhs[..., None])[..., 0]
    sse = float(y @ y) - np.einsum("gi,gi->g", coef, rhs)
    best = int(np.argmin(sse))
    return float(grid[best]), float(coef[best, 0]), float(coef[best, 1]), float(coef[best, 2])


def rise_onset(
    forces: Sequence[ArrayLike],
    cracked_fractions: Sequence[ArrayLike],
    *,
    nu_range: tuple[float, float] = (0.15, 0.95),
    bins: int = 80,
    n_boot: int = 200,
    seed: int = 0,
) -> RiseOnset:
    """Fit ``nu_max``, the onset of the final rise of ``<F>(nu)``, to one or more runs.

    ``F`` is averaged in ``bins`` equal bins of nu over ``nu_range``, per run
    and then over runs; a continuous line of two segments is fitted by least
    squares, the breakpoint on a grid of a tenth of a bin. Its error is the
    standard deviation of the breakpoint over ``n_boot`` resamples of the
    runs (with replacement), so it holds the run-to-run (disorder) scatter;
    a single run gets no error.

    Parameters
    ----------
    forces, cracked_fractions : sequence of array_like
        One ``F(t)`` and one ``nu(t)`` per run.
    nu_range : tuple of (float, float), optional
        Where to fit; every run must reach its end.
    bins : int, optional
        nu bins in ``nu_range``.
    n_boot : int, optional
        Bootstrap resamples of the runs.
    seed : int, optional
        Seed of the bootstrap's generator.

    Returns
    -------
    RiseOnset
        ``nu_max`` and the fit.

    Raises
    ------
    ValueError
        No run, a run that ends before ``nu_range[1]``, or too few bins.
    """
    lo, hi = nu_range
    if not 0 <= lo < hi <= 1:
        raise ValueError(f"nu_range={nu_range!r} is not allowed: it must be (lo, hi) with 0 <= lo < hi <= 1")
    if bins < 6:
        raise ValueError(f"bins={bins} is not allowed: at least 6 bins are needed")
    if len(forces) != len(cracked_fractions) or not forces:
        raise ValueError("give one force series and one cracked-fraction series per run (at least one run)")
    edges = np.linspace(lo, hi, bins + 1)
    curves = []
    for f, nu in zip(forces, cracked_fractions, strict=True):
        nu_a = np.asarray(nu, dtype=np.float64)
        if nu_a.size == 0 or nu_a[-1] < hi:
            end = float(nu_a[-1]) if nu_a.size else 0.0
            raise ValueError(f"a run ends at nu = {end:.3g}, before the fit's end nu = {hi:g}")
        curves.append(force_by_nu(f, nu_a, edges))
    table = np.array(curves)
    centers = 0.5 * (edges[:-1] + edges[1:])
    # The breakpoint stays a bin away from the ends, so that each segment has points.
    grid = np.linspace(centers[1], centers[-2], 10 * (bins - 3) + 1)

    def column_means(rows: NDArray[np.float64]) -> NDArray[np.float64]:
        ok = np.isfinite(rows)
        count = ok.sum(axis=0)
        total = np.where(ok, rows, 0.0).sum(axis=0)
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)

    def fit(rows: NDArray[np.float64]) -> tuple[float, ...]:
        y = column_means(rows)
        ok = np.isfinite(y)
        return _segmented(centers[ok], y[ok], grid)

    x0, y0, b1, b2 = fit(table)
    n = table.shape[0]
    err, ci = float("nan"), (float("nan"), float("nan"))
    if n > 1 and n_boot:
        rng = np.random.default_rng(seed)
        boots = np.array([fit(table[rng.integers(0, n, n)])[0] for _ in range(n_boot)])
        err = float(boots.std(ddof=1))
        ci = (float(np.quantile(boots, 0.16)), float(np.quantile(boots, 0.84)))
    mean = column_means(table)
    return RiseOnset(x0, err, ci, y0, (b1, b2), n, (float(lo), float(hi)), centers, mean)
