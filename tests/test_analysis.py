"""The estimators on synthetic data with known answers."""

from __future__ import annotations

import re

import networkx as nx
import numpy as np
import pytest

from granular_crack import analysis as an
from granular_crack.lattice.base import Lattice, LatticeGraph
from granular_crack.lattice.rotated_square import RotatedSquareLattice

# --- power law -----------------------------------------------------------------


@pytest.mark.parametrize("tau", [1.8, 2.4, 3.0])
def test_mle_recovers_tau_with_known_x_min(tau: float) -> None:
    rng = np.random.default_rng(int(tau * 10))
    x = an.sample_power_law(tau, 1, 20_000, rng)
    fit = an.fit_power_law(x, x_min=1, n_boot=0)
    assert fit.x_min == 1 and fit.n_tail == 20_000
    assert abs(fit.tau - tau) < 4 * fit.sigma
    assert fit.sigma == pytest.approx((fit.tau - 1) / np.sqrt(20_000))


def test_sampler_matches_the_discrete_law() -> None:
    rng = np.random.default_rng(3)
    x = an.sample_power_law(2.5, 1, 200_000, rng)
    from scipy.special import zeta

    for s in (1, 2, 5):
        assert (x == s).mean() == pytest.approx(s**-2.5 / zeta(2.5, 1), abs=4e-3)


def test_ks_finds_x_min_below_which_the_law_does_not_hold() -> None:
    rng = np.random.default_rng(7)
    body = rng.integers(1, 20, 20_000)  # flat below 20: not a power law
    tail = an.sample_power_law(2.4, 20, 10_000, rng)
    fit = an.fit_power_law(np.concatenate([body, tail]), n_boot=0)
    assert 16 <= fit.x_min <= 30
    assert abs(fit.tau - 2.4) < 0.1


def test_bootstrap_interval_has_the_right_width_and_coverage() -> None:
    rng = np.random.default_rng(11)
    fit = an.fit_power_law(an.sample_power_law(2.4, 5, 3_000, rng), n_boot=60, seed=1)
    lo, hi = fit.ci
    assert lo < fit.tau < hi
    # The 95 % interval is about 4 asymptotic standard errors wide.
    assert 2 * fit.sigma < hi - lo < 8 * fit.sigma
    assert fit.boot_std == pytest.approx(fit.sigma, rel=0.5)


@pytest.mark.slow
def test_bootstrap_interval_covers_tau_95_percent_of_the_time() -> None:
    # Coverage over repeated samples (x_min fixed, so that this is quicker): about 95 %.
    covered = 0
    for rep in range(40):
        x = an.sample_power_law(2.4, 3, 1_000, np.random.default_rng(100 + rep))
        lo, hi = an.fit_power_law(x, x_min=3, n_boot=100, seed=rep).ci
        covered += lo < 2.4 < hi
    assert covered >= 33


def test_an_exponential_is_a_poor_power_law() -> None:
    rng = np.random.default_rng(2)
    power = an.fit_power_law(an.sample_power_law(2.4, 1, 5000, rng), x_min=1, n_boot=0)
    expo = an.fit_power_law(1 + rng.geometric(0.1, 5000), x_min=1, n_boot=0)
    assert expo.ks > 5 * power.ks


def test_fit_rejects_bad_sizes() -> None:
    with pytest.raises(ValueError, match=">= 1"):
        an.fit_power_law([0, 1, 2])
    with pytest.raises(ValueError, match="empty"):
        an.fit_power_law([])
    with pytest.raises(ValueError, match="min_tail"):
        an.fit_power_law([1, 2, 3], min_tail=50)


def test_survival_and_windows() -> None:
    s, p = an.survival([1, 1, 2, 5])
    assert s.tolist() == [1, 2, 5] and p.tolist() == [1.0, 0.5, 0.25]
    sizes = np.arange(1, 1201)
    windows = an.size_distributions(sizes, (0, 100, 300, 1000, 5000))
    assert [w for w, _, _ in windows] == [(0, 100), (100, 300), (300, 1000), (1000, 1200)]
    assert windows[0][1].tolist() == list(range(1, 101))


# --- stationary window -----------------------------------------------------------


