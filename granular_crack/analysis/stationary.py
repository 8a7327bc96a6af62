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

``F_av`` is the mean force over the window; its uncertainty is the batch-
means standard error ``std(block means) / sqrt(n_blocks)``, which allows for
the correlation of ``F`` between nearby avalanches as long as a block is
longer than that correlation. ``nu_max`` is the cracked fraction at the end of
the window; when the window runs to the end of the run it is only a lower
bound (``reaches_end``).
"""

from __future__ import annotations

import attrs
import numpy as np
from numpy.typing import ArrayLike

__all__ = ["StationaryWindow", "stationary_window"]


@attrs.frozen
class StationaryWindow:
    """The stationary window of one run.

    Attributes:
        start, stop: first and last avalanche of the window (1-based, inclusive).
        force_mean: ``F_av``, the mean force over the window.
        force_err: its batch-means standard error.
        force_std: the standard deviation of ``F`` over the window (the fluctuations).
        nu_start, nu_end: cracked fraction after avalanches ``start`` and ``stop``.
        nu_max: ``nu_end``, where the stationary regime ends.
        reaches_end: True when the window runs to the last block of the run:
            ``nu_max`` is then a lower bound.
        block, smooth, rel_tol: the detection settings.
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

    @property
    def nu_max(self) -> float:
        """The cracked fraction at the end of the stationary regime."""
        return self.nu_end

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


def stationary_window(
    force: ArrayLike,
    cracked_fraction: ArrayLike | None = None,
    *,
    block: int | None = None,
    smooth: int = 9,
    rel_tol: float = 0.05,
    min_blocks: int = 3,
) -> StationaryWindow:
    """Find the stationary window of a force series (see the module docstring).

    Args:
        force: ``F(t)``, ``(T,)``, the force when avalanche ``t`` starts.
        cracked_fraction: ``nu(t)``, ``(T,)``; needed for ``nu_start``,
            ``nu_end`` (NaN without it).
        block: avalanches per block; default ``clip(T // 20, 10, 100)``.
        smooth: blocks in the running mean (odd is centred; 1: none).
        rel_tol: half-width of the band, relative to the window's mean force.
        min_blocks: the fewest blocks a window may have.

    Raises:
        ValueError: fewer than ``min_blocks`` blocks, or bad settings.
    """
    f = np.asarray(force, dtype=np.float64)
    t = f.size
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
    best = (0, 0)  # (length, -start)
    best_range = (0, min_blocks - 1)
    for i in range(n_blocks):
        lo = hi = smoothed[i]
        for j in range(i, n_blocks):
            lo = min(lo, smoothed[j])
            hi = max(hi, smoothed[j])
            mean = (prefix[j + 1] - prefix[i]) / (j + 1 - i)
            if hi > mean * (1 + rel_tol) or lo < mean * (1 - rel_tol):
                # The band only widens as j grows, but the mean moves: keep looking a little.
                continue
            length = j + 1 - i
            if length >= min_blocks and (length, -i) > best:
                best = (length, -i)
                best_range = (i, j)
    i, j = best_range
    start, stop = i * block + 1, (j + 1) * block
    part = f[start - 1 : stop]
    block_means = means[i : j + 1]
    err = float(block_means.std(ddof=1) / np.sqrt(block_means.size)) if block_means.size > 1 else np.nan
    if cracked_fraction is not None:
        nu = np.asarray(cracked_fraction, dtype=np.float64)
        nu_start, nu_end = float(nu[start - 1]), float(nu[stop - 1])
    else:
        nu_start = nu_end = float("nan")
    return StationaryWindow(
        start=start,
        stop=stop,
        force_mean=float(part.mean()),
        force_err=err,
        force_std=float(part.std()),
        nu_start=nu_start,
        nu_end=nu_end,
        reaches_end=j == n_blocks - 1,
        block=block,
        smooth=smooth,
        rel_tol=rel_tol,
    )
