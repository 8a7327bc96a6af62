"""The crack rule and one whole avalanche worked out by hand (docs/model.md, "Cracking").

Variates come from a counting stream (0.01, 0.02, ...), so each redraw is
recognisable by its value. Every case runs on the oracle's Python rule and on
the compiled kernel's reroute.
"""

from __future__ import annotations

import numpy as np
import pytest

from granular_crack._kernels import full
from granular_crack.crack import ThresholdCrackRule
from granular_crack.engine import numba_backend, reference
from granular_crack.engine.trace import Limits
from granular_crack.loading import ExtremalLoading
from tests.helpers import counting_stream, pile, q_of

W, H = 5, 3
Q0 = 0.3  # every q before the crack


def crack_python(state, grains, alpha):  # type: ignore[no-untyped-def]
    stream = counting_stream()
    state.cracked[grains] = True
    ThresholdCrackRule(alpha=alpha).crack(state, np.asarray(grains), stream)
    return stream.pos


def crack_compiled(state, grains, alpha):  # type: ignore[no-untyped-def]
    stream = counting_stream()
    stream.ensure(64)
    state.cracked[grains] = True
    g, pos = state.graph, stream.pos
    for n in grains:
        state.f[g.column[n]] *= alpha
        for j in range(g.parent_ptr[n], g.parent_ptr[n + 1]):
            pos = full.reroute(
                g.parent_idx[j], g.parent_edge[j], n, g.child_ptr, g.child_idx,
                state.share, state.cracked, stream.buffer, pos,
            )  # fmt: skip
    return pos


CRACKERS = pytest.mark.parametrize("crack", [crack_python, crack_compiled], ids=["python", "compiled"])


def grain(i: int, k: int) -> int:
    return i * W + k


@CRACKERS
def test_intact_neighbours_get_all_the_load(crack) -> None:  # type: ignore[no-untyped-def]
    s = pile(W, H, np.full((H, W), Q0))
    used = crack(s, [grain(1, 2)], 0.5)  # row 1 is odd: parents (0, 2) and (0, 3)
    assert used == 0
    assert q_of(s, 0, 2) == 1.0  # left-top sends everything to (1, 1)
    assert q_of(s, 0, 3) == 0.0  # right-top sends everything to (1, 3)
    assert s.share[2 * grain(0, 2) + 1] == 0.0 and s.share[2 * grain(0, 3) + 1] == 1.0
    np.testing.assert_array_equal(s.f, [1, 1, 0.5, 1, 1])
    untouched = np.ones(H * W - W, dtype=bool)
    untouched[[grain(0, 2), grain(0, 3)]] = False
    assert (s.share[0::2][untouched] == Q0).all()


@CRACKERS
def test_a_cracked_neighbour_means_a_redraw(crack) -> None:  # type: ignore[no-untyped-def]
    s = pile(W, H, np.full((H, W), Q0))
    s.cracked[grain(2, 1)] = True
    used = crack(s, [grain(2, 2)], 0.5)  # row 2 is even: parents (1, 1) and (1, 2)
    assert used == 1
    assert q_of(s, 1, 1) == 0.01  # (2, 1) is cracked: new q, the first variate
    assert s.share[2 * grain(1, 1) + 1] == 1.0 - 0.01
    assert q_of(s, 1, 2) == 0.0  # (2, 3) intact: all to it


@CRACKERS
def test_periodic_sides(crack) -> None:  # type: ignore[no-untyped-def]
    s = pile(W, H, np.full((H, W), Q0))
    s.cracked[grain(2, 4)] = True  # (2, -1) is (2, 4)
    used = crack(s, [grain(2, 0)], 1.0)  # parents (1, 4) and (1, 0)
    assert used == 1
    assert q_of(s, 1, 4) == 0.01
    assert q_of(s, 1, 0) == 0.0


@CRACKERS
def test_a_top_row_crack_only_lowers_its_column(crack) -> None:  # type: ignore[no-untyped-def]
    s = pile(W, H, np.full((H, W), Q0))
    before = s.share.copy()
    assert crack(s, [grain(0, 1)], 0.25) == 0
    np.testing.assert_array_equal(s.share, before)
    np.testing.assert_array_equal(s.f, [1, 0.25, 1, 1, 1])


