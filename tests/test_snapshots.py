"""Snapshots of the stress field during a run (Scene.snapshot_every)."""

from __future__ import annotations

from pathlib import Path

import attrs
import numpy as np
import pytest

import granular_crack as gc
from granular_crack.io import load, save

ARRAYS = ("force", "force_after", "sizes", "sweeps", "cracked_fraction", "trigger", "crack_time")


@pytest.mark.parametrize("backend", ["numba", "reference"])
def test_snapshots_change_nothing_and_conserve_the_piston_force(backend: str) -> None:
    scene = gc.Scene(width=30, height=24, alpha=0.8, beta=0.4, seed=3, backend=backend)
    plain = gc.simulate(scene)
    snapped = gc.simulate(attrs.evolve(scene, snapshot_every=40))
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(snapped, name), getattr(plain, name), err_msg=name)
    snaps = snapped.snapshots
    assert plain.snapshots is None and snaps is not None
    t = plain.n_avalanches
    assert list(snaps.avalanche) == [*range(40, t + 1, 40), *([t] if t % 40 else [])]
    assert snaps.stress.shape == (len(snaps.avalanche), 24, 30)
    for k, w in zip(snaps.avalanche, snaps.stress, strict=True):
        # every row carries the piston's total force after avalanche k
        np.testing.assert_allclose(w.sum(axis=1), 30 * plain.force_after[k - 1], rtol=1e-12)
        assert (w >= 0).all()
        # no intact grain is above threshold between avalanches
        intact = (plain.crack_time == 0) | (plain.crack_time > k)
        assert (w[intact] < 1.0).all()


def test_a_snapshot_is_the_field_a_shorter_run_ends_with() -> None:
    scene = gc.Scene(width=25, height=20, alpha=0.9, beta=0.25, seed=5, snapshot_every=17)
    long = gc.simulate(attrs.evolve(scene, max_avalanches=51))
    short = gc.simulate(attrs.evolve(scene, max_avalanches=34))
    np.testing.assert_array_equal(long.snapshots.stress[1], short.snapshots.stress[-1])
    ref = gc.simulate(attrs.evolve(scene, max_avalanches=51, backend="reference"))
    np.testing.assert_allclose(ref.snapshots.stress, long.snapshots.stress, rtol=1e-12, atol=1e-300)


def test_snapshots_round_trip_through_the_run_file(tmp_path: Path) -> None:
    r = gc.simulate(gc.Scene(width=40, height=30, alpha=0.9, beta=0.25, max_avalanches=30, snapshot_every=10))
    back = load(save(r, tmp_path / "run.h5"))
    np.testing.assert_array_equal(back.snapshots.avalanche, [10, 20, 30])
    np.testing.assert_array_equal(back.snapshots.stress, r.snapshots.stress)
    assert back.scene.snapshot_every == 10


def test_snapshots_need_an_exact_run() -> None:
    scene = gc.Scene(width=12, height=10, alpha=0.9, beta=0.25, tolerance=1e-4, snapshot_every=5)
    with pytest.raises(ValueError, match=r"snapshot_every=5 needs an exact run: tolerance=0.0001"):
        gc.simulate(scene)
