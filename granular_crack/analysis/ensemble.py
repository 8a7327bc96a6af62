"""Statistics of ensembles: one row per run, and seeds pooled per grid point.

``run_statistics`` turns one run into the numbers a sweep's summary table
holds; ``pool`` groups runs that differ only by their seed and combines
them: ``F_av`` as the mean over seeds with its standard error, ``tau`` fitted
to all the stationary-window avalanches of the group at once (one fit of
many avalanches is better than a mean of many noisy fits).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from granular_crack.analysis.powerlaw import fit_power_law
from granular_crack.analysis.stationary import stationary_window

__all__ = ["pool", "run_statistics"]

NAN = float("nan")


def _window_sizes(result: Any) -> tuple[np.ndarray, dict[str, Any]]:
    """Avalanche sizes of the stationary window, and the window's statistics."""
    try:
        w = stationary_window(result.force, result.cracked_fraction)
    except ValueError:
        return np.asarray(result.sizes), {
            "F_av": NAN, "F_av_err": NAN, "nu_max": NAN, "window_start": 0, "window_stop": 0,
        }  # fmt: skip
    stats = {
        "F_av": w.force_mean,
        "F_av_err": w.force_err,
        "nu_max": w.nu_max,
        "window_start": w.start,
        "window_stop": w.stop,
    }
    return np.asarray(result.sizes[w.start - 1 : w.stop]), stats


def run_statistics(result: Any) -> dict[str, Any]:
    """One summary row of a run: size, stop, ``F_av`` with its error, ``nu_max``, ``tau``.

    ``tau`` is the discrete maximum-likelihood exponent of the stationary
    window's avalanches (no bootstrap here: ``tau_sigma`` is the asymptotic
    error); NaN where the run is too short for a window or a fit.
    """
    sizes, stats = _window_sizes(result)
    try:
        fit = fit_power_law(sizes, n_boot=0, min_tail=30)
        tau = {"tau": fit.tau, "tau_sigma": fit.sigma, "x_min": fit.x_min, "n_tail": fit.n_tail}
    except ValueError:
        tau = {"tau": NAN, "tau_sigma": NAN, "x_min": 0, "n_tail": 0}
    return {
        "avalanches": int(result.n_avalanches),
        "stop_reason": result.stop_reason,
        "cracked_fraction": float(result.cracked_fraction[-1]) if result.n_avalanches else 0.0,
        **stats,
        **tau,
        "wall_time": float(result.wall_time),
    }


def pool(
    results: Iterable[Any], by: Sequence[str] = ("alpha", "beta"), *, n_boot: int = 200, seed: int = 0
) -> list[dict[str, Any]]:
    """Pool runs by the scene values ``by``; one row per group, in first-seen order.

    Each row has the group's values, ``runs``, ``F_av`` (mean over runs) with
    ``F_av_err`` (standard error over runs), ``nu_max`` likewise, and ``tau``
    with a bootstrap interval (``tau_lo``, ``tau_hi``) from one fit to every
    run's stationary-window avalanches.
    """
    groups: dict[tuple[Any, ...], list[tuple[np.ndarray, Mapping[str, Any]]]] = {}
    for r in results:
        key = tuple(getattr(r.scene, name) for name in by)
        groups.setdefault(key, []).append(_window_sizes(r))
    rows = []
    for key, members in groups.items():
        f_av = np.array([m[1]["F_av"] for m in members], dtype=np.float64)
        nu = np.array([m[1]["nu_max"] for m in members], dtype=np.float64)
        sizes = np.concatenate([m[0] for m in members])
        try:
            fit = fit_power_law(sizes, n_boot=n_boot, seed=seed, min_tail=30)
            tau = {"tau": fit.tau, "tau_lo": fit.ci[0], "tau_hi": fit.ci[1], "x_min": fit.x_min}
        except ValueError:
            tau = {"tau": NAN, "tau_lo": NAN, "tau_hi": NAN, "x_min": 0}
        rows.append(
            {
                **dict(zip(by, key, strict=True)),
                "runs": len(members),
                "F_av": _mean(f_av),
                "F_av_err": _sem(f_av),
                "nu_max": _mean(nu),
                "nu_max_err": _sem(nu),
                "avalanches_pooled": int(sizes.size),
                **tau,
            }
        )
    return rows


def _mean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else NAN


def _sem(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else NAN
