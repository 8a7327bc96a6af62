"""Fault injection: full disks, killed processes, damaged files, wrong ports, extremes.

Each test provokes one fault and checks two things: the error is one clear
line naming what went wrong, and nothing that had finished is lost (no
half-written file under a final name, no temporary left behind, completed
runs kept).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import granular_crack as gc
from granular_crack.cli import main

SMALL = gc.Scene(width=30, height=20, alpha=0.8, beta=0.3, seed=4, max_avalanches=70)
CLI = [sys.executable, "-m", "granular_crack.cli"]


def leftovers(folder: Path) -> list[str]:
    """Temporary files (``.NAME.<hex>.tmp``) in ``folder``."""
    return sorted(p.name for p in folder.glob(".*.tmp"))


def file_size_limit(limit: int):  # type: ignore[no-untyped-def]
    """A ``preexec_fn`` that caps the size of any file the child writes (``ulimit -f``)."""

    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@pytest.fixture(scope="module")
def warm_kernels() -> None:
    """Compile (and cache) the kernels here: a child under a file-size limit must not write a cache."""
    gc.simulate(SMALL)


# --- full disk / file-size limit -----------------------------------------------------


def test_save_past_a_file_size_limit_is_an_oserror_and_leaves_nothing(
    tmp_path: Path, warm_kernels: None
) -> None:
    # In a child: the limit must not reach this process. The Result survives the
    # failed save (it is saved again, elsewhere, without the limit).
    script = textwrap.dedent(
        f"""
        import resource, sys
        import granular_crack as gc
        r = gc.simulate(gc.Scene(width=60, height=60, alpha=0.9, beta=0.25, seed=1))
        resource.setrlimit(resource.RLIMIT_FSIZE, (20000, resource.RLIM_INFINITY))
        try:
            gc.save(r, {str(tmp_path / "x.h5")!r})
        except OSError as exc:
            print("ERR", exc)
        resource.setrlimit(resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
        gc.save(r, {str(tmp_path / "y.h5")!r})
        print("SAVED", r.n_avalanches)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert (
        lines[0].startswith("ERR [Errno 27] cannot write") and "x.h5" in lines[0] and "too large" in lines[0]
    )
    assert not (tmp_path / "x.h5").exists()
    assert leftovers(tmp_path) == []
    assert gc.load(tmp_path / "y.h5").n_avalanches == int(lines[1].split()[1])


def test_run_out_past_a_file_size_limit_reports_and_keeps_the_summary(
    tmp_path: Path, warm_kernels: None
) -> None:
    out = tmp_path / "x.h5"
    args = ["run", "--width", "60", "--height", "60", "--avalanches", "0", "--out", str(out), "--json"]
    proc = subprocess.run(
        [*CLI, *args], capture_output=True, text=True, timeout=120, preexec_fn=file_size_limit(20000)
    )
    assert proc.returncode == 1, proc.stderr  # not 139: no crash
    assert "Traceback" not in proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "cannot write" in err[0] and str(out) in err[0], proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])  # the finished run's numbers are printed
    assert summary["stop_reason"] == "all_cracked" and "out" not in summary
    assert not out.exists() and leftovers(tmp_path) == []


def test_checkpoint_past_a_file_size_limit_warns_and_the_run_goes_on(
    tmp_path: Path, warm_kernels: None
) -> None:
    out = tmp_path / "x.h5"
    args = ["run", "--width", "60", "--height", "60", "--avalanches", "0", "--out", str(out)]
    proc = subprocess.run(
        [*CLI, *args, "--checkpoint-every", "200", "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=file_size_limit(20000),
    )
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    warnings = [line for line in proc.stderr.splitlines() if line.startswith("warning:")]
    assert warnings and all("x.h5.ckpt" in w and "previous checkpoint is kept" in w for w in warnings)
    assert "avalanches   : 751" in proc.stdout  # the run went on to its end
    assert leftovers(tmp_path) == []


def test_run_on_a_full_tmpfs(tmp_path: Path, warm_kernels: None) -> None:
    mount = tmp_path / "small"
    mount.mkdir()
    try:
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(mount)], check=True, capture_output=True
        )
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("mounting a tmpfs is not permitted here")
    try:
        (mount / "fill").write_bytes(b"\0" * 180 * 1024)
        out = mount / "x.h5"
        res = CliRunner().invoke(
            main,
            ["run", "--width", "60", "--height", "60", "--avalanches", "0", "--out", str(out), "--quiet"],
        )
        assert res.exit_code == 1
        assert "No space left on device" in res.output and "avalanches   : 751" in res.output
        assert not out.exists() and leftovers(mount) == []
    finally:
        subprocess.run(["umount", str(mount)], check=False)


# --- checkpoints at the ends of a run --------------------------------------------------


@pytest.mark.parametrize("every", ["1000", "70", "30s", "infs", "1e400s"])
def test_run_ending_before_its_first_checkpoint_writes_the_run(tmp_path: Path, every: str) -> None:
    out = tmp_path / "x.h5"
    args = ["run", "--width", "30", "--height", "20", "--avalanches", "70", "--out", str(out), "--quiet"]
    res = CliRunner().invoke(main, [*args, "--checkpoint-every", every])
    assert res.exit_code == 0, res.output
    assert np.array_equal(gc.load(out).crack_time, gc.simulate(gc.load(out).scene).crack_time)
    assert not Path(f"{out}.ckpt").exists() and leftovers(tmp_path) == []


def test_run_removes_temporaries_a_killed_checkpoint_write_left(tmp_path: Path) -> None:
    out = tmp_path / "x.h5"
    stale = [tmp_path / ".x.h5.ckpt.0123abcd.tmp", tmp_path / ".x.h5.deadbeef.tmp"]
    other = tmp_path / ".y.h5.0123abcd.tmp"  # another output's: not this run's to remove
    for p in [*stale, other]:
        p.write_bytes(b"\0" * 1000)
    args = ["run", "--width", "30", "--height", "20", "--avalanches", "70", "--out", str(out), "--quiet"]
    res = CliRunner().invoke(main, [*args, "--checkpoint-every", "20"])
    assert res.exit_code == 0, res.output
    assert leftovers(tmp_path) == [other.name]


def test_atomic_write_syncs_before_the_rename(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace", lambda a, b: (calls.append("replace"), real_replace(a, b))[1])
    gc.save(gc.simulate(SMALL), tmp_path / "x.h5")
    assert calls == ["fsync", "replace", "fsync"]  # the file, the rename, the folder
