"""Sweeps: grid times seeds, skipping finished runs, Dask against local, and every bad input."""

from __future__ import annotations

from pathlib import Path

import attrs
import numpy as np
import pytest
from click.testing import CliRunner

from granular_crack.cli import main
from granular_crack.io import load
from granular_crack.sweep import Sweep, SweepError, execute, read_summary, scene_id

BASE = """\
[scene]
width = 24
height = 24
alpha = 0.9
max_avalanches = 150

[grid]
beta = [0.25, 1.0]

[seeds]
count = 2
start = 3
"""

ARRAYS = ("force", "force_after", "sizes", "sweeps", "cracked_fraction", "trigger", "crack_time")


def test_grid_times_seeds_and_stable_ids(tmp_path: Path) -> None:
    sweep = Sweep.from_toml(BASE, directory=tmp_path)
    runs = sweep.runs()
    assert [(r.scene.beta, r.scene.seed) for r in runs] == [(0.25, 3), (0.25, 4), (1.0, 3), (1.0, 4)]
    assert len({r.id for r in runs}) == 4
    assert all(r.id == scene_id(r.scene) for r in runs)
    # the id depends on the scene only, not on where it stands in the grid
    reordered = Sweep.from_toml(BASE.replace("[0.25, 1.0]", "[1.0, 0.25]"), directory=tmp_path)
    assert {r.id for r in reordered.runs()} == {r.id for r in runs}


def test_a_sweep_runs_once_and_skips_what_is_done(tmp_path: Path) -> None:
    sweep = Sweep.from_toml(BASE, directory=tmp_path)
    rows = execute(sweep, workers=1)
    assert [row["skipped"] for row in rows] == [False] * 4
    summary = read_summary(tmp_path / "summary.csv")
    assert [float(r["beta"]) for r in summary] == [0.25, 0.25, 1.0, 1.0]
    assert all(r["stop_reason"] for r in summary)
    # A row says what it ran, the base scene's values too (before: only the grid's and the seed).
    assert all((r["width"], r["alpha"], r["max_avalanches"], r["crack"]) == ("24", "0.9", "150", "threshold")
               for r in summary)  # fmt: skip
    pooled = read_summary(tmp_path / "pooled.csv")
    assert [(float(r["beta"]), int(r["runs"])) for r in pooled] == [(0.25, 2), (1.0, 2)]
    mtimes = {p: p.stat().st_mtime_ns for p in (tmp_path / "runs").glob("*.h5")}
    again = execute(sweep, workers=1)
    assert [row["skipped"] for row in again] == [True] * 4
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "runs").glob("*.h5")} == mtimes


def test_two_local_workers_give_the_same_runs(tmp_path: Path) -> None:
    one = Sweep.from_toml(BASE, directory=tmp_path / "one")
    two = Sweep.from_toml(BASE, directory=tmp_path / "two")
    execute(one, workers=1)
    execute(two, workers=2)
    for a, b in zip(one.runs(), two.runs(), strict=True):
        ra, rb = load(a.path), load(b.path)
        for name in ARRAYS:
            np.testing.assert_array_equal(getattr(ra, name), getattr(rb, name), err_msg=name)


