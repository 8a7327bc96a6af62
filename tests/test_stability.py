"""Numerical soundness at the extremes of every parameter (issue 5, the stability part).

Every run must end with a stop reason, without NaN or infinity, and with the
stress field conserving the piston force row by row (the q-model splits a
grain's load into shares that sum to one, cracked grains included).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from granular_crack.components import build
from granular_crack.engine import initial_state, numba_backend, reference
from granular_crack.engine.trace import STOP_REASONS, Limits
from granular_crack.scene import Scene

#: Measured largest relative row-total error on these scenes: 4.9e-15 (the 8 x 20000 pile), float64.
ROW_TOTAL_RTOL = 1e-12


def _run(scene: Scene, backend: str):  # type: ignore[no-untyped-def]
    components = build(scene)
    state, stream = initial_state(scene, components)
    limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
    engine = reference.run if backend == "reference" else numba_backend.run
    trace = engine(state, stream, components.crack, components.loading, limits)
    return trace, state


def _row_total_error(state) -> float:  # type: ignore[no-untyped-def]
    """Largest relative deviation of a row's total stress from the total piston force."""
    rows = state.stress.reshape(state.graph.shape)
    total = float(state.f.sum())
    if total == 0.0:
        return float(np.abs(rows).max())
    return float(np.abs(rows.sum(axis=1) - total).max() / total)


def _check(scene: Scene, backend: str) -> None:
    trace, state = _run(scene, backend)
    assert trace.stop_reason in STOP_REASONS
    for column in (trace.force, trace.force_after, trace.cracked_fraction):
        assert np.isfinite(column).all()
    assert np.isfinite(state.stress).all() and (state.stress >= 0).all()
    assert np.isfinite(state.f).all() and (state.f >= 0).all()
    assert np.isfinite(state.scale)
    assert (trace.sizes >= 1).all()
    assert _row_total_error(state) <= ROW_TOTAL_RTOL
    if trace.stop_reason == "all_cracked":
        assert state.cracked.all()


EXTREMES = [
    Scene(width=3, height=h, alpha=a, beta=b, seed=7)
    for a, b, h in itertools.product([0.0, 1e-12, 0.5, 1.0], [0.0, 1e-12, 1.0], [1, 2])
]


@pytest.mark.parametrize("scene", EXTREMES, ids=repr)
@pytest.mark.parametrize("backend", ["numba", "reference"])
def test_tiny_piles_at_extreme_parameters_end_cleanly(scene: Scene, backend: str) -> None:
    _check(scene, backend)


@pytest.mark.parametrize("alpha,beta", list(itertools.product([0.0, 1e-12, 0.5, 1.0], [0.0, 1e-12, 1.0])))
def test_extreme_parameters_on_a_square_pile(alpha: float, beta: float) -> None:
    scene = Scene(width=24, height=24, alpha=alpha, beta=beta, seed=3, max_avalanches=400)
    _check(scene, "numba")
    # The same run on both backends.
    a, _ = _run(scene, "numba")
    b, _ = _run(scene, "reference")
    np.testing.assert_array_equal(a.sizes, b.sizes)
    np.testing.assert_array_equal(a.force, b.force)


def test_tall_thin_pile() -> None:
    _check(Scene(width=8, height=20000, alpha=0.9, beta=0.25, seed=1, max_avalanches=200), "numba")


def test_wide_flat_pile() -> None:
    _check(Scene(width=3000, height=2, alpha=0.9, beta=0.25, seed=1), "numba")
    _check(Scene(width=2000, height=3, alpha=0.5, beta=1.0, seed=2, max_cracked_fraction=0.2), "reference")


def test_small_alpha_renormalises_f_without_underflow() -> None:
    """alpha = 1e-3 on 3 columns: f would underflow after ~100 cracks per column."""
    scene = Scene(width=3, height=60, alpha=1e-3, beta=0.25, seed=5)
    for backend in ("numba", "reference"):
        trace, state = _run(scene, backend)
        assert trace.stop_reason in ("all_cracked", "no_load")
        assert (trace.force > 0).all() and np.isfinite(trace.force).all()
        assert state.f.max() > 2.0**-256  # renormalised, never all underflowed


def test_beta_zero_is_deterministic_and_seed_free() -> None:
    """beta = 0: every q is 1/2, every first-row stress equal; the outcome does not depend on the seed.

    With f = 1 everywhere all grains carry exactly 1 (powers of two are
    exact), so the whole pile is at threshold together: the first avalanche
    cracks every grain in one sweep.
    """
    runs = [_run(Scene(width=16, height=16, alpha=0.9, beta=0.0, seed=s), "numba")[0] for s in (0, 1)]
    ref = _run(Scene(width=16, height=16, alpha=0.9, beta=0.0, seed=0), "reference")[0]
    for trace in runs:
        np.testing.assert_array_equal(trace.sizes, ref.sizes)
        np.testing.assert_array_equal(trace.force, ref.force)
    assert ref.sizes[0] == 16 * 16 and ref.sweeps[0] == 1 and ref.stop_reason == "all_cracked"


@pytest.mark.parametrize("backend", ["numba", "reference"])
def test_grains_within_tie_tol_crack_in_the_same_sweep(backend: str) -> None:
    """Two grains whose stresses differ by less than tie_tol crack together, in the first sweep."""
    scene = Scene(width=6, height=1, alpha=1.0, beta=0.0, seed=0, tie_tol=1e-9, max_avalanches=1)
    components = build(scene)
    state, stream = initial_state(scene, components)
    state.f[:] = [1.0, 1.0 - 5e-10, 0.5, 0.5, 0.5, 0.5]
    limits = Limits(1, None)
    engine = reference.run if backend == "reference" else numba_backend.run
    trace = engine(state, stream, components.crack, components.loading, limits)
    assert trace.sizes[0] == 2 and trace.sweeps[0] == 1
    np.testing.assert_array_equal(state.cracked, [True, True, False, False, False, False])
