"""Speed/accuracy knobs of the numba backend: tolerance and recompute_every (issue 5)."""

from __future__ import annotations

import attrs
import numpy as np
import pytest

from granular_crack.components import build
from granular_crack.engine import initial_state, numba_backend, simulate
from granular_crack.engine.trace import Limits
from granular_crack.scene import Scene

BASE = Scene(width=60, height=60, alpha=0.9, beta=0.25, seed=4, max_avalanches=600)


def test_recompute_every_without_tolerance_changes_nothing() -> None:
    exact = simulate(BASE)
    again = simulate(attrs.evolve(BASE, recompute_every=3))
    np.testing.assert_array_equal(exact.crack_time, again.crack_time)
    np.testing.assert_array_equal(exact.force, again.force)


def test_small_tolerance_stays_close_and_recomputes_less() -> None:
    exact_counters: dict[str, int] = {}
    approx_counters: dict[str, int] = {}
    runs = []
    for tol, counters in ((0.0, exact_counters), (1e-8, approx_counters)):
        components = build(BASE)
        state, stream = initial_state(BASE, components)
        trace = numba_backend.run(
            state, stream, components.crack, components.loading, Limits(600, None),
            tolerance=tol, counters=counters,
        )  # fmt: skip
        runs.append(trace)
    assert approx_counters["recomputed"] < exact_counters["recomputed"]
    exact, approx = runs
    n = min(len(exact.force), len(approx.force))
    assert abs(exact.force[100:n].mean() - approx.force[100:n].mean()) < 1e-3 * exact.force[100:n].mean()


def test_tolerance_with_recompute_every_keeps_the_field_close() -> None:
    scene = attrs.evolve(BASE, tolerance=1e-4, recompute_every=5)
    components = build(scene)
    state, stream = initial_state(scene, components)
    numba_backend.run(
        state, stream, components.crack, components.loading, Limits(600, None),
        tolerance=1e-4, recompute_every=5,
    )  # fmt: skip
    kept = state.stress.copy()
    numba_backend.initial_field(state.graph, state.f, state.share, state.stress)
    error = np.abs(kept - state.stress).max() * state.scale / state.thresholds.max()
    assert error < 1e-2  # at most a few dropped changes of 1e-4 each since the last recomputation
    assert np.isfinite(kept).all()


def test_knobs_are_validated() -> None:
    with pytest.raises(ValueError, match="tolerance"):
        attrs.evolve(BASE, tolerance=-1e-9)
    with pytest.raises(ValueError, match="tolerance"):
        attrs.evolve(BASE, tolerance=0.5)
    with pytest.raises(ValueError, match="recompute_every"):
        attrs.evolve(BASE, recompute_every=0)
    with pytest.raises(ValueError, match="needs tolerance=0"):
        simulate(attrs.evolve(BASE, tolerance=1e-6, check_every=10))
