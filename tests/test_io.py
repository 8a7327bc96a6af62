"""Run files: the HDF5 round trip is exact, and writing never leaves a half file."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

import granular_crack as gc
from granular_crack import io
from granular_crack.scenefile import scene_from_toml


@pytest.fixture(scope="module")
def result() -> gc.Result:
    return gc.simulate(gc.Scene(width=24, height=16, alpha=0.8, beta=0.3, seed=5, max_avalanches=80))


def test_round_trip_gives_the_same_result(result: gc.Result, tmp_path: Path) -> None:
    path = io.save(result, tmp_path / "run.h5")
    back = gc.load(path)
    assert back.scene == result.scene
    for name in ("backend", "stop_reason", "wall_time", "version", "seed", "n_avalanches"):
        assert getattr(back, name) == getattr(result, name)
    for name in io.COLUMNS:
        a, b = getattr(back, name), getattr(result, name)
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert back.crack_time.shape == (16, 24)
    assert np.array_equal(back.crack_time, result.crack_time)


def test_the_file_describes_itself(result: gc.Result, tmp_path: Path) -> None:
    path = io.save(result, tmp_path / "run.h5")
    with h5py.File(path, "r") as h5:
        assert h5.attrs["format"] == io.FORMAT
        assert h5.attrs["seed"] == 5
        assert h5.attrs["version"] == gc.__version__
        assert h5.attrs["stop_reason"] == result.stop_reason
        scene = scene_from_toml(h5.attrs["scene_toml"])
        assert set(h5["avalanches"]) == set(io.COLUMNS)
    # The scene text alone reproduces the run.
    again = gc.simulate(scene)
    assert np.array_equal(again.crack_time, result.crack_time)


def test_an_empty_run_round_trips(tmp_path: Path) -> None:
    r = gc.simulate(gc.Scene(width=5, height=1, alpha=0.5, beta=0.0, max_avalanches=1))
    back = gc.load(io.save(r, tmp_path / "r.h5"))
    assert back.n_avalanches == r.n_avalanches
    assert np.array_equal(back.crack_time, r.crack_time)


def test_failed_write_leaves_no_file(
    result: gc.Result, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "run.h5"
    target.write_bytes(b"old")

    def boom(*_a: object, **_k: object) -> None:
        raise RuntimeError("disk full")

    monkeypatch.setattr(io, "scene_to_toml", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        io.save(result, target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["run.h5"]


def test_not_a_run_file(tmp_path: Path) -> None:
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as h5:
        h5.attrs["format"] = "something-else"
    with pytest.raises(ValueError, match="not a granular-crack run file"):
        gc.load(path)


def test_newer_format_is_refused(result: gc.Result, tmp_path: Path) -> None:
    path = io.save(result, tmp_path / "run.h5")
    with h5py.File(path, "a") as h5:
        h5.attrs["format_version"] = io.FORMAT_VERSION + 1
    with pytest.raises(ValueError, match="newer"):
        gc.load(path)


def test_progress_does_not_change_the_run() -> None:
    scene = gc.Scene(width=60, height=60, alpha=0.9, beta=0.25, seed=2, max_avalanches=400)
    reports: list[object] = []
    with_progress = gc.simulate(scene, progress=reports.append)
    without = gc.simulate(scene)
    assert np.array_equal(with_progress.crack_time, without.crack_time)
    assert np.array_equal(with_progress.force, without.force)
    assert reports[0].avalanches == 0 and not reports[0].done  # type: ignore[attr-defined]
    last = reports[-1]
    assert last.done and last.avalanches == without.n_avalanches  # type: ignore[attr-defined]
    assert last.cracked_fraction == without.cracked_fraction[-1]  # type: ignore[attr-defined]
    assert all(not r.done for r in reports[:-1])  # type: ignore[attr-defined]


def test_records_round_trip(result: gc.Result, tmp_path: Path) -> None:
    records = {"summary": result.summary(), "extra": {"profile": np.arange(5.0), "label": "x", "n": 3}}
    path = io.save(result, tmp_path / "run.h5", records=records)
    back = io.load_records(path)
    assert back["summary"]["stop_reason"] == result.stop_reason
    assert back["summary"]["mean_force"] == result.summary()["mean_force"]
    assert np.array_equal(back["extra"]["profile"], np.arange(5.0))
    assert back["extra"]["label"] == "x" and back["extra"]["n"] == 3
    assert io.load_records(io.save(result, tmp_path / "plain.h5")) == {}


def test_a_record_that_cannot_be_stored_leaves_no_file(result: gc.Result, tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="cannot be stored"):
        io.save(result, tmp_path / "run.h5", records={"bad": {"x": [object()]}})
    assert list(tmp_path.iterdir()) == []


def test_files_get_the_usual_permissions_and_a_missing_folder_is_named(
    result: gc.Result, tmp_path: Path
) -> None:
    import os
    import stat

    umask = os.umask(0o022)
    os.umask(umask)
    path = io.save(result, tmp_path / "run.h5")
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    with pytest.raises(FileNotFoundError, match=r"'.*nowhere' does not exist"):
        io.save(result, tmp_path / "nowhere" / "run.h5")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.h5"]
