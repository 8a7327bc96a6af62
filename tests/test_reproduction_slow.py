"""The paper's headline numbers at the paper's sizes (slow: run with -m slow)."""

from __future__ import annotations

import pytest

import granular_crack as gc
from granular_crack import analysis as an

pytestmark = pytest.mark.slow


def test_tau_on_500_by_500_agrees_with_the_paper() -> None:
    r = gc.simulate(gc.Scene(width=500, height=500, alpha=0.9, beta=0.25, seed=1, max_avalanches=5000))
    fit = an.fit_power_law(r.sizes[1000:5000], n_boot=100, seed=1)
    assert 2.2 < fit.tau < 2.6
    assert fit.ci[0] < 2.5 and fit.ci[1] > 2.3  # overlaps the paper's 2.4 +- 0.1


def test_force_and_oscillations_on_200_by_200() -> None:
    scene = gc.Scene(width=200, height=200, alpha=0.9, beta=0.25, seed=1, max_cracked_fraction=0.99)
    r = gc.simulate(scene)
    w = an.stationary_window(r.force, r.cracked_fraction)
    assert abs(w.force_mean - 0.55) < 0.05
    assert w.start <= 1000 and not w.reaches_end
    up = an.force_changes(r.force, (w.start, w.stop)).up_fit
    assert up.ks < 0.05
    brittle = gc.simulate(
        gc.Scene(width=200, height=200, alpha=0.1, beta=0.25, seed=1, max_cracked_fraction=0.3)
    )
    less = gc.simulate(
        gc.Scene(width=200, height=200, alpha=0.3, beta=0.25, seed=1, max_cracked_fraction=0.3)
    )
    o1 = an.oscillation(brittle.force, brittle.cracked_fraction)
    o3 = an.oscillation(less.force, less.cracked_fraction)
    assert o1.significant and o1.measure > 2 * o3.measure
