"""Statistics of ensembles: one row per run, and seeds pooled per grid point.

``run_statistics`` turns one run into the numbers a sweep's summary table
holds: ``F_av`` over the detected stationary window and over the nu window
:data:`~granular_crack.analysis.stationary.NU_WINDOW`, each with its
blocking error and the correlation time of ``F``; ``nu_max`` (the fitted
onset of the final rise, where the run goes far enough); ``tau``.

``pool`` groups runs that differ only by their seed and combines them:
``F_av`` as the mean over seeds whose error holds both the time noise and
the seed-to-seed (disorder) spread
(:func:`~granular_crack.analysis.errors.ensemble_mean`), ``nu_max`` fitted
to the ensemble's ``<F>(nu)`` with a bootstrap over seeds, ``tau`` fitted to
all the window avalanches of the group at once (one fit of many avalanches
is better than a mean of many noisy fits). Where the runs pooled have
different sizes, the windows are taken by nu, not by avalanche number
(``window="auto"``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from granular_crack.analysis.errors import ensemble_mean
from granular_crack.analysis.powerlaw import AT_TAU_MAX, fit_power_law
from granular_crack.analysis.stationary import NU_WINDOW, nu_window, rise_onset, stationary_window

__all__ = ["pool", "run_statistics"]

NAN = float("nan")
#: The runs' nu must reach this for ``nu_max`` to be fitted (the fit's range ends there).
NU_FIT_END = 0.95


def _detected(result: Any) -> tuple[np.ndarray, dict[str, Any]]:
    """Avalanche sizes of the detected stationary window, and the window's statistics."""
    try:
        w = stationary_window(result.force, result.cracked_fraction)
    except ValueError:
        # No window: no sizes either (tau is NaN), not the whole run with its transient and rise.
        return np.zeros(0, dtype=np.int64), {
            "F_av": NAN, "F_av_err": NAN, "F_tau_int": NAN, "window_start": 0, "window_stop": 0,
        }  # fmt: skip
    stats = {
        "F_av": w.force_mean,
        "F_av_err": w.force_err,
        "F_tau_int": w.tau_int,
        "window_start": w.start,
        "window_stop": w.stop,
    }
    return np.asarray(result.sizes[w.start - 1 : w.stop]), stats


def _by_nu(result: Any, nu_range: tuple[float, float]) -> tuple[np.ndarray, dict[str, Any]]:
    """Avalanche sizes of the nu window, and its statistics (NaN where the run does not reach it)."""
    try:
        w = nu_window(result.force, result.cracked_fraction, nu_range, check=False)
    except ValueError:
        return np.zeros(0, dtype=np.int64), {"F_nu": NAN, "F_nu_err": NAN, "F_nu_drift_p": NAN}
    p = w.drift.p_value if w.drift is not None else NAN
    stats = {"F_nu": w.force_mean, "F_nu_err": w.force_err, "F_nu_drift_p": p}
    return np.asarray(result.sizes[w.start - 1 : w.stop]), stats


def _reaches(result: Any, nu: float) -> bool:
    return bool(result.n_avalanches and result.cracked_fraction[-1] >= nu)


def run_statistics(result: Any, nu_range: tuple[float, float] = NU_WINDOW) -> dict[str, Any]:
    """One summary row of a run.

    Parameters
    ----------
    result : Result
        A finished run.
    nu_range : tuple of (float, float), optional
        The ``nu`` window of ``F_nu``; default :data:`NU_WINDOW`.

    Returns
    -------
    dict of str to Any
        Columns ``avalanches``, ``stop_reason``, ``cracked_fraction``;
        ``F_av``, ``F_av_err`` (blocking), ``F_tau_int`` (correlation time of
        ``F``, avalanches), ``window_start``, ``window_stop`` of the detected
        window; ``F_nu``, ``F_nu_err``, ``F_nu_drift_p`` over ``nu_range``;
        ``nu_max`` (the onset of the final rise of this run's ``F(nu)``, no
        error from one run); ``tau`` (discrete maximum likelihood on the detected
        window, ``tau_sigma`` its asymptotic error), ``x_min``, ``n_tail``;
        ``wall_time``. NaN where the run is too short for a number.
    """
    sizes, stats = _detected(result)
    _, by_nu = _by_nu(result, nu_range)
    nu_max = NAN
    if _reaches(result, NU_FIT_END):
        with contextlib.suppress(ValueError):
            fitted = rise_onset([result.force], [result.cracked_fraction], nu_range=(nu_range[0], NU_FIT_END))
            nu_max = fitted.nu_max
    tau = {"tau": NAN, "tau_sigma": NAN, "x_min": 0, "n_tail": 0}
    with contextlib.suppress(ValueError):
        fit = fit_power_law(sizes, n_boot=0, min_tail=30)
        if fit.tau < AT_TAU_MAX:  # else at the search bound: no power law found
            tau = {"tau": fit.tau, "tau_sigma": fit.sigma, "x_min": fit.x_min, "n_tail": fit.n_tail}
    return {
        "avalanches": int(result.n_avalanches),
        "stop_reason": result.stop_reason,
        "cracked_fraction": float(result.cracked_fraction[-1]) if result.n_avalanches else 0.0,
        **stats,
        **by_nu,
        "nu_max": nu_max,
        **tau,
        "wall_time": float(result.wall_time),
    }


