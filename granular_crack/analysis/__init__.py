"""Analysis of runs: the numbers and distributions the paper reports.

- :mod:`~granular_crack.analysis.stationary`: the stationary window, ``F_av``
  with an uncertainty, ``nu_max``.
- :mod:`~granular_crack.analysis.powerlaw`: ``P^>(s)`` per time window and
  the exponent ``tau`` by discrete maximum likelihood (Clauset, Shalizi and
  Newman 2009), ``x_min`` by the Kolmogorov-Smirnov distance, a bootstrap
  interval.
- :mod:`~granular_crack.analysis.force`: up and down force changes (the
  exponential fit of the upward ones) and the oscillation measure.
- :mod:`~granular_crack.analysis.morphology`: clusters of cracked grains,
  their sizes, the depth profile of cracks.
- :mod:`~granular_crack.analysis.ensemble`: one summary row per run, and
  seeds pooled per grid point (``tau`` from all runs, ``F_av`` against beta).

Every function takes plain arrays (or a :class:`~granular_crack.Result`
where it says so), so it works on any run, loaded or fresh.
"""

from granular_crack.analysis.ensemble import pool, run_statistics
from granular_crack.analysis.force import (
    ExponentialFit,
    ForceChanges,
    Oscillation,
    force_changes,
    oscillation,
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
from granular_crack.analysis.stationary import StationaryWindow, stationary_window

__all__ = [
    "ExponentialFit",
    "ForceChanges",
    "Oscillation",
    "PowerLawFit",
    "StationaryWindow",
    "TailComparison",
    "cluster_labels",
    "cluster_sizes",
    "compare_tail",
    "depth_profile",
    "fit_power_law",
    "force_changes",
    "mean_crack_depth",
    "morphology",
    "oscillation",
    "pool",
    "run_statistics",
    "sample_power_law",
    "size_distributions",
    "stationary_window",
    "survival",
]