def test_stationary_window_of_a_synthetic_force() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(1, 6001)
    force = np.where(t <= 800, 0.4 + 0.15 * t / 800, 0.55)  # transient: rises to the plateau
    force = np.where(t > 4500, 0.55 + 0.3 * (t - 4500) / 1500, force)  # final stage: rises again
    force = force + rng.normal(0, 0.01, t.size)
    nu = t / 6000
    w = an.stationary_window(force, nu, block=100)
    assert 600 <= w.start <= 1000
    assert 4400 <= w.stop <= 4900
    assert w.force_mean == pytest.approx(0.55, abs=0.005)
    assert 0 < w.force_err < 0.005
    assert w.nu_max == pytest.approx(w.stop / 6000)
    assert not w.reaches_end


def test_a_flat_force_is_stationary_to_the_end() -> None:
    rng = np.random.default_rng(1)
    f = 0.5 + rng.normal(0, 0.01, 3000)
    w = an.stationary_window(f, np.linspace(0, 0.5, 3000), block=100)
    assert (w.start, w.stop) == (1, 3000)
    assert w.reaches_end
    # Uncorrelated noise: the batch-means error is sigma / sqrt(T).
    assert w.force_err == pytest.approx(0.01 / np.sqrt(3000), rel=0.4)


def test_stationary_window_needs_enough_blocks() -> None:
    with pytest.raises(ValueError, match="avalanches"):
        an.stationary_window(np.ones(20), block=10)


# --- force changes and oscillations ----------------------------------------------


def test_exponential_fit_of_upward_changes() -> None:
    rng = np.random.default_rng(4)
    steps = np.where(rng.random(6000) < 0.5, rng.exponential(0.01, 6000), -rng.uniform(0, 0.05, 6000))
    force = 0.5 + np.cumsum(steps)
    ch = an.force_changes(force, n_mc=99)
    assert ch.up_fit.scale == pytest.approx(0.01, rel=0.05)
    assert ch.up_fit.p_value > 0.01
    assert ch.down_fit.p_value <= 1 / (ch.down_fit.n_mc + 1)  # uniform, not exponential
    assert ch.up.size + ch.down.size == 5999


def test_oscillation_measure_tells_a_periodic_force_from_noise() -> None:
    rng = np.random.default_rng(5)
    t = np.arange(4000)
    periodic = 0.5 + 0.05 * np.sin(2 * np.pi * t / 170) + rng.normal(0, 0.01, t.size)
    noisy = 0.5 + rng.normal(0, 0.05, t.size)
    o = an.oscillation(periodic)
    assert o.significant and 160 <= o.period <= 180 and o.strength > 0.5
    n = an.oscillation(noisy)
    assert not n.significant and n.strength < 3 * n.noise
    assert o.measure > 5 * n.measure


def test_oscillation_window_by_nu() -> None:
    f = np.sin(np.arange(1000) / 10.0)
    nu = np.linspace(0, 1, 1000)
    o = an.oscillation(f, nu, nu_range=(0.0, 0.3))
    assert o.window == (1, 300)
    with pytest.raises(ValueError, match="no avalanche"):
        an.oscillation(f, nu * 0 + 2, nu_range=(0.0, 0.3))


# --- morphology -------------------------------------------------------------------


def test_diagonal_contacts_make_one_cluster_across_the_periodic_side() -> None:
    # Row 0 even: (0, 0) touches (1, L-1) [its left-bottom child, periodic] and (1, 0).
    c = np.zeros((3, 6), dtype=np.int64)
    c[0, 0] = 1
    c[1, 5] = 2
    c[2, 5] = 3  # row 1 odd: (1, 5) has children (2, 5) and (2, 0)
    c[0, 3] = 4  # alone
    c[1, 3] = 0
    labels = an.cluster_labels(c)
    assert labels[0, 0] == labels[1, 5] == labels[2, 5] == 1
    assert labels[0, 3] == 2
    assert an.cluster_sizes(labels).tolist() == [3, 1]


def test_side_by_side_grains_do_not_touch() -> None:
    c = np.zeros((2, 5), dtype=np.int64)
    c[0, 1] = c[0, 2] = 1
    assert an.cluster_sizes(an.cluster_labels(c)).tolist() == [1, 1]


