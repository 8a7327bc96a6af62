"""The update orders of the threshold rule (docs/model.md, "Update order").

Hand-worked piles for each schedule, the random choice against SplitMix64's
published outputs, every backend and update mode against the reference
backend on random scenes, and resumption from checkpoints.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import granular_crack as gc
from granular_crack._kernels import full
from granular_crack.components import build
from granular_crack.crack.threshold import SCHEDULES, choice_index, choice_key
from granular_crack.engine import initial_state, numba_backend, reference
from granular_crack.engine.checkpoint import Checkpointed
from granular_crack.engine.trace import Limits

# Vigna's splitmix64.c from state 1234567 and from state 0: its first outputs.
SPLITMIX_1234567 = [
    6457827717110365317,
    3203168211198807973,
    9817491932198370423,
    4593380528125082431,
    16408922859458223821,
]
SPLITMIX_0 = [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]
PRIME = 2**61 - 1  # a modulus the kernel's int64 takes


def _scene(schedule: str, **fields: object) -> gc.Scene:
    return gc.Scene(crack_params={"schedule": schedule}, **fields)  # type: ignore[arg-type]


def _pile(schedule: str, seed: int = 3) -> gc.Scene:
    """3 x 2 at beta = 0 (every q exactly 1/2), alpha = 1/2: every grain starts at threshold."""
    return _scene(schedule, width=3, height=2, alpha=0.5, beta=0.0, seed=seed)


# Worked out by hand (grain i * 3 + k; row 1 is odd: (1, k) has parents (0, k) and (0, k + 1);
# w(1, k) = (1 - q_k) f_k + q_{k+1} f_{k+1}, all f = 1 and all q = 1/2 at the start).
#
# parallel: all six are at threshold (w = 1) and crack in one sweep; each column
# is hit twice, f = 1/4.
#
# sequential: avalanche 1 (scale 1): grain 0 (a tie of six, the lowest) -> f0 = 1/2, row 1
# becomes (3/4, 1, 3/4); grains 1, 2, 4 are left at threshold; grain 1 -> f1 = 1/2, row 1
# (1/2, 3/4, 3/4), only grain 2 left; grain 2 -> all f = 1/2, row 1 all 1/2: s = 3. Avalanche 2:
# scale 2 (F = 2 * 1/2 = 1), grains 3, 4, 5 tie; 3 cracks: f0 = 1/4, q0 = 0 (grain 5 intact),
# q1 = 0 (grain 4 intact), row 1 = (0, 3/4, 1/2), true (0, 3/2, 1): 4 (3/2) before 5 (1);
# 4 cracks: f1 = 1/4, q1 redrawn (1/2), q2 = 0, row 1 = (1/8, 1/8, 3/4); 5 cracks. s = 3.
#
# random (seed 3; the draws are choice_index(key, c, m) with c the grains cracked so far:
# m = 6 at c = 0 gives 5, m = 4 at c = 1 gives 0, m = 3 at c = 2 gives 2, m = 2 at c = 4 gives 0,
# checked below): avalanche 1: grain 5 -> f2 = 1/2, q2 = 1, q0 = 0, row 1 = (3/2, 1, 0) and
# A = {0, 1, 3, 4}; grain 0 -> f0 = 1/2, row 1 = (1, 1, 0), A = {1, 3, 4}; grain 4 -> f1 = 1/2,
# q1 = 1, q2 redrawn, row 1 = (1, 1/4, 1/4), A = {3}; grain 3 -> f0 = 1/4: s = 4, F after =
# (1/4 + 1/2 + 1/2) / 3 = 5/12. Avalanche 2: grains 1 and 2 at 1/2, scale 2, F = 5/6, trigger 1;
# A = {1, 2}, grain 1 -> f1 = 1/4, grain 2 still at threshold and cracks: s = 2, F after = 1/2.
HAND_WORKED = {
    "parallel": dict(
        sizes=[6], sweeps=[1], force=[1.0], force_after=[0.25], trigger=[0], crack_time=[[1, 1, 1], [1, 1, 1]]
    ),
    "sequential": dict(
        sizes=[3, 3],
        sweeps=[3, 3],
        force=[1.0, 1.0],
        force_after=[0.5, 0.5],
        trigger=[0, 3],
        crack_time=[[1, 1, 1], [2, 2, 2]],
    ),
    "random": dict(
        sizes=[4, 2],
        sweeps=[4, 2],
        force=[1.0, 5 / 6],
        force_after=[5 / 12, 0.5],
        trigger=[0, 1],
        crack_time=[[1, 2, 2], [1, 1, 1]],
    ),
}


def test_the_random_choice_is_splitmix64() -> None:
    for key, outputs in ((1234567, SPLITMIX_1234567), (0, SPLITMIX_0)):
        for c, out in enumerate(outputs):
            assert choice_index(key, c, 2**64) == out
            assert full.choice_index(np.uint64(key), c, PRIME) == out % PRIME
    rng = np.random.default_rng(3)
    key = choice_key(rng)
    # The draws the hand-worked random pile assumes.
    assert [choice_index(key, c, m) for c, m in ((0, 6), (1, 4), (2, 3), (4, 2))] == [5, 0, 2, 0]
    for c in range(50):
        for m in (2, 3, 7, 1000):
            assert full.choice_index(np.uint64(key), c, m) == choice_index(key, c, m)


def test_the_choice_key_draws_nothing_and_depends_on_the_seed() -> None:
    rng = np.random.default_rng(3)
    before = rng.bit_generator.state
    assert choice_key(rng) == choice_key(np.random.default_rng(3)) != choice_key(np.random.default_rng(4))
    assert rng.bit_generator.state == before


@pytest.mark.parametrize("backend", ["reference", "numba"])
@pytest.mark.parametrize("schedule", SCHEDULES)
def test_hand_worked_pile(schedule: str, backend: str) -> None:
    r = gc.simulate(_pile(schedule), backend=backend)
    want = HAND_WORKED[schedule]
    assert r.stop_reason == "all_cracked"
    for name in ("sizes", "sweeps", "trigger", "crack_time"):
        np.testing.assert_array_equal(getattr(r, name), np.array(want[name]), err_msg=name)
    for name in ("force", "force_after"):
        np.testing.assert_allclose(getattr(r, name), want[name], rtol=1e-15, err_msg=name)


def test_parallel_is_the_default_and_other_names_are_refused() -> None:
    default = gc.simulate(gc.Scene(width=30, height=30, alpha=0.8, beta=0.3, seed=5, max_avalanches=200))
    named = gc.simulate(
        _scene("parallel", width=30, height=30, alpha=0.8, beta=0.3, seed=5, max_avalanches=200)
    )
    for name in ("sizes", "sweeps", "force", "crack_time"):
        np.testing.assert_array_equal(getattr(default, name), getattr(named, name))
    with pytest.raises(ValueError, match="schedule='serial' is not allowed: schedule must be one of paral"):
        gc.simulate(_pile("serial"))


def _run(scene: gc.Scene, backend: str, **options: object) -> tuple[object, np.ndarray, np.ndarray]:
    components = build(scene)
    state, stream = initial_state(scene, components)
    limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
    if backend == "reference":
        trace = reference.run(state, stream, components.crack, components.loading, limits)
    else:
        trace = numba_backend.run(state, stream, components.crack, components.loading, limits, **options)
    return trace, state.crack_time.copy(), state.stress.copy()


def _random_scenes(count: int, seed: int = 20261216) -> list[gc.Scene]:
    rng = np.random.default_rng(seed)
    scenes = []
    for j in range(count):
        width = int(rng.integers(3, 31))
        height = int(rng.integers(1, 31))
        alpha = float(rng.choice([0.0, 1.0, rng.random(), 0.9]))
        beta = float(rng.choice([0.0, 1.0, rng.random(), 0.25]))
        limit = None if width * height <= 300 else int(rng.integers(50, 200))
        schedule = SCHEDULES[1 + j % 2]
        scenes.append(
            _scene(schedule, width=width, height=height, alpha=alpha, beta=beta, seed=j, max_avalanches=limit)
        )
    return scenes


EDGE_SCENES = [
    scene
    for s in ("sequential", "random")
    for scene in (
        _scene(s, width=40, height=40, alpha=0.9, beta=0.0, seed=4, max_avalanches=100),  # exact ties
        # Ties within tie_tol; thresholds that are not a power of two (the division path).
        _scene(s, width=30, height=30, alpha=0.9, beta=1e-12, seed=1, max_avalanches=150),
        _scene(s, width=20, height=20, alpha=0.8, beta=0.5, seed=10, threshold=0.7),
    )
]


@pytest.mark.parametrize("scene", EDGE_SCENES + _random_scenes(16), ids=repr)
def test_every_backend_and_update_mode_equals_the_reference(scene: gc.Scene) -> None:
    ta, ca, sa = _run(scene, "reference")
    for options in ({}, {"update": "band"}, {"update": "graph"}, {"kernel": "full"}):
        tb, cb, sb = _run(scene, "numba", **options)
        where = f"{scene!r} {options}"
        assert ta.stop_reason == tb.stop_reason, where
        for name in ("sizes", "sweeps", "trigger"):
            np.testing.assert_array_equal(getattr(ta, name), getattr(tb, name), err_msg=where)
        for name in ("force", "force_after"):  # bit for bit: both sum f from the left (column_mean)
            np.testing.assert_array_equal(getattr(ta, name), getattr(tb, name), err_msg=where)
        np.testing.assert_array_equal(ca, cb, err_msg=where)
        np.testing.assert_array_equal(sa, sb, err_msg=where)


def test_one_grain_sweeps_crack_one_grain_each() -> None:
    for schedule in ("sequential", "random"):
        r = gc.simulate(
            _scene(schedule, width=30, height=30, alpha=0.9, beta=0.3, seed=2, max_avalanches=300)
        )
        np.testing.assert_array_equal(r.sizes, r.sweeps)


@pytest.mark.parametrize("backend", ["numba", "reference"])
@pytest.mark.parametrize("schedule", ["sequential", "random"])
def test_checkpoints_resume_bit_for_bit(tmp_path: Path, backend: str, schedule: str) -> None:
    scene = _scene(schedule, width=30, height=25, alpha=0.8, beta=0.4, seed=9, backend=backend)
    ref = gc.simulate(scene)
    run = Checkpointed(scene)
    while not run.done:
        run.advance(17)
        run.save(tmp_path / "c.ckpt")
        run = Checkpointed.restore(tmp_path / "c.ckpt", scene)
    out = run.result()
    assert out.stop_reason == ref.stop_reason
    for name in ("force", "force_after", "sizes", "sweeps", "cracked_fraction", "trigger", "crack_time"):
        np.testing.assert_array_equal(getattr(out, name), getattr(ref, name), err_msg=name)
