"""The estimators on synthetic data with known answers."""

from __future__ import annotations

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
    # Coverage over repeated samples (x_min fixed, so that this is quick): about 95 %.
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
    steps = np.where(rng.random(20_000) < 0.5, rng.exponential(0.01, 20_000), -rng.uniform(0, 0.05, 20_000))
    force = 0.5 + np.cumsum(steps)
    ch = an.force_changes(force)
    assert ch.up_fit.scale == pytest.approx(0.01, rel=0.05)
    assert ch.up_fit.p_value > 0.01
    assert ch.down_fit.p_value < 1e-6  # uniform, not exponential
    assert ch.up.size + ch.down.size == 19_999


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