def pool(
    results: Iterable[Any],
    by: Sequence[str] = ("alpha", "beta"),
    *,
    window: str = "auto",
    nu_range: tuple[float, float] = NU_WINDOW,
    n_boot: int = 200,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Pool runs by the scene values ``by``; one row per group, in first-seen order.

    Parameters
    ----------
    results : iterable of Result
        The runs.
    by : sequence of str, optional
        Scene fields that define a group.
    window : {"auto", "detected", "nu"}, optional
        Where ``tau`` takes its avalanches: ``"detected"`` (each
        run's stationary window), ``"nu"`` (``nu_range``) or ``"auto"``
        (``"nu"`` when the runs have different sizes, else ``"detected"``).
    nu_range : tuple of (float, float), optional
        The nu window.
    n_boot : int, optional
        Bootstrap resamples for ``tau`` and ``nu_max``.
    seed : int, optional
        Seed of the bootstraps.

    Returns
    -------
    list of dict of str to object
        One row per group: the group's values, ``runs``; ``F_av`` and
        ``F_nu`` (means over the ``F_av_runs`` and ``F_nu_runs`` runs that
        have a window) with ``*_err`` (time noise and disorder, see the
        module docstring) and ``*_seed_sd``; ``nu_max`` with
        ``nu_max_err`` (bootstrap over runs, NaN unless every run reaches
        nu = 0.95); ``window``; ``tau`` with a 95 % bootstrap interval
        ``tau_lo``, ``tau_hi`` from one fit to every run's window avalanches.
    """
    if window not in ("auto", "detected", "nu"):
        raise ValueError(f"window={window!r} is not allowed: window must be 'auto', 'detected' or 'nu'")
    runs = list(results)
    if window == "auto":
        sizes_seen = {(r.scene.width, r.scene.height) for r in runs}
        window = "nu" if len(sizes_seen) > 1 else "detected"
    groups: dict[tuple[Any, ...], list[Any]] = {}
    for r in runs:
        groups.setdefault(tuple(getattr(r.scene, name) for name in by), []).append(r)
    rows = []
    for key, members in groups.items():
        detected = [_detected(r) for r in members]
        nus = [_by_nu(r, nu_range) for r in members]
        f_av = ensemble_mean([d[1]["F_av"] for d in detected], [d[1]["F_av_err"] for d in detected])
        f_nu = ensemble_mean([d[1]["F_nu"] for d in nus], [d[1]["F_nu_err"] for d in nus])
        nu_max, nu_max_err = NAN, NAN
        if all(_reaches(r, NU_FIT_END) for r in members):
            with contextlib.suppress(ValueError):
                onset = rise_onset(
                    [r.force for r in members],
                    [r.cracked_fraction for r in members],
                    nu_range=(nu_range[0], NU_FIT_END),
                    n_boot=n_boot,
                    seed=seed,
                )
                nu_max, nu_max_err = onset.nu_max, onset.err
        chosen = nus if window == "nu" else detected
        sizes = np.concatenate([c[0] for c in chosen])
        tau = {"tau": NAN, "tau_lo": NAN, "tau_hi": NAN, "x_min": 0}
        with contextlib.suppress(ValueError):
            fit = fit_power_law(sizes, n_boot=n_boot, seed=seed, min_tail=30)
            if fit.tau < AT_TAU_MAX:  # else at the search bound: no power law found
                tau = {"tau": fit.tau, "tau_lo": fit.ci[0], "tau_hi": fit.ci[1], "x_min": fit.x_min}
        rows.append(
            {
                **dict(zip(by, key, strict=True)),
                "runs": len(members),
                "F_av_runs": f_av.runs,  # the runs with a window, which F_av averages
                "F_av": f_av.mean,
                "F_av_err": f_av.err,
                "F_av_seed_sd": f_av.seed_sd,
                "F_nu_runs": f_nu.runs,
                "F_nu": f_nu.mean,
                "F_nu_err": f_nu.err,
                "F_nu_seed_sd": f_nu.seed_sd,
                "nu_max": nu_max,
                "nu_max_err": nu_max_err,
                "window": "detected" if window == "detected" else f"nu {nu_range[0]:g}-{nu_range[1]:g}",
                "avalanches_pooled": int(sizes.size),
                **tau,
            }
        )
    return rows
