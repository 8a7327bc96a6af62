"""Analysis of runs: the numbers and distributions the paper reports.

- :mod:`~granular_crack.analysis.stationary`: the stationary window (by
  avalanche number, refused while ``F`` drifts, or by a range of nu),
  ``F_av`` with its blocking error, ``nu_max`` as the fitted onset of the
  final rise of ``<F>(nu)``.
- :mod:`~granular_crack.analysis.errors`: blocking (Flyvbjerg-Petersen)
  errors and correlation times, ensemble means over seeds, drift tests.
- :mod:`~granular_crack.analysis.powerlaw`: ``P^>(s)`` per time window and
  the exponent ``tau`` by discrete maximum likelihood (Clauset, Shalizi and
  Newman 2009), ``x_min`` by the Kolmogorov-Smirnov distance, a bootstrap
  interval.
- :mod:`~granular_crack.analysis.compare`: the power law against an
  exponential, a lognormal and a power law with a cutoff (Vuong's
  likelihood ratio, as the ``powerlaw`` package's ``distribution_compare``),
  and the ``x_min`` sensitivity of ``tau``.
- :mod:`~granular_crack.analysis.force`: up and down force changes (the
  exponential fit of the upward ones) and the oscillation measure.
- :mod:`~granular_crack.analysis.morphology`: clusters of cracked grains,
  their sizes, the depth profile of cracks.
- :mod:`~granular_crack.analysis.ensemble`: one summary row per run, and
  seeds pooled per grid point (``tau`` from all runs, ``F_av`` against beta).

Every function takes plain arrays (or a :class:`~granular_crack.Result`
where it says so), so it works on any run, loaded or fresh.
"""

from granular_crack.analysis.compare import (
    ALTERNATIVES,
    Comparison,
    XminSensitivity,
    compare_alternatives,
    tau_vs_x_min,
)
from granular_crack.analysis.ensemble import pool, run_statistics
from granular_crack.analysis.errors import (
    BlockingError,
    Drift,
    EnsembleMean,
    blocking,
    ensemble_mean,
    linear_drift,
)
from granular_crack.analysis.force import (
    ExponentialFit,
    ForceChanges,
    Oscillation,
    SpectralPeak,
    force_changes,
    oscillation,
    spectral_peak,
)
from granular_crack.analysis.morphology import (
    cluster_labels,
    cluster_sizes,
    depth_profile,
    mean_crack_depth,
    morphology,
)
from granular_crack.analysis.powerlaw import (
    PowerLawFit,
    TailComparison,
    compare_tail,
    fit_power_law,
    sample_power_law,
    size_distributions,
    survival,
)
from granular_crack.analysis.stationary import (
    NU_WINDOW,
    NonStationaryError,
    RiseOnset,
    StationaryWindow,
    force_by_nu,
    nu_window,
    rise_onset,
    stationary_window,
)

__all__ = [
    "ALTERNATIVES",
    "NU_WINDOW",
    "BlockingError",
    "Comparison",
    "Drift",
    "EnsembleMean",
    "ExponentialFit",
    "ForceChanges",
    "NonStationaryError",
    "Oscillation",
    "PowerLawFit",
    "RiseOnset",
    "SpectralPeak",
    "StationaryWindow",
    "TailComparison",
    "XminSensitivity",
    "blocking",
    "cluster_labels",
    "cluster_sizes",
    "compare_alternatives",
    "compare_tail",
    "depth_profile",
    "ensemble_mean",
    "fit_power_law",
    "force_by_nu",
    "force_changes",
    "linear_drift",
    "mean_crack_depth",
    "morphology",
    "nu_window",
    "oscillation",
    "pool",
    "rise_onset",
    "run_statistics",
    "sample_power_law",
    "size_distributions",
    "spectral_peak",
    "stationary_window",
    "survival",
    "tau_vs_x_min",
]
