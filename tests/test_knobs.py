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


#: Measured worst row-total error (relative) of float32 runs: 1.1e-6 on the scenes below (the
#: 8 x 3000 pile), 2.7e-6 on an 8 x 20000 pile; it grows with the height (~ H x 2^-24 at worst).
FLOAT32_ROW_TOTAL_RTOL = 1e-5


def _run32(scene: Scene, **options: object):  # type: ignore[no-untyped-def]
    components = build(scene)
    state, stream = initial_state(scene, components)
    limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
    trace = numba_backend.run(
        state, stream, components.crack, components.loading, limits, precision="float32", **options
    )
    return trace, state


@pytest.mark.parametrize(
    "scene",
    [
        BASE,
        Scene(width=3, height=1, alpha=0.0, beta=1.0, seed=1),
        Scene(width=3, height=2, alpha=1e-12, beta=0.0, seed=1),
        Scene(width=8, height=3000, alpha=0.9, beta=0.25, seed=1, max_avalanches=100),
        Scene(width=24, height=24, alpha=1e-3, beta=1e-12, seed=2),
        Scene(width=24, height=24, alpha=1.0, beta=1.0, seed=2, max_avalanches=300),
    ],
    ids=repr,
)
def test_float32_runs_are_sound_and_self_consistent(scene: Scene) -> None:
    # check_every compares with a float32 full recomputation: the square, band and graph kernels stay exact
    # with respect to their own precision.
    for update in ("square", "band", "graph"):
        trace, state = _run32(scene, check_every=1, update=update)
        assert trace.stop_reason
        assert np.isfinite(trace.force).all() and np.isfinite(state.stress).all()
        totals = state.stress.reshape(state.graph.shape).sum(axis=1)
        total = state.f.sum()
        if total > 0:
            assert np.abs(totals - total).max() / total <= FLOAT32_ROW_TOTAL_RTOL


def test_float32_stays_close_to_float64() -> None:
    exact = simulate(BASE)
    single = simulate(attrs.evolve(BASE, precision="float32"))
    assert single.backend == "numba"
    window = slice(100, min(exact.n_avalanches, single.n_avalanches))
    assert abs(single.force[window].mean() - exact.force[window].mean()) < 0.02 * exact.force[window].mean()


def test_float32_ties_crack_together() -> None:
    scene = Scene(width=6, height=1, alpha=1.0, beta=0.0, seed=0, tie_tol=1e-6, max_avalanches=1)
    components = build(scene)
    state, stream = initial_state(scene, components)
    state.f[:] = [1.0, 1.0 - 5e-7, 0.5, 0.5, 0.5, 0.5]
    trace = numba_backend.run(
        state, stream, components.crack, components.loading, Limits(1, None), precision="float32"
    )
    assert trace.sizes[0] == 2 and trace.sweeps[0] == 1


def test_precision_is_validated() -> None:
    with pytest.raises(ValueError, match="precision"):
        attrs.evolve(BASE, precision="float16")


def test_force_steps_merge_avalanches() -> None:
    scene = Scene(width=60, height=60, alpha=0.9, beta=0.25, seed=4, max_cracked_fraction=0.3)
    exact = simulate(scene)
    stepped = simulate(attrs.evolve(scene, force_step=0.05))
    assert stepped.stop_reason == exact.stop_reason == "max_cracked_fraction"
    # The same grains crack (about), in fewer, larger avalanches.
    assert stepped.n_avalanches < 0.7 * exact.n_avalanches
    assert stepped.sizes.mean() > exact.sizes.mean()
    # The first avalanche is extremal; later ones start above threshold: F only grows in steps.
    assert stepped.force[0] == exact.force[0]
    ratio = stepped.force[1:] / stepped.force_after[:-1]
    assert (ratio >= 1.05 * (1 - 1e-12)).all()


def test_force_step_zero_is_the_extremal_loading() -> None:
    a = simulate(BASE)
    b = simulate(attrs.evolve(BASE, force_step=0.0))
    np.testing.assert_array_equal(a.crack_time, b.crack_time)
    with pytest.raises(ValueError, match="force_step"):
        attrs.evolve(BASE, force_step=-0.1)
