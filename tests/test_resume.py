"""Killed with SIGKILL at any moment and started again, a run or a sweep loses nothing.

The resumed output must equal an uninterrupted run's, array for array.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import granular_crack as gc
from granular_crack.engine.checkpoint import Checkpointed, CheckpointError, run_with_checkpoints
from granular_crack.io import load
from granular_crack.scenefile import load_scene

ARRAYS = ("force", "force_after", "sizes", "sweeps", "cracked_fraction", "trigger", "crack_time")
CLI = [sys.executable, "-m", "granular_crack.cli"]


def assert_same_run(a: gc.Result, b: gc.Result) -> None:
    assert a.stop_reason == b.stop_reason
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def wait_for(predicate, timeout: float = 60.0) -> bool:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return False


@pytest.mark.parametrize("backend", ["numba", "reference"])
def test_checkpoint_and_restore_in_process(tmp_path: Path, backend: str) -> None:
    scene = gc.Scene(width=40, height=30, alpha=0.8, beta=0.4, seed=9, backend=backend)
    ref = gc.simulate(scene)
    run = Checkpointed(scene)
    while not run.done:
        run.advance(23)
        run.save(tmp_path / "c.ckpt")
        run = Checkpointed.restore(tmp_path / "c.ckpt", scene)
    assert_same_run(run.result(), ref)


def test_resume_refuses_another_scene_and_damaged_files(tmp_path: Path) -> None:
    scene = gc.Scene(width=20, height=20, alpha=0.9, beta=0.25, seed=1, max_avalanches=50)
    path = tmp_path / "c.ckpt"
    run = Checkpointed(scene)
    run.advance(10)
    run.save(path)
    with pytest.raises(CheckpointError, match="another scene"):
        Checkpointed.restore(path, gc.Scene(width=20, height=20, alpha=0.9, beta=0.25, seed=2))
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(CheckpointError, match=f"{path}: unreadable checkpoint"):
        Checkpointed.restore(path, scene)


def test_a_newer_checkpoint_format_names_both_versions(tmp_path: Path) -> None:
    import h5py

    scene = gc.Scene(width=10, height=10, alpha=0.9, beta=0.25, max_avalanches=5)
    path = tmp_path / "c.ckpt"
    Checkpointed(scene).save(path)
    with h5py.File(path, "a") as h5:
        h5.attrs["format_version"] = 99
    with pytest.raises(CheckpointError, match=r"format_version=99 is newer .*\(<= 2\)"):
        Checkpointed.restore(path, scene)


def test_saving_by_time_gives_the_same_run(tmp_path: Path) -> None:
    scene = gc.Scene(width=30, height=30, alpha=0.9, beta=0.25, seed=5)
    got = run_with_checkpoints(scene, tmp_path / "c.ckpt", every_seconds=1e-6, chunk=17)
    assert_same_run(got, gc.simulate(scene))
    assert (tmp_path / "c.ckpt").exists()


def kill_repeatedly(cmd: list[str], cwd: Path, marker: Path, kills: int) -> int:
    """Start ``cmd``, SIGKILL it soon after ``marker`` appears, ``kills`` times; then let it finish."""
    rng = np.random.default_rng(0)
    killed_with_marker = 0
    for _ in range(kills):
        proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        if not wait_for(lambda p=proc: marker.exists() or p.poll() is not None):
            proc.kill()
            pytest.fail("the run never wrote its marker")
        time.sleep(float(rng.uniform(0.0, 0.3)))
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            killed_with_marker += 1
        proc.wait()
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return killed_with_marker


SCENE = """\
width = 48
height = 48
alpha = 0.9
beta = 0.25
seed = 7
backend = "reference"
"""


def test_sigkill_and_resume_a_single_run(tmp_path: Path) -> None:
    (tmp_path / "scene.toml").write_text(SCENE)
    cmd = [*CLI, "run", "scene.toml", "--out", "run.h5", "--checkpoint-every", "10", "--quiet"]
    kills = kill_repeatedly(cmd, tmp_path, tmp_path / "run.h5.ckpt", kills=3)
    assert kills >= 1, "no kill landed during the run: the test proved nothing"
    assert not (tmp_path / "run.h5.ckpt").exists()
    assert_same_run(load(tmp_path / "run.h5"), gc.simulate(load_scene(tmp_path / "scene.toml")))


SWEEP = """\
[scene]
width = 32
height = 32
alpha = 0.9
max_avalanches = 400
backend = "reference"

[grid]
beta = [0.25, 0.5, 1.0]

