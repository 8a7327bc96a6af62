"""Invariants of the stress field on random piles (hypothesis).

Every row carries the piston's total, stresses are never negative, the field
is linear in ``f``, and the compiled kernel computes the oracle's field bit
for bit: for any q in [0, 1], any f >= 0, and after cracking any set of grains.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from granular_crack._kernels import full
from granular_crack.crack import ThresholdCrackRule
from granular_crack.engine.reference import LevelPlan
from granular_crack.engine.stream import VariateStream
from granular_crack.transfer import QModel, UniformQ
from tests.helpers import pile

unit = st.floats(0.0, 1.0, allow_nan=False)
force = st.floats(0.0, 1e6, allow_nan=False, allow_infinity=False)


@st.composite
def piles(draw: st.DrawFn):  # type: ignore[no-untyped-def]
    width = draw(st.integers(3, 40))
    height = draw(st.integers(1, 40))
    q = draw(arrays(np.float64, (height, width), elements=unit))
    f = draw(arrays(np.float64, (width,), elements=force))
    cracked = draw(arrays(np.bool_, (height, width)))
    alpha = draw(unit)
    beta = draw(unit)
    seed = draw(st.integers(0, 2**32 - 1))
    state = pile(width, height, q, f)
    grains = np.flatnonzero(cracked.ravel())
    state.cracked[grains] = True
    stream = VariateStream(QModel(UniformQ(beta=beta)), np.random.default_rng(seed))
    ThresholdCrackRule(alpha=alpha).crack(state, grains, stream)
    return state


def both_fields(state):  # type: ignore[no-untyped-def]
    ref = LevelPlan(state.graph).propagate(state.f, state.share)
    fast = np.empty_like(ref)
    g = state.graph
    full.propagate(g.parent_ptr, g.parent_idx, g.parent_edge, g.column, state.f, state.share, fast)
    return ref, fast


@given(piles())
def test_every_row_carries_the_piston_total(state) -> None:  # type: ignore[no-untyped-def]
    ref, _ = both_fields(state)
    h, w = state.graph.shape
    total = state.f.sum()
    rows = ref.reshape(h, w).sum(axis=1)
    np.testing.assert_allclose(rows, total, rtol=1e-12, atol=1e-300)


@given(piles())
def test_stress_is_never_negative_and_the_kernel_matches_the_oracle(state) -> None:  # type: ignore[no-untyped-def]
    ref, fast = both_fields(state)
    assert (ref >= 0.0).all()
    np.testing.assert_array_equal(fast, ref)


@given(piles(), st.data())
def test_the_field_is_linear_in_f(state, data) -> None:  # type: ignore[no-untyped-def]
    plan = LevelPlan(state.graph)
    f2 = data.draw(arrays(np.float64, state.f.shape, elements=force))
    a, b = data.draw(unit), data.draw(unit)
    combined = plan.propagate(a * state.f + b * f2, state.share)
    separate = a * plan.propagate(state.f, state.share) + b * plan.propagate(f2, state.share)
    scale = max(np.abs(separate).max(), np.abs(combined).max(), 1e-300)
    assert np.abs(combined - separate).max() <= 1e-12 * scale


@given(piles())
def test_splits_stay_normalised_after_cracks(state) -> None:  # type: ignore[no-untyped-def]
    share = state.share.reshape(-1, 2)
    assert ((share >= 0.0) & (share <= 1.0)).all()
    np.testing.assert_allclose(share.sum(axis=1), 1.0, rtol=0, atol=2e-16)