@CRACKERS
def test_one_sweep_sees_all_its_cracks_and_draws_in_row_major_order(crack) -> None:  # type: ignore[no-untyped-def]
    s = pile(W, H, np.full((H, W), Q0))
    used = crack(s, [grain(1, 1), grain(1, 2), grain(2, 4)], 0.5)
    # (1, 1): left-top (0, 1) -> q = 1 since (1, 0) is intact; right-top (0, 2):
    #   (1, 2) cracks in the same sweep -> redraw 0.01.
    # (1, 2): left-top (0, 2): (1, 1) cracked -> redraw 0.02 (overwrites);
    #   right-top (0, 3): (1, 3) intact -> q = 0.
    # (2, 4): row 2 even, left-top (1, 3): (2, 3) intact -> q = 1;
    #   right-top (1, 4): (2, 0) intact -> q = 0.
    assert used == 2
    assert q_of(s, 0, 1) == 1.0
    assert q_of(s, 0, 2) == 0.02
    assert q_of(s, 0, 3) == 0.0
    assert q_of(s, 1, 3) == 1.0
    assert q_of(s, 1, 4) == 0.0
    np.testing.assert_array_equal(s.f, [1, 0.5, 0.5, 1, 0.5])


def hand_pile():  # type: ignore[no-untyped-def]
    q = np.zeros((2, 3))
    q[0] = [0.9, 0.5, 0.5]
    return pile(3, 2, q)


@pytest.mark.parametrize("run", [reference.run, numba_backend.run], ids=["reference", "numba"])
def test_a_whole_run_by_hand(run) -> None:  # type: ignore[no-untyped-def]
    """3 x 2 pile, q of row 0 = (0.9, 0.5, 0.5), alpha = 0.5.

    Row 1 carries w = (q01 + 1 - q00, q02 + 1 - q01, q00 + 1 - q02) = (0.6, 1.0, 1.4):
    avalanche 1 starts with scale 1/1.4 and cracks (1, 2); then q00 = 0 and
    q02 = 1 put 1.5 on (1, 0), which cracks (sweep 2: q00 redrawn to 0.01,
    q01 = 0); that puts 1.5 on (1, 1) (sweep 3: q01 and q02 redrawn to 0.02
    and 0.03). Row 0 then carries 0.5 everywhere, which avalanche 2 cracks at
    once with scale 2.
    """
    state = hand_pile()
    trace = run(state, counting_stream(), ThresholdCrackRule(alpha=0.5), ExtremalLoading(), Limits())
    assert trace.stop_reason == "all_cracked"
    np.testing.assert_array_equal(trace.sizes, [3, 3])
    np.testing.assert_array_equal(trace.sweeps, [3, 1])
    np.testing.assert_array_equal(trace.trigger, [5, 0])
    np.testing.assert_allclose(trace.force, [1 / 1.4, 1.0], rtol=1e-15)
    np.testing.assert_allclose(trace.force_after, [0.5 / 1.4, 0.5], rtol=1e-15)
    np.testing.assert_allclose(trace.cracked_fraction, [0.5, 1.0])
    np.testing.assert_array_equal(state.crack_time, [2, 2, 2, 1, 1, 1])
    assert [q_of(state, 0, k) for k in range(3)] == [0.01, 0.02, 0.03]


@pytest.mark.parametrize("run", [reference.run, numba_backend.run], ids=["reference", "numba"])
def test_ties_crack_together(run) -> None:  # type: ignore[no-untyped-def]
    """All q = 1/2: every stress is exactly 1, so the first sweep cracks the whole pile."""
    state = pile(4, 3, np.full((3, 4), 0.5))
    trace = run(state, counting_stream(), ThresholdCrackRule(alpha=0.5), ExtremalLoading(), Limits())
    np.testing.assert_array_equal(trace.sizes, [12])
    np.testing.assert_array_equal(trace.sweeps, [1])
    np.testing.assert_allclose(trace.force_after, [0.125])  # three cracks per column


def test_the_reroute_never_leaves_a_negative_share() -> None:
    """Three children and a q law near 0 and 1: the last intact child's ``1 - rest`` rounded to
    -2.2e-16 (float64), and in float32 a stick-broken share rounded above what was left (-1.5e-8).
    Both backends now keep every share >= 0, and the check on written shares refused these runs
    of the built-in rule before."""
    pytest.importorskip("granular_crack_geometry")
    import granular_crack as gc

    base = {"width": 24, "height": 24, "alpha": 0.5, "beta": 1.0, "lattice": "three-children",
            "q_distribution": "beta", "max_avalanches": 400}  # fmt: skip
    scene = gc.Scene(**base, seed=1, q_params={"a": 0.01})
    runs = [gc.simulate(scene, backend=b) for b in ("reference", "numba")]
    np.testing.assert_array_equal(runs[0].crack_time, runs[1].crack_time)
    np.testing.assert_array_equal(runs[0].force, runs[1].force)
    for seed in (1, 2, 3):  # refused on 9 seeds of 10 before
        single = gc.Scene(**base, seed=seed, q_params={"a": 0.2}, precision="float32", check_every=1)
        assert gc.simulate(single).stop_reason == "all_cracked"