def test_a_dask_cluster_gives_the_same_runs_as_local_execution(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    local = Sweep.from_toml(BASE, directory=tmp_path / "local")
    execute(local, workers=1)
    with distributed.LocalCluster(
        host="127.0.0.1", protocol="tcp://", n_workers=1, threads_per_worker=1, processes=False,
        dashboard_address=None,
    ) as cluster:  # fmt: skip
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = Sweep.from_toml(BASE, directory=tmp_path / "dask")
        execute(remote, scheduler=cluster.scheduler_address)
    for a, b in zip(local.runs(), remote.runs(), strict=True):
        ra, rb = load(a.path), load(b.path)
        for name in ARRAYS:
            np.testing.assert_array_equal(getattr(ra, name), getattr(rb, name), err_msg=name)


BAD = [
    ("unknown table", BASE + "\n[extra]\nx = 1\n", "unknown key 'extra'"),
    ("unknown scene key", BASE.replace("alpha = 0.9", "alpha = 0.9\ncolour = 1"), "unknown key 'colour'"),
    ("unknown grid key", BASE.replace("beta = [", "gamma = [1]\nbeta = ["), "grid.gamma is not a scene key"),
    ("wrong type", BASE.replace("width = 24", 'width = "wide"'), "width"),
    ("nan", BASE.replace("alpha = 0.9", "alpha = nan"), "alpha=nan"),
    ("infinite", BASE.replace("beta = [0.25, 1.0]", "beta = [0.25, inf]"), "beta=inf"),
    ("negative size", BASE.replace("height = 24", "height = -3"), "height=-3"),
    ("zero size", BASE.replace("width = 24", "width = 0"), "width=0"),
    ("empty grid list", BASE.replace("[0.25, 1.0]", "[]"), "grid.beta=[] must be a non-empty list"),
    ("no seeds", BASE.replace("count = 2", "count = 0"), "seeds.count=0"),
    ("seed in scene", BASE.replace("alpha = 0.9", "alpha = 0.9\nseed = 1"), "scene.seed is not allowed"),
    ("not toml", BASE + "\n[[[", "not valid TOML"),
    ("unknown component", BASE.replace("alpha = 0.9", 'alpha = 0.9\nq_distribution = "nope"'), "'nope'"),
    ("unknown recorder", BASE.replace("alpha = 0.9", 'alpha = 0.9\nrecord = ["nope"]'), "'nope'"),
    ("bad component parameter", BASE.replace("alpha = 0.9", "alpha = 0.9\n[scene.q_params]\nzz = 1"), "zz"),
]


@pytest.mark.parametrize(("case", "text", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_sweeps_say_why_and_write_nothing(tmp_path: Path, case: str, text: str, message: str) -> None:
    (tmp_path / "sweep.toml").write_text(text)
    out = CliRunner().invoke(main, ["sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "o")])
    assert out.exit_code == 2, out.output
    assert message in out.output
    assert not (tmp_path / "o").exists()


def test_a_lattice_too_big_for_memory_is_refused_before_anything_runs(tmp_path: Path) -> None:
    (tmp_path / "sweep.toml").write_text(BASE.replace("width = 24", "width = 400000000"))
    out = CliRunner().invoke(main, ["sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "o")])
    assert out.exit_code == 2
    assert "GiB" in out.output and "refused before allocating" in out.output
    assert not (tmp_path / "o").exists()


def test_an_unreachable_scheduler_is_an_error_and_writes_nothing(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    sweep = Sweep.from_toml(BASE, directory=tmp_path / "o")
    with pytest.raises(SweepError, match=r"scheduler='tcp://127.0.0.1:9' cannot be reached"):
        execute(sweep, scheduler="tcp://127.0.0.1:9", timeout=1.0)
    assert not (tmp_path / "o").exists()


def test_dry_run_lists_the_runs(tmp_path: Path) -> None:
    (tmp_path / "sweep.toml").write_text(BASE)
    out = CliRunner().invoke(
        main, ["sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "o"), "--dry-run"]
    )
    assert out.exit_code == 0, out.output
    assert "4 runs (0 already done)" in out.output
    assert out.output.count("to run") == 4
    assert not (tmp_path / "o").exists()


SWEEP_EXAMPLES = sorted((Path(__file__).parent.parent / "docs" / "examples" / "sweeps").glob("*.toml"))


@pytest.mark.parametrize("path", SWEEP_EXAMPLES, ids=lambda p: p.name)
def test_example_sweeps_are_valid_and_run_shortened(path: Path, tmp_path: Path) -> None:
    sweep = Sweep.load(path, directory=tmp_path)
    assert len(sweep.runs()) >= 2
    # the same grid on a small pile, one seed, a few avalanches
    base = {**sweep.base, "width": 12, "height": 12, "max_avalanches": 20}
    small = attrs.evolve(sweep, base=base, seeds=sweep.seeds[:1], directory=tmp_path / "small")
    rows = execute(small, workers=1)
    assert len(rows) == len(small.points())
    assert all(row["avalanches"] >= 1 for row in rows)


def test_only_old_temporary_files_are_cleaned(tmp_path: Path) -> None:
    import os
    import time

    from granular_crack.sweep import STALE_AFTER_S

    runs = tmp_path / "runs"
    runs.mkdir()
    old, fresh = runs / ".a.h5.0000.tmp", runs / ".b.h5.1111.tmp"
    old.touch()
    fresh.touch()
    past = time.time() - STALE_AFTER_S - 5
    os.utime(old, (past, past))
    execute(Sweep.from_toml(BASE, directory=tmp_path), workers=1)
    assert not old.exists() and fresh.exists()  # another sweep may be writing the fresh one


def test_runs_another_sweep_finished_meanwhile_are_not_counted_as_run(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Two copies of one sweep into one folder: each reported "ran" for runs the other finished."""
    import granular_crack.sweep as sweep_module

    real = sweep_module.run_one

    def other_sweep_first(scene_toml: str, path: str):  # type: ignore[no-untyped-def]
        real(scene_toml, path)  # another sweep writes the run just before this one gets to it
        return real(scene_toml, path)

    monkeypatch.setattr(sweep_module, "run_one", other_sweep_first)
    (tmp_path / "sweep.toml").write_text(BASE)
    out = CliRunner().invoke(main, ["sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "o"),
                                    "--workers", "1", "--quiet"])  # fmt: skip
    assert out.exit_code == 0, out.output
    assert "ran 0, skipped 0, found done meanwhile 4;" in out.output, out.output