[seeds]
count = 2
"""


def test_sigkill_and_resume_a_sweep(tmp_path: Path) -> None:
    from granular_crack.sweep import Sweep, execute, read_summary

    (tmp_path / "sweep.toml").write_text(SWEEP)
    cmd = [*CLI, "sweep", "sweep.toml", "--workers", "1", "--quiet", "--out", "killed"]
    runs = tmp_path / "killed" / "runs"

    def some_run_done() -> bool:
        return runs.is_dir() and any(runs.glob("*.h5"))

    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert wait_for(lambda: some_run_done() or proc.poll() is not None)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = {p.name: p.stat().st_mtime_ns for p in runs.glob("*.h5")}
    assert 1 <= len(done_before) < 6
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert f"skipped {len(done_before)}" in out.stdout
    for name, mtime in done_before.items():
        assert (runs / name).stat().st_mtime_ns == mtime, "a finished run was run again"
    # a killed write may leave a temporary file, never a file under a run's name
    assert all(p.name.startswith(".") for p in runs.glob("*.tmp"))
    clean = Sweep.load(tmp_path / "sweep.toml", directory=tmp_path / "clean")
    execute(clean, workers=1)
    for run in clean.runs():
        assert_same_run(load(runs / run.path.name), load(run.path))
    assert len(read_summary(tmp_path / "killed" / "summary.csv")) == 6


def test_damaged_and_newer_run_files_name_the_file(tmp_path: Path) -> None:
    import h5py

    from granular_crack.io import save

    good = save(gc.simulate(gc.Scene(width=10, height=10, alpha=0.9, beta=0.25, max_avalanches=20)),
                tmp_path / "run.h5")  # fmt: skip
    cut = tmp_path / "cut.h5"
    cut.write_bytes(good.read_bytes()[:300])
    with pytest.raises(ValueError, match=f"{cut}: unreadable run file"):
        load(cut)
    with h5py.File(good, "a") as h5:
        del h5["crack_time"]
    with pytest.raises(ValueError, match=f"{good}: damaged run file"):
        load(good)
    with h5py.File(good, "a") as h5:
        h5.attrs["format_version"] = 7
    with pytest.raises(ValueError, match=r"format_version=7 is newer .*\(<= 1\).*this is "):
        load(good)


def test_a_finished_run_restored_names_its_update(tmp_path: Path) -> None:
    """A finished run, saved and restored, reported update "" (only a run that advanced set it)."""
    scene = gc.Scene(width=10, height=10, alpha=0.9, beta=0.3, seed=1)
    run = Checkpointed(scene)
    run.advance()
    assert run.done and run.result().update == "square"
    restored = Checkpointed.restore(run.save(tmp_path / "c.ckpt"), scene)
    assert restored.result().update == "square"
    assert_same_run(restored.result(), run.result())
    # Restored for another backend, it still names the one that ran it, beside that one's update
    # (before: backend 'reference' with update 'square').
    other = Checkpointed.restore(tmp_path / "c.ckpt", scene, "reference").result()
    assert (other.backend, other.update) == ("numba", "square")


@pytest.mark.parametrize("options", [{"precision": "float32"}, {"recompute_every": 5}], ids=str)
def test_resume_is_exact_with_the_scene_options(tmp_path: Path, options: dict) -> None:
    scene = gc.Scene(width=40, height=40, alpha=0.9, beta=0.3, seed=4, **options)
    run = Checkpointed(scene)
    while not run.done:
        run.advance(29)
        run.save(tmp_path / "c.ckpt")
        run = Checkpointed.restore(tmp_path / "c.ckpt", scene)
    assert_same_run(run.result(), gc.simulate(scene))


@pytest.mark.parametrize("option", [{"tolerance": 1e-3}, {"force_step": 0.01}], ids=str)
def test_approximate_or_stepped_runs_refuse_checkpoints(tmp_path: Path, option: dict) -> None:
    scene = gc.Scene(width=20, height=20, alpha=0.9, beta=0.3, **option)
    ((name, value),) = option.items()
    with pytest.raises(CheckpointError, match=rf"{name}={value!r} \(it must be 0\): checkpoints resume bit"):
        run_with_checkpoints(scene, tmp_path / "c.ckpt", every_avalanches=10)
    assert not (tmp_path / "c.ckpt").exists()


def test_a_plain_python_component_checkpoints_on_the_compiled_engine(tmp_path: Path) -> None:
    pytest.importorskip("granular_crack_geometry")
    scene = gc.Scene(width=12, height=10, alpha=0.9, beta=0.3, loading="uniform-additive", max_avalanches=30)
    got = run_with_checkpoints(scene, tmp_path / "c.ckpt", every_avalanches=7, strict=True)
    want = gc.simulate(scene, strict=True)
    assert got.backend == want.backend == "numba"
    assert_same_run(got, want)
    # and the run of the reference backend, forces bit for bit too
    oracle = gc.simulate(scene, backend="reference")
    np.testing.assert_array_equal(got.crack_time, oracle.crack_time)
    np.testing.assert_array_equal(got.force, oracle.force)


@pytest.mark.parametrize("attr", ["format_version", "backend", "stop_reason", "wall_time", "version"])
def test_a_run_file_missing_an_attribute_names_the_file(tmp_path: Path, attr: str) -> None:
    import h5py

    from granular_crack.io import save

    path = save(gc.simulate(gc.Scene(width=10, height=10, alpha=0.9, beta=0.25, max_avalanches=9)),
                tmp_path / "run.h5")  # fmt: skip
    with h5py.File(path, "a") as h5:
        del h5.attrs[attr]
    with pytest.raises(ValueError, match=f"{path}: damaged run file"):
        load(path)


def test_inconsistent_columns_or_crack_map_are_damage(tmp_path: Path) -> None:
    import h5py

    from granular_crack.io import load_records, save

    result = gc.simulate(gc.Scene(width=10, height=10, alpha=0.9, beta=0.25, max_avalanches=9))
    for damage in ("short column", "crack map"):
        path = save(result, tmp_path / f"{damage}.h5")
        with h5py.File(path, "a") as h5:
            if damage == "short column":
                del h5["avalanches/force"]
                h5["avalanches/force"] = np.zeros(3)
            else:
                h5["crack_time"][...] = 0
        with pytest.raises(ValueError, match=f"{path}: damaged run file"):
            load(path)
    garbage = tmp_path / "garbage.h5"
    garbage.write_bytes(b"not hdf5" * 20)
    with pytest.raises(ValueError, match=f"{garbage}: unreadable run file"):
        load_records(garbage)


@pytest.mark.parametrize("every", [{"every_avalanches": 10}, {"every_seconds": 1e-9, "chunk": 4}], ids=str)
def test_snapshots_survive_checkpoints(tmp_path: Path, every: dict) -> None:
    """Saved every 10 avalanches (or after every chunk of 4) with a snapshot every 7: the same snapshots."""
    scene = gc.Scene(width=20, height=20, alpha=0.9, beta=0.3, seed=2, snapshot_every=7, max_avalanches=60)
    plain = gc.simulate(scene)
    got = run_with_checkpoints(scene, tmp_path / "c.ckpt", **every)
    assert_same_run(got, plain)
    assert list(got.snapshots.avalanche) == [*range(7, 60, 7), 60]
    np.testing.assert_array_equal(got.snapshots.avalanche, plain.snapshots.avalanche)
    np.testing.assert_array_equal(got.snapshots.stress, plain.snapshots.stress)


def test_snapshots_are_restored_from_a_checkpoint(tmp_path: Path) -> None:
    """Saved and restored after every chunk of 11 (snapshots every 5): nothing is lost or repeated."""
    scene = gc.Scene(width=24, height=18, alpha=0.8, beta=0.4, seed=6, snapshot_every=5)
    plain = gc.simulate(scene)
    run = Checkpointed(scene)
    while not run.done:
        run.advance_to_snapshot(11)
        run.save(tmp_path / "c.ckpt")
        run = Checkpointed.restore(tmp_path / "c.ckpt", scene)
    got = run.result()
    assert_same_run(got, plain)
    np.testing.assert_array_equal(got.snapshots.avalanche, plain.snapshots.avalanche)
    np.testing.assert_array_equal(got.snapshots.stress, plain.snapshots.stress)


def test_a_scene_of_component_objects_is_refused_before_the_run(tmp_path: Path) -> None:
    """A checkpoint stores its scene as a file, which names its components. Before, such a run
    failed at its first save, the work done so far lost (every_seconds: that many seconds)."""
    import attrs

    from granular_crack.crack import ThresholdCrackRule
    from granular_crack.loading import ExtremalLoading
    from granular_crack.scenefile import scene_to_toml

    calls = []

    @attrs.frozen
    class Counted(ThresholdCrackRule):
        name = "counted-object"

        def crack(self, state, grains, stream):  # type: ignore[no-untyped-def]
            calls.append(1)
            super().crack(state, grains, stream)

    scene = gc.Scene(width=8, height=8, alpha=0.9, beta=0.25, max_avalanches=50, crack=Counted(alpha=0.9))
    ckpt = tmp_path / "run.ckpt"
    with pytest.raises(CheckpointError, match=r"cannot be checkpointed: crack=Counted\(.*register the class"):
        run_with_checkpoints(scene, ckpt, every_avalanches=20)
    assert not calls and not ckpt.exists()
    # An object of a registered class: the message gives the name to write instead.
    with pytest.raises(
        ValueError, match="give its registered name, loading='extremal', and its parameters in"
    ):
        scene_to_toml(gc.Scene(width=8, height=8, alpha=0.9, beta=0.25, loading=ExtremalLoading()))