@pytest.mark.parametrize("seed", range(5))
def test_fast_path_agrees_with_networkx(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = rng.integers(1, 12), rng.integers(3, 12)
    c = (rng.random((h, w)) < rng.uniform(0.2, 0.7)).astype(np.int64)
    fast = an.cluster_labels(c, method="fast")
    slow = an.cluster_labels(c, RotatedSquareLattice(width=int(w), height=int(h)), method="networkx")
    assert np.array_equal(fast, slow)


class _Chain(Lattice):
    """A plugin-style lattice: one column of grains, each loading the next."""

    name = "chain"

    def __init__(self, n: int) -> None:
        self.n = n

    def graph(self) -> LatticeGraph:
        return LatticeGraph.from_children(
            [[g + 1] if g + 1 < self.n else [] for g in range(self.n)], [0] * self.n, 1
        )


def test_any_lattice_goes_through_networkx() -> None:
    lattice = _Chain(6)
    assert isinstance(lattice.to_networkx(), nx.DiGraph)
    labels = an.cluster_labels(np.array([1, 1, 0, 1, 1, 1]), lattice)
    assert labels.tolist() == [1, 1, 0, 2, 2, 2]


def test_depth_profile_and_mean_depth() -> None:
    c = np.zeros((5, 4), dtype=np.int64)
    c[0] = 1
    assert an.depth_profile(c).tolist() == [1, 0, 0, 0, 0]
    assert an.mean_crack_depth(c) == 0.0
    c[:] = 1
    assert an.mean_crack_depth(c) == 0.5


def test_tail_comparison_tells_power_law_from_exponential() -> None:
    rng = np.random.default_rng(8)
    power = an.compare_tail(an.sample_power_law(2.4, 1, 5000, rng), 1)
    assert power.ratio > 0 and power.favours == "power law"
    geometric = an.compare_tail(rng.geometric(0.2, 5000), 1)
    assert geometric.ratio < 0 and geometric.favours == "exponential"


def test_morphology_of_a_run() -> None:
    import granular_crack as gc

    r = gc.simulate(gc.Scene(width=40, height=30, alpha=0.9, beta=0.25, seed=3, max_avalanches=60))
    m = an.morphology(r)
    sizes = an.cluster_sizes(an.cluster_labels(r.crack_time))
    assert m["cracked"] == int((r.crack_time > 0).sum()) == int(sizes.sum())
    assert m["clusters"] == sizes.size and m["largest"] == sizes[0]
    assert m["weighted_mean_size"] == pytest.approx((sizes.astype(float) ** 2).sum() / sizes.sum())


def test_fit_power_law_refuses_what_is_not_a_size() -> None:
    from granular_crack.analysis import fit_power_law

    for bad, message in (([1.5, 2, 3], "whole numbers"), ([np.nan, 2], "whole numbers"), ([0, 2], ">= 1")):
        with pytest.raises(ValueError, match=message):
            fit_power_law(bad, n_boot=0)
    with pytest.raises(ValueError, match="ci_level=2"):
        fit_power_law([1, 2, 3], ci_level=2)


# --- honest errors: blocking, ensembles, drift -------------------------------------


def _ar1(phi: float, n: int, rng: np.random.Generator, burn: int = 1000) -> np.ndarray:
    """An AR(1) series ``x_t = phi x_{t-1} + e_t`` with unit innovations, mean 0."""
    from scipy.signal import lfilter

    return lfilter([1.0], [1.0, -phi], rng.normal(size=n + burn))[burn:]


def test_blocking_error_of_an_ar1_series_covers_the_mean_68_percent_of_the_time() -> None:
    rng = np.random.default_rng(12)
    reps, covered, ratios, tau = 400, 0, [], []
    for _ in range(reps):
        b = an.blocking(_ar1(0.9, 8192, rng))
        covered += abs(b.mean) < b.err  # the true mean is 0
        ratios.append(b.err / b.naive_err)
        tau.append(b.tau_int)
    p = 0.6827
    assert abs(covered / reps - p) < 3 * np.sqrt(p * (1 - p) / reps)  # within binomial error
    # The error grows over the naive one by sqrt(g), g = (1 + phi) / (1 - phi) = 19.
    assert np.mean(ratios) == pytest.approx(np.sqrt(19), rel=0.1)
    # tau_int = g / 2 = 9.5 avalanches (~ -1 / ln 0.9 = 9.49).
    assert np.median(tau) == pytest.approx(9.5, rel=0.2)


def test_blocking_of_independent_values_is_the_naive_error() -> None:
    rng = np.random.default_rng(13)
    b = an.blocking(rng.normal(size=4096))
    assert b.converged and b.err == pytest.approx(b.naive_err, rel=0.25)
    assert b.naive_err == pytest.approx(1 / 64, rel=0.05)


def test_blocking_refuses_what_is_not_a_series() -> None:
    with pytest.raises(ValueError, match="at least 2"):
        an.blocking([1.0])
    with pytest.raises(ValueError, match="NaN"):
        an.blocking([1.0, np.nan, 2.0])
    b = an.blocking(np.ones(100))
    assert b.err == 0.0


def test_a_too_short_series_says_its_error_is_not_converged() -> None:
    b = an.blocking(_ar1(0.999, 256, np.random.default_rng(14)))
    assert not b.converged


def test_ensemble_error_combines_time_noise_and_disorder() -> None:
    rng = np.random.default_rng(15)
    # 40 runs whose true means differ by a disorder sd of 0.01; each run's time noise is 0.002.
    reps, covered = 200, 0
    for _ in range(reps):
        true = 0.55 + rng.normal(0, 0.01, 8)
        values = true + rng.normal(0, 0.002, 8)
        e = an.ensemble_mean(values, np.full(8, 0.002))
        covered += abs(e.mean - 0.55) < e.err
    assert abs(covered / reps - 0.6827) < 0.12  # t with 7 degrees of freedom: a little below 68 %
    e = an.ensemble_mean([0.5, 0.6, np.nan], [0.01, 0.01, 0.01])
    assert e.runs == 2 and e.seed_sd == pytest.approx(np.std([0.5, 0.6], ddof=1))
    assert e.disorder_sd == pytest.approx(np.sqrt(e.seed_sd**2 - 0.01**2))
    # Seeds closer together than the runs' own errors allow: the errors win.
    e = an.ensemble_mean([0.5, 0.5, 0.5, 0.5], [0.02] * 4)
    assert e.err == pytest.approx(0.02 / 2)
    one = an.ensemble_mean([0.5], [0.01])
    assert one.err == 0.01 and np.isnan(one.seed_sd)
    with pytest.raises(ValueError, match="one error per value"):
        an.ensemble_mean([1.0, 2.0], [0.1])


def test_drift_test_refuses_a_drifting_series_and_accepts_a_stationary_ar1() -> None:
    rng = np.random.default_rng(16)
    false_alarms = sum(an.linear_drift(_ar1(0.9, 4000, rng)).significant(0.01) for _ in range(200))
    assert false_alarms <= 8  # about 2 expected at the 1 % level
    drifting = 0.5 + 0.01 * _ar1(0.9, 4000, rng) + np.linspace(0, 0.03, 4000)
    d = an.linear_drift(drifting)
    assert d.significant(0.01) and d.change == pytest.approx(0.03, abs=4 * d.err)


# --- windows by nu and nu_max -----------------------------------------------------------


def _synthetic_run(
    rng: np.random.Generator, onset: float = 0.6, n: int = 6000
) -> tuple[np.ndarray, np.ndarray]:
    """A force that relaxes, stays flat and rises after ``onset``; nu grows linearly to 0.99."""
    nu = np.linspace(0.99 / n, 0.99, n)
    force = 0.55 - 0.1 * np.exp(-nu / 0.03) + 0.8 * np.maximum(nu - onset, 0.0)
    return force + 0.01 * _ar1(0.9, n, rng), nu


def test_nu_window_gives_f_av_with_its_blocking_error() -> None:
    force, nu = _synthetic_run(np.random.default_rng(17))
    w = an.nu_window(force, nu, (0.15, 0.5))
    assert w.nu_start >= 0.15 and w.nu_end <= 0.5 and w.stationary
    assert w.force_mean == pytest.approx(0.55, abs=3 * w.force_err)
    assert w.force_err == pytest.approx(an.blocking(force[w.start - 1 : w.stop]).err)
    assert 5 < w.tau_int < 15


def test_nu_window_refuses_a_window_where_the_force_still_drifts() -> None:
    force, nu = _synthetic_run(np.random.default_rng(18))
    with pytest.raises(an.NonStationaryError, match="drifts"):
        an.nu_window(force, nu, (0.4, 0.9))  # the final rise starts at 0.6
    w = an.nu_window(force, nu, (0.4, 0.9), check=False)
    assert not w.stationary and w.drift is not None and w.drift.change > 0
    with pytest.raises(ValueError, match="before the window's end"):
        an.nu_window(force[:1000], nu[:1000], (0.15, 0.5))
    with pytest.raises(ValueError, match="nu_range"):
        an.nu_window(force, nu, (0.5, 0.15))


def test_the_detector_trims_a_window_whose_force_still_rises() -> None:
    rng = np.random.default_rng(19)
    t = np.arange(1, 8001)
    # A slow rise of 4 % over the first 4000 avalanches, inside the 5 % band, then flat.
    force = 0.55 + 0.022 * np.minimum(t, 4000) / 4000 + 0.005 * _ar1(0.9, t.size, rng)
    w = an.stationary_window(force, t / 8000, block=100)
    assert w.stationary and w.start > 1500
    assert w.force_mean == pytest.approx(0.572, abs=0.004)


def test_rise_onset_recovers_a_known_onset_with_its_error() -> None:
    rng = np.random.default_rng(20)
    runs = [_synthetic_run(rng, onset=0.6 + rng.normal(0, 0.02)) for _ in range(12)]
    fit = an.rise_onset([f for f, _ in runs], [nu for _, nu in runs], n_boot=100)
    assert fit.runs == 12 and 0 < fit.err < 0.03
    assert fit.nu_max == pytest.approx(0.6, abs=3 * fit.err + 0.01)
    assert fit.slopes[1] == pytest.approx(0.8, rel=0.2) and abs(fit.slopes[0]) < 0.1
    one = an.rise_onset([runs[0][0]], [runs[0][1]])
    assert np.isnan(one.err) and one.nu_max == pytest.approx(0.6, abs=0.06)
    with pytest.raises(ValueError, match="before the fit's end"):
        an.rise_onset([runs[0][0][:100]], [runs[0][1][:100]])


def test_analysis_modules_import_scipy_only_inside_functions() -> None:
    # The simulation path must not import scipy (issue 14): granular_crack.analysis
    # stays importable without it, and scipy loads when an estimator needs it.
    import ast
    from pathlib import Path

    import granular_crack.analysis

    for path in Path(granular_crack.analysis.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:  # module level only
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            assert not any(n.split(".")[0] == "scipy" for n in names), f"{path.name} imports scipy at the top"


# --- power law against its alternatives, x_min sensitivity, Lilliefors ------------------


def test_the_power_law_beats_an_exponential_and_is_not_beaten_on_power_law_data() -> None:
    from granular_crack.analysis.compare import compare_alternatives

    x = an.sample_power_law(2.4, 1, 4000, np.random.default_rng(21))
    c = compare_alternatives(x, x_min=1)
    assert c["exponential"].ratio > 0 and c["exponential"].favours() == "power law"
    assert c["truncated_power_law"].favours() == "neither"  # the cutoff adds nothing
    assert c["truncated_power_law"].params["a"] == pytest.approx(2.4, abs=0.1)
    assert c["lognormal"].favours() in ("neither", "power law")


def test_exponential_data_prefer_the_exponential() -> None:
    from granular_crack.analysis.compare import compare_alternatives

    x = np.random.default_rng(22).geometric(0.1, 3000)  # P(s) = 0.1 * 0.9^(s - 1), s >= 1
    c = compare_alternatives(x, x_min=1, alternatives=("exponential",))
    assert c["exponential"].ratio < 0 and c["exponential"].favours() == "exponential"
    assert c["exponential"].params["lam"] == pytest.approx(-np.log(0.9), rel=0.05)


def test_a_cutoff_in_the_data_is_found() -> None:
    from granular_crack.analysis.compare import compare_alternatives

    rng = np.random.default_rng(23)
    raw = an.sample_power_law(1.8, 1, 60_000, rng)
    x = raw[rng.random(raw.size) < np.exp(-0.01 * (raw - 1))][:4000]  # thinning: s^-1.8 e^(-0.01 s)
    c = compare_alternatives(x, x_min=1, alternatives=("truncated_power_law",))["truncated_power_law"]
    assert c.nested and c.ratio < 0 and c.favours() == "truncated_power_law"
    assert c.params["a"] == pytest.approx(1.8, abs=0.1) and c.params["lam"] == pytest.approx(0.01, rel=0.4)


def test_lognormal_data_prefer_the_lognormal() -> None:
    from granular_crack.analysis.compare import compare_alternatives

    x = np.maximum(1, np.round(np.random.default_rng(24).lognormal(2.0, 0.7, 4000))).astype(np.int64)
    c = compare_alternatives(x, x_min=1, alternatives=("lognormal",))["lognormal"]
    assert c.favours() == "lognormal"
    assert c.params["mu"] == pytest.approx(2.0, abs=0.05) and c.params["sigma"] == pytest.approx(
        0.7, rel=0.05
    )


def test_compare_refuses_bad_requests() -> None:
    from granular_crack.analysis.compare import compare_alternatives

    with pytest.raises(ValueError, match="unknown alternative 'gamma'"):
        compare_alternatives([1, 2, 3] * 10, x_min=1, tau=2.0, alternatives=("gamma",))
    with pytest.raises(ValueError, match="at least 10"):
        compare_alternatives([1, 2, 3], x_min=1, tau=2.0)


def test_tau_depends_little_on_x_min_for_a_pure_power_law_and_much_for_a_bent_one() -> None:
    from granular_crack.analysis.compare import tau_vs_x_min

    rng = np.random.default_rng(25)
    pure = tau_vs_x_min(an.sample_power_law(2.4, 1, 20_000, rng), [1, 2, 4, 8])
    assert np.all(np.abs(pure.tau - 2.4) < 4 * pure.sigma)
    body = rng.integers(1, 10, 20_000)
    bent = tau_vs_x_min(np.concatenate([body, an.sample_power_law(2.4, 10, 5000, rng)]), [1, 3, 10, 20])
    assert bent.tau[0] < bent.tau[-1] - 0.3  # below x_min = 10 the flat body flattens the fit
    assert bent.best >= 8 and bent.spread[0] <= bent.tau[bent.x_min == 10][0] <= bent.spread[1]


def test_lilliefors_p_values_are_uniform_for_exponential_data_where_naive_ones_are_not() -> None:
    from scipy import stats

    from granular_crack.analysis.force import fit_exponential

    rng = np.random.default_rng(26)
    reps, small, naive_small = 60, 0, 0
    for rep in range(reps):
        x = rng.exponential(0.01, 200)
        fit = fit_exponential(x, n_mc=199, seed=rep)
        small += fit.p_value < 0.2
        naive_small += stats.kstest(x, "expon", args=(0, x.mean())).pvalue < 0.2
    # Corrected: P(p < 0.2) = 0.2 (binomial sd 0.05); uncorrected: far fewer (fitting shrinks the distance).
    assert abs(small / reps - 0.2) < 0.16
    assert naive_small < small


# --- verdicts of the reproduction -------------------------------------------------------


def test_verdicts_compare_within_the_stated_uncertainties() -> None:
    from granular_crack.reproduce.measures import Claim, Measurement, verdict

    equal = Claim("x", "F_av", "~0.55", "equal", 0.55, 0.005)
    # 2 sigma of hypot(0.003, 0.005) = 0.0117: 0.561 agrees, 0.563 does not.
    assert verdict(equal, Measurement(0.561, 0.003, "")) == "agrees"
    assert verdict(equal, Measurement(0.563, 0.003, "")) == "differs"
    assert verdict(equal, Measurement(float("nan"), 0.003, "")) == "not resolved"
    falls = Claim("y", "falls", "yes", "decreasing")
    assert verdict(falls, Measurement([0.6, 0.5, 0.4], [0.01] * 3, "")) == "agrees"
    assert verdict(falls, Measurement([0.6, 0.59, 0.4], [0.01] * 3, "")) == "not resolved"
    assert verdict(falls, Measurement([0.5, 0.6], [0.01] * 2, "")) == "differs"
    present = Claim("z", "oscillates", "yes", "significant")
    assert verdict(present, Measurement(0.001, float("nan"), "")) == "agrees"
    assert verdict(present, Measurement(0.2, float("nan"), "")) == "differs"
    assert verdict(present, Measurement(float("nan"), float("nan"), "")) == "not resolved"
    absent = Claim("w", "no oscillations", "none", "not_significant")
    assert verdict(absent, Measurement(0.2, float("nan"), "")) == "agrees"
    assert verdict(absent, Measurement(0.001, float("nan"), "")) == "differs"
    with pytest.raises(ValueError, match="unknown test"):
        verdict(Claim("v", "?", "?", "vibes"), Measurement(1.0, 0.1, ""))


def test_every_claim_has_a_measurement_key_and_a_known_test() -> None:
    from granular_crack.reproduce.measures import CLAIMS
    from granular_crack.reproduce.report import PREVIOUS, REASONS

    keys = [c.key for c in CLAIMS]
    assert len(keys) == len(set(keys))
    assert {c.test for c in CLAIMS} <= {
        "equal",
        "decreasing",
        "significant",
        "not_significant",
        "p_value",
        "not_power_law",
    }
    assert all(c.err > 0 for c in CLAIMS if c.test == "equal")
    assert set(PREVIOUS) == set(keys) == set(REASONS)


def test_blocking_of_a_series_shorter_than_min_blocks_is_its_naive_error() -> None:
    # Two and three values: no blocking level beyond the first, whose error is sd / sqrt(n - 1).
    for x in ([1.0, 3.0], [1.0, 2.0, 6.0]):
        b = an.blocking(x)
        v = np.asarray(x)
        assert b.err == pytest.approx(np.sqrt(v.var() / (v.size - 1))) and b.level == 0


@pytest.mark.parametrize("phi", [0.0, 0.6, 0.9])
def test_spectral_peak_p_values_hold_for_red_noise(phi: float) -> None:
    """AR(1) noise, white to strongly red: p < 0.05 about 5 % of the time."""
    from granular_crack.analysis import spectral_peak

    rng = np.random.default_rng(11)
    series = [10 + _ar1(phi, 800, rng) for _ in range(300)]
    p = np.array([spectral_peak(x).p_value for x in series])
    assert 0.015 <= (p < 0.05).mean() <= 0.09  # 300 draws: 5 % +- 1.3 %; measured 3-4.5 %


def test_spectral_peak_finds_a_period_in_red_noise() -> None:
    from granular_crack.analysis import spectral_peak

    rng = np.random.default_rng(12)
    t = np.arange(1000)
    peaks = [spectral_peak(10 + np.sin(2 * np.pi * t / 45) + _ar1(0.7, 1000, rng)) for _ in range(40)]
    assert np.mean([pk.significant for pk in peaks]) >= 0.8  # measured 0.92
    assert np.median([pk.period for pk in peaks]) == pytest.approx(45, rel=0.05)
    assert np.median([pk.phi for pk in peaks]) == pytest.approx(0.7, abs=0.1)


def test_spectral_peak_window_and_refusals() -> None:
    from granular_crack.analysis import spectral_peak

    f = 1 + 0.1 * np.sin(2 * np.pi * np.arange(400) / 20)
    nu = np.linspace(0, 1, 400)
    peak = spectral_peak(f, nu, nu_range=(0.0, 0.5))
    assert peak.window == (1, 200) and peak.n == 200 and peak.period == pytest.approx(20)
    with pytest.raises(ValueError, match="too few"):
        spectral_peak(f[:20])
    with pytest.raises(ValueError, match="no avalanche has nu"):
        spectral_peak(f, nu, nu_range=(2.0, 3.0))
    assert spectral_peak(np.linspace(1, 2, 100)).p_value == 1.0  # a straight line


def test_fishers_combination_of_p_values() -> None:
    """combined_p against values worked by hand, and its calibration on uniform p-values."""
    from granular_crack.reproduce.measures import combined_p

    # One p-value combines to itself: chi2 with 2 dof has sf(x) = exp(-x / 2).
    assert combined_p([0.3]) == pytest.approx(0.3, rel=1e-12)
    # Two: sf of chi2(4) at x is exp(-x/2) (1 + x/2); x = -2 ln(0.1 * 0.2).
    x = -2.0 * np.log(0.02)
    assert combined_p([0.1, 0.2]) == pytest.approx(np.exp(-x / 2) * (1 + x / 2), rel=1e-12)
    # Many weak effects add up; a zero p-value does not break it.
    assert combined_p([0.04] * 10) < 1e-5  # chi2(20) beyond 64.4
    assert combined_p([0.0, 0.5]) < 1e-250
    assert np.isnan(combined_p([]))
    # Under the null (uniform p-values, 5 seeds) it rejects at 0.01 about 1 % of the time.
    rng = np.random.default_rng(3)
    rejected = np.mean([combined_p(rng.random(5)) < 0.01 for _ in range(4000)])
    assert 0.005 < rejected < 0.016


def test_a_run_without_a_stationary_window_has_no_tau_and_is_not_pooled_as_one() -> None:
    """Before, tau fell back to every avalanche of such a run (transient and final rise), and the
    pooled row said runs=3 over an F_av that was one run's."""
    import granular_crack as gc

    runs = [
        gc.simulate(gc.Scene(width=24, height=24, alpha=0.9, beta=1.0, seed=seed, max_avalanches=200))
        for seed in (1, 2, 3)
    ]
    rows = [an.ensemble.run_statistics(r) for r in runs]
    without = [row for row in rows if not np.isfinite(row["F_av"])]
    assert without, "the scene no longer has a run without a window: pick another"
    assert all(np.isnan(row["tau"]) and row["n_tail"] == 0 for row in without)
    (pooled,) = an.pool(runs, by=("beta",), window="detected", n_boot=0)
    windowed = [row for row in rows if np.isfinite(row["F_av"])]
    assert pooled["runs"] == 3 and pooled["F_av_runs"] == len(windowed)
    assert pooled["avalanches_pooled"] == sum(
        row["window_stop"] - row["window_start"] + 1 for row in windowed
    )


@pytest.mark.parametrize("sizes", [np.ones(1000, dtype=np.int64), np.full(500, 7), np.tile([1, 2], 300)])
def test_a_fit_at_the_end_of_its_range_is_no_exponent_in_the_statistics(sizes) -> None:  # type: ignore[no-untyped-def]
    """fit_power_law returns tau = 7.99999999 for sizes with no power law; the run statistics and
    the pool reported it as an exponent (summary.csv: tau=7.99999999, tau_sigma=1.1)."""
    assert an.fit_power_law(sizes, n_boot=0, min_tail=30).tau >= an.powerlaw.AT_TAU_MAX

    class Run:  # what run_statistics reads of a run: a stationary F, these sizes
        n_avalanches = len(sizes)
        force = 0.6 + 0.01 * np.random.default_rng(0).standard_normal(len(sizes))
        cracked_fraction = np.linspace(0.2, 0.6, len(sizes))
        stop_reason = "max_avalanches"
        wall_time = 0.0

    Run.sizes = sizes  # type: ignore[attr-defined]
    row = an.ensemble.run_statistics(Run())
    assert np.isfinite(row["F_av"])  # a window was found: the sizes were fitted
    assert np.isnan(row["tau"]) and np.isnan(row["tau_sigma"])


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (
            lambda: an.stationary_window(np.ones(400), np.ones(300)),
            "force has 400 values and cracked_fraction 300",
        ),
        (lambda: an.fit_power_law(np.arange(1, 200), n_boot=-1), "n_boot=-1 is not allowed"),
        (lambda: an.fit_power_law(np.arange(1, 200), x_min=0), "x_min=0 is not allowed"),
        (lambda: an.fit_power_law(np.array([1, 2**63 + 5], dtype=np.uint64)), "sizes must be at most 2**62"),
        (lambda: an.ensemble_mean([1.0, 2.0], [0.1, -0.5]), "errors holds -0.5"),
        (lambda: an.ensemble_mean([1.0, 2.0], [0.1, np.inf]), "errors holds inf"),
    ],
)
def test_bad_analysis_inputs_are_named(call, words) -> None:  # type: ignore[no-untyped-def]
    """Before: a bare IndexError, "negative dimensions", tau = 8 for x_min = 0, an int64 wrap
    ("found -9223372036854775808"), and an error of 3.5 from a negative one."""
    with pytest.raises(ValueError, match=re.escape(words)):
        call()


def test_a_tail_of_one_size_has_no_p_value() -> None:
    """Before, p = 0: a constant tail 'significantly' favoured one law."""
    comparison = an.compare_tail(np.full(200, 5), x_min=5, tau=2.0)
    assert np.isnan(comparison.p_value)
