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


def _approximate(tolerance: float, recompute_every: int | None = None):  # type: ignore[no-untyped-def]
    """BASE run with these knobs: the trace, the counters, and the field's worst error at the end.

    The error is the largest difference, in units of the threshold, between the kept field and a
    full recomputation from the final ``f`` and shares.
    """
    counters: dict[str, int] = {}
    components = build(BASE)
    state, stream = initial_state(BASE, components)
    trace = numba_backend.run(
        state, stream, components.crack, components.loading, Limits(600, None),
        tolerance=tolerance, recompute_every=recompute_every, counters=counters,
    )  # fmt: skip
    kept = state.stress.copy()
    numba_backend.initial_field(state.graph, state.f, state.share, state.stress)
    error = float(np.abs(kept - state.stress).max() * state.scale / state.thresholds.max())
    return trace, counters, error


def test_small_tolerance_stays_close_and_recomputes_less() -> None:
    exact, exact_counters, exact_error = _approximate(0.0)
    approx, approx_counters, error = _approximate(1e-8)
    assert exact_error == 0.0
    assert approx_counters["recomputed"] < exact_counters["recomputed"]  # measured: 2.38e6 < 2.87e6
    # Measured on BASE (600 avalanches): the same sizes and triggers throughout, F_av within
    # 4.3e-9 (relative), the field within 3.5e-8 of the threshold. Bounds: 10 x those.
    np.testing.assert_array_equal(approx.sizes, exact.sizes)
    np.testing.assert_array_equal(approx.trigger, exact.trigger)
    f_exact, f_approx = exact.force[100:].mean(), approx.force[100:].mean()
    assert abs(f_approx - f_exact) < 4e-8 * f_exact
    assert 0.0 < error < 3.5e-7


def test_recompute_every_bounds_the_drift_of_the_field() -> None:
    # recompute_every=1 recomputes the whole field after every avalanche, so the field the run
    # ends with is exactly a full recomputation; without it the dropped changes accumulate
    # (measured on BASE with tolerance 1e-4: 6.5e-4 of the threshold).
    _, _, drifted = _approximate(1e-4)
    _, _, recomputed = _approximate(1e-4, recompute_every=1)
    assert drifted > 1e-4
    assert recomputed == 0.0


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
    # Measured on BASE: the same 600 avalanche sizes, each F(t) within 2.9e-7 (relative) of the
    # float64 run, F_av within 1.7e-9. Bounds: 10 x those; and the runs must differ (float32 ran).
    np.testing.assert_array_equal(single.sizes, exact.sizes)
    assert not np.array_equal(single.force, exact.force)
    assert np.abs(single.force / exact.force - 1.0).max() < 3e-6
    window = slice(100, None)
    assert abs(single.force[window].mean() - exact.force[window].mean()) < 2e-8 * exact.force[window].mean()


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
