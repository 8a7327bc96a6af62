"""Fault injection: full disks, killed processes, damaged files, wrong ports, extremes.

Each test provokes one fault and checks two things: the error is one clear
line naming what went wrong, and nothing that had finished is lost (no
half-written file under a final name, no temporary left behind, completed
runs kept).
"""

from __future__ import annotations

import contextlib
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
    from granular_crack.engine.checkpoint import Checkpointed

    gc.simulate(SMALL)
    run = Checkpointed(SMALL)  # the chunked path's kernels too (run --checkpoint-every)
    while not run.done:
        run.advance(20)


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
    assert warnings, proc.stderr
    assert all("x.h5.ckpt" in w and "previous checkpoint is kept" in w for w in warnings)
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


# --- inputs that must be refused ---------------------------------------------------------


def scene_file(tmp_path: Path, extra: str = "", name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text("width = 10\nheight = 8\nalpha = 0.5\nbeta = 0.5\n" + extra)
    return path


def sweep_file(tmp_path: Path, text: str, name: str = "sw.toml") -> Path:
    path = tmp_path / name
    path.write_text("[scene]\nwidth = 10\nheight = 8\nbeta = 0.5\nmax_avalanches = 20\n" + text)
    return path


@pytest.mark.parametrize("seed", [2**63, 2**64, 10**30])
def test_seeds_beyond_64_bits_are_refused_before_the_run(tmp_path: Path, seed: int) -> None:
    with pytest.raises(
        ValueError, match=rf"seed={seed} is not allowed: seed must be an integer in \[0, {2**63 - 1}\]"
    ):
        gc.Scene(width=10, height=8, alpha=0.5, beta=0.5, seed=seed)
    res = CliRunner().invoke(main, ["scene", "check", str(scene_file(tmp_path, f"seed = {seed}\n"))])
    assert res.exit_code == 1 and f"s.toml:5: seed={seed} is not allowed" in res.output


def test_the_largest_seed_runs_and_is_saved(tmp_path: Path) -> None:
    scene = gc.Scene(width=10, height=8, alpha=0.5, beta=0.5, seed=2**63 - 1, max_avalanches=10)
    result = gc.simulate(scene)
    back = gc.load(gc.save(result, tmp_path / "x.h5"))
    assert back.scene.seed == 2**63 - 1 and np.array_equal(back.crack_time, result.crack_time)


def test_simulate_refuses_an_unknown_recorder() -> None:
    scene = gc.Scene(width=10, height=8, alpha=0.5, beta=0.5, record=["nope"])
    with pytest.raises(
        ValueError, match=r"record: recorder='nope' is not a known recorder: available are .*summary"
    ):
        gc.simulate(scene)


def test_scene_check_refuses_what_run_refuses_on_the_reference_backend(tmp_path: Path) -> None:
    path = scene_file(tmp_path, 'backend = "reference"\ntolerance = 1e-3\n')
    check = CliRunner().invoke(main, ["scene", "check", str(path)])
    run = CliRunner().invoke(main, ["run", str(path), "--quiet"])
    assert check.exit_code == 1 and run.exit_code == 2
    message = "tolerance=0.001 is implemented by the numba backend only"
    assert f"s.toml:6: {message}" in check.output and message in run.output


def test_binary_scene_and_sweep_files_are_one_line_errors(tmp_path: Path) -> None:
    garbage = tmp_path / "g.toml"
    garbage.write_bytes(bytes(range(128, 256)) * 20)
    res = CliRunner().invoke(main, ["scene", "check", str(garbage)])
    assert (
        res.exit_code == 1
        and res.output.strip() == f"{garbage}: not a scene file: not UTF-8 text (byte 0 is 0x80)"
    )
    res = CliRunner().invoke(main, ["sweep", str(garbage), "--dry-run"])
    assert res.exit_code == 2 and f"{garbage}: not a sweep file: not UTF-8 text" in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)


def test_a_grid_that_repeats_a_value_is_refused(tmp_path: Path) -> None:
    res = CliRunner().invoke(
        main, ["sweep", str(sweep_file(tmp_path, "[grid]\nalpha = [0.5, 0.5]\n")), "--dry-run"]
    )
    assert res.exit_code == 2 and "grid.alpha=[0.5, 0.5] repeats the value 0.5" in res.output
    assert not (tmp_path / "sweep-out").exists()


def test_a_huge_seed_count_is_refused_at_once(tmp_path: Path) -> None:
    path = sweep_file(tmp_path, "alpha = 0.5\n[seeds]\ncount = 100000000\n")
    res = CliRunner().invoke(main, ["sweep", str(path), "--dry-run"])
    assert res.exit_code == 2 and "seeds.count=100000000 must be an integer in [1, 100000]" in res.output
    path = sweep_file(tmp_path, "alpha = 0.5\n[grid]\nbeta = [0.1, 0.2, 0.3]\n[seeds]\ncount = 50000\n")
    res = CliRunner().invoke(main, ["sweep", str(path), "--dry-run"])
    assert res.exit_code == 2 and "the sweep has 150000 runs (3 grid points x 50000 seeds)" in res.output


@pytest.mark.parametrize(
    ("path", "message"),
    [
        ("/dev/zero", "is not allowed: it must be a regular file"),
        ("/etc/passwd", "cannot be read as an edge list"),
        ("/no/such/graph.txt", "cannot be read: No such file or directory"),
        (".", "is not allowed: it must be a regular file"),
    ],
)
def test_dag_lattice_paths_that_are_not_graph_files(tmp_path: Path, path: str, message: str) -> None:
    pytest.importorskip("granular_crack_geometry")
    if not os.path.exists(path) and path.startswith("/etc"):
        pytest.skip(f"{path} is not on this system")
    scene = scene_file(tmp_path, f'lattice = "dag"\n\n[lattice_params]\npath = "{path}"\n')
    res = CliRunner().invoke(main, ["scene", "check", str(scene)])
    assert res.exit_code == 1
    assert res.output.strip().startswith(f"{scene}:7: lattice_params path={path!r} {message}"), res.output


def test_a_graph_file_larger_than_allowed_is_refused_unread(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lattices = pytest.importorskip("granular_crack_geometry.lattices")
    monkeypatch.setattr(lattices, "MAX_GRAPH_FILE", 100)
    graph = tmp_path / "g.txt"
    graph.write_text("a b\n" * 50)
    with pytest.raises(ValueError, match=r"the file has 200 bytes, more than the 100 a graph file may have"):
        lattices.DagLattice(path=str(graph)).graph()


def readonly_folder(tmp_path: Path) -> Path:
    """A folder nobody can write: a read-only tmpfs for root (who ignores modes), else mode 555."""
    folder = tmp_path / "ro"
    folder.mkdir()
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return folder
    try:
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(folder)],
            check=True,
            capture_output=True,
        )
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("no way to make a read-only folder here (root, and mount is not permitted)")
    return folder


def release(folder: Path) -> None:
    if os.geteuid() == 0:
        subprocess.run(["umount", str(folder)], check=False)
    else:
        folder.chmod(0o755)


def test_plot_into_a_missing_or_read_only_folder(tmp_path: Path) -> None:
    run = gc.save(gc.simulate(SMALL), tmp_path / "r.h5")
    res = CliRunner().invoke(main, ["plot", str(run), "--out", str(tmp_path / "nodir" / "x.png")])
    assert res.exit_code == 2 and "the folder" in res.output and "does not exist" in res.output
    folder = readonly_folder(tmp_path)
    try:
        res = CliRunner().invoke(main, ["plot", str(run), "--out", str(folder / "x.png")])
        assert res.exit_code == 2 and "is not writable" in res.output
        path = sweep_file(tmp_path, "alpha = 0.5\n")
        res = CliRunner().invoke(main, ["sweep", str(path), "--out", str(folder / "sw"), "--workers", "1"])
        assert res.exit_code == 1 and "cannot create the sweep's folder" in res.output
    finally:
        release(folder)


def test_an_output_over_the_input_is_refused_before_the_work(tmp_path: Path) -> None:
    """Before, ``run s.toml --out s.toml`` replaced the scene file with the run's HDF5, and ``plot
    r.h5 --out r.h5`` the run file with the PNG."""
    scene_file = tmp_path / "s.toml"
    scene_file.write_text("width = 8\nheight = 8\nalpha = 0.9\nbeta = 0.25\nmax_avalanches = 5\n")
    text = scene_file.read_text()
    os.symlink(scene_file, tmp_path / "link.toml")
    for out in (scene_file, tmp_path / "link.toml", tmp_path / "." / "s.toml"):
        res = CliRunner().invoke(main, ["run", str(scene_file), "--quiet", "--out", str(out)])
        assert res.exit_code == 2 and "is the input file" in res.output, res.output
    assert scene_file.read_text() == text
    run = gc.save(gc.simulate(SMALL), tmp_path / "r.h5")
    before = run.read_bytes()
    for command in ("plot", "animate"):
        res = CliRunner().invoke(main, [command, str(run), "--out", str(run)])
        assert res.exit_code == 2 and "is the input file" in res.output, res.output
    assert run.read_bytes() == before
    # A run file named as the default output: refused without naming a flag the user did not give.
    png = Path(os.replace(run, tmp_path / "r.png") or tmp_path / "r.png")
    res = CliRunner().invoke(main, ["plot", str(png)])
    assert res.exit_code == 2 and "the default output, RUN_FILE with .png, is the run file" in res.output
    assert png.read_bytes() == before


def test_an_output_over_a_file_the_scene_reads_is_refused(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A dag lattice's graph file (lattice_params.path) was replaced by the run's HDF5."""
    pytest.importorskip("granular_crack_geometry")
    monkeypatch.chdir(tmp_path)
    Path("g.txt").write_text("a b\na c\nb d\nc d\n")
    graph = Path("g.txt").read_text()
    Path("s.toml").write_text(
        'width = 8\nheight = 8\nalpha = 0.9\nbeta = 0.25\nmax_avalanches = 3\nlattice = "dag"\n'
        '[lattice_params]\npath = "g.txt"\n'
    )
    res = CliRunner().invoke(main, ["run", "s.toml", "--quiet", "--out", "g.txt"])
    assert res.exit_code == 2 and "--out 'g.txt' is the input file 'g.txt'" in res.output, res.output
    assert Path("g.txt").read_text() == graph


# --- run files that lie --------------------------------------------------------------------


@pytest.fixture(scope="module")
def good_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return gc.save(
        gc.simulate(gc.Scene(width=60, height=60, alpha=0.9, beta=0.25, seed=2, max_avalanches=80)),
        tmp_path_factory.mktemp("good") / "good.h5",
    )


def tampered(good: Path, tmp_path: Path, change) -> Path:  # type: ignore[no-untyped-def]
    import shutil

    import h5py

    path = tmp_path / "bad.h5"
    shutil.copy(good, path)
    with h5py.File(path, "r+") as h5:
        change(h5)
    return path


def _replace(name: str, data: object):  # type: ignore[no-untyped-def]
    def change(h5) -> None:  # type: ignore[no-untyped-def]
        del h5[name]
        h5.create_dataset(name, data=data)

    return change


def _attr(name: str, value: object):  # type: ignore[no-untyped-def]
    def change(h5) -> None:  # type: ignore[no-untyped-def]
        h5.attrs[name] = value

    return change


def _crack_time(h5) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.asarray(h5["crack_time"][()])


def _soft_loop(h5) -> None:  # type: ignore[no-untyped-def]
    import h5py

    del h5["avalanches/force"]
    h5["avalanches/force"] = h5py.SoftLink("/avalanches/force")


DAMAGE = {
    "map reshaped to (3600,)": (
        lambda h5: _replace("crack_time", _crack_time(h5).reshape(-1))(h5),
        "shape (3600,)",
    ),
    "map reshaped to (30, 120)": (
        lambda h5: _replace("crack_time", _crack_time(h5).reshape(30, 120))(h5),
        "(30, 120)",
    ),
    "scene says width 30": (
        lambda h5: _attr("scene_toml", h5.attrs["scene_toml"].replace("width = 60", "width = 30"))(h5),
        "over the 1800 grains of the stored scene",
    ),
    # The built-in rule and loading never heal a grain (a user's components may: not damage).
    "cracked fraction falls": (
        lambda h5: _replace("avalanches/cracked_fraction", h5["avalanches/cracked_fraction"][()][::-1])(h5),
        "is not the running total of avalanches/sizes",
    ),
    # Before, these were read as good runs (and a sweep pooled them).
    "every size 1": (
        lambda h5: _replace("avalanches/sizes", np.ones(80, dtype=np.int64))(h5),
        "is not the running total of avalanches/sizes",
    ),
    "the count off by one grain": (
        lambda h5: _replace("avalanches/cracked_fraction", h5["avalanches/cracked_fraction"][()] + 1 / 3600)(
            h5
        ),
        "is not the running total of avalanches/sizes",
    ),
    "a crack dated to another avalanche": (
        lambda h5: _replace("crack_time", np.where(_crack_time(h5) == 5, 6, _crack_time(h5)))(h5),
        "the crack map does not match the avalanche sizes",
    ),
    "negative crack times": (lambda h5: _replace("crack_time", -_crack_time(h5))(h5), "crack_time"),
    "NaN force": (lambda h5: _replace("avalanches/force", np.full(80, np.nan))(h5), "avalanches/force"),
    "2-D force": (
        lambda h5: _replace("avalanches/force", np.ones((80, 2)))(h5),
        "avalanches/force has the shape",
    ),
    "unknown stop reason": (_attr("stop_reason", "launched-rockets"), "stop_reason='launched-rockets'"),
    "format_version 1.9": (_attr("format_version", 1.9), "format_version=1.9 is not an integer"),
    "format_version -5": (_attr("format_version", -5), "format_version=-5 is outside"),
    "a string for a number": (_attr("n_avalanches", "eighty"), "n_avalanches='eighty' is not an integer"),
    "a number for a string": (_attr("backend", 7), "expected a string attribute"),
    "soft-link loop": (_soft_loop, "damaged run file"),
    "seed differs from the scene's": (_attr("seed", 3), "seed=3 but the stored scene has seed=2"),
    "a group for a dataset": (
        lambda h5: (h5.__delitem__("crack_time"), h5.create_group("crack_time")),
        "not a dataset",
    ),
}


@pytest.mark.parametrize("kind", list(DAMAGE))
def test_a_run_file_that_contradicts_itself_is_refused_naming_it(
    good_run: Path, tmp_path: Path, kind: str
) -> None:
    change, words = DAMAGE[kind]
    bad = tampered(good_run, tmp_path, change)
    with pytest.raises(ValueError) as info:
        gc.load(bad)
    message = str(info.value)
    assert message.startswith(str(bad)) and "\n" not in message and words in message, message
    res = CliRunner().invoke(main, ["plot", str(bad), "--out", str(tmp_path / "x.png")])
    assert res.exit_code == 2 and str(bad) in res.output and not (tmp_path / "x.png").exists()


def test_a_small_file_claiming_a_huge_map_is_refused_before_it_is_read(
    good_run: Path, tmp_path: Path
) -> None:
    import time

    def huge(h5) -> None:  # type: ignore[no-untyped-def]
        h5.attrs["scene_toml"] = h5.attrs["scene_toml"].replace("width = 60", "width = 20000")
        h5.attrs["scene_toml"] = h5.attrs["scene_toml"].replace("height = 60", "height = 20000")
        del h5["crack_time"]
        h5.create_dataset(
            "crack_time", shape=(20000, 20000), dtype=np.int64, compression="gzip", chunks=(1000, 1000)
        )

    bad = tampered(good_run, tmp_path, huge)
    assert bad.stat().st_size < 1_000_000
    start = time.perf_counter()
    with pytest.raises(ValueError, match="over the 400000000 grains of the stored scene"):
        gc.load(bad)
    # Refused before the map is read (reading its 3.2 GB took 14 s).
    assert time.perf_counter() - start < 5


def test_a_map_shaped_as_the_scene_but_huge_is_refused_unread(good_run: Path, tmp_path: Path) -> None:
    def huge(h5) -> None:  # type: ignore[no-untyped-def]
        del h5["crack_time"]
        h5.create_dataset(
            "crack_time", shape=(20000, 20000), dtype=np.int64, compression="gzip", chunks=(1000, 1000)
        )

    bad = tampered(good_run, tmp_path, huge)
    with pytest.raises(ValueError, match=r"crack_time has the shape \(20000, 20000\), expected \(60, 60\)"):
        gc.load(bad)


def test_a_newer_format_names_both_versions(good_run: Path, tmp_path: Path) -> None:
    bad = tampered(good_run, tmp_path, _attr("format_version", 7))
    with pytest.raises(ValueError, match=r"format_version=7 is newer than this package reads \(<= 1\)"):
        gc.load(bad)


# --- checkpoints that lie --------------------------------------------------------------------

CKPT_SCENE = gc.Scene(width=30, height=20, alpha=0.8, beta=0.3, seed=4, max_avalanches=70)


@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from granular_crack.engine.checkpoint import Checkpointed

    run = Checkpointed(CKPT_SCENE)
    run.advance(30)
    return run.save(tmp_path_factory.mktemp("ckpt") / "x.h5.ckpt")


CKPT_DAMAGE = {
    "scalar f": (_replace("state/f", 1.0), "state/f has the shape ()"),
    "length-1 f": (_replace("state/f", np.ones(1)), "state/f has the shape (1,)"),
    "NaN f": (lambda h5: _replace("state/f", np.full(h5["state/f"].shape, np.nan))(h5), "not finite"),
    # Fewer cracked grains than the avalanches cracked: refused for the package's own rule and
    # loading, which never heal a grain (a user's rule may: the checksum then catches this file).
    "all-false cracked": (
        lambda h5: _replace("state/cracked", np.zeros(h5["state/cracked"].shape, dtype=bool))(h5),
        "state/cracked marks 0 grains",
    ),
    "empty variates": (_replace("state/variates", np.zeros(0)), "do not match its checksum"),
    "tampered stop_reason": (_attr("stop_reason", "all_cracked"), "do not match its checksum"),
    "unknown stop_reason": (_attr("stop_reason", "launched-rockets"), "stop_reason='launched-rockets'"),
    "bad random state": (
        lambda h5: (_attr("rng_state", '{"bit_generator": "MT19937"}')(h5), _attr("checksum", "x")(h5)),
        "do not match its checksum",
    ),
    "avalanches beyond the run": (_attr("avalanches", 10**9), "avalanches=1000000000 is not an integer in"),
}


def _version_1(change):  # type: ignore[no-untyped-def]
    """``change``, in a checkpoint claiming format version 1 (no checksum, still resumed)."""
    return lambda h5: (_attr("format_version", 1)(h5), change(h5))


def _entry(key: str, index: int, value: object):  # type: ignore[no-untyped-def]
    return lambda h5: h5[key].__setitem__(index, value)


# Without a checksum (version 1), the ranges every run keeps are checked: before, each of these
# resumed and ran on, or wrote a run file that io.load refused after the checkpoint was removed.
CKPT_DAMAGE.update(
    {
        "v1 NaN threshold": (_version_1(_entry("state/thresholds", 3, np.nan)), "state/thresholds holds"),
        "v1 negative threshold": (_version_1(_entry("state/thresholds", 3, -5.0)), "state/thresholds"),
        "v1 NaN share": (_version_1(_entry("state/share", 3, np.nan)), "state/share holds values"),
        "v1 NaN elapsed": (_version_1(_attr("elapsed", np.nan)), "elapsed=nan is not a finite number"),
        "v1 negative force": (_version_1(_entry("trace/force", 5, -1.0)), "avalanches/force holds"),
        "v1 size 0": (_version_1(_entry("trace/sizes", 5, 0)), "avalanches/sizes and avalanches/sweeps"),
        # The counts a run file's are checked by (io.check_counts): the same rules, one function.
        "v1 a size one more": (
            _version_1(lambda h5: _entry("trace/sizes", 5, int(h5["trace/sizes"][5]) + 1)(h5)),
            "is not the running total of avalanches/sizes",
        ),
        "v1 crack time ahead": (_version_1(_entry("state/crack_time", 0, 99)), "crack_time holds avalanches"),
        "v1 grain healed": (
            _version_1(
                lambda h5: _entry("state/cracked", int(np.flatnonzero(h5["state/cracked"][()])[0]), False)(h5)
            ),
            "state/cracked marks",
        ),
    }
)


@pytest.mark.parametrize("kind", list(CKPT_DAMAGE))
def test_a_damaged_checkpoint_never_resumes_into_another_run(
    good_checkpoint: Path, tmp_path: Path, kind: str
) -> None:
    from granular_crack.engine.checkpoint import Checkpointed, CheckpointError

    change, words = CKPT_DAMAGE[kind]
    bad = tampered(good_checkpoint, tmp_path, change)
    with pytest.raises(CheckpointError) as info:
        Checkpointed.restore(bad, CKPT_SCENE)
    message = str(info.value)
    assert message.startswith(f"{bad}: damaged checkpoint") and words in message, message


def test_a_random_state_error_names_the_file(good_checkpoint: Path, tmp_path: Path) -> None:
    from granular_crack.engine.checkpoint import Checkpointed, CheckpointError, _checksum, _read_checked

    def change(h5) -> None:  # type: ignore[no-untyped-def]
        h5.attrs["rng_state"] = '{"bit_generator": "MT19937"}'
        stored = _read_checked(h5, Checkpointed(CKPT_SCENE))
        del stored["checksum"]
        h5.attrs["checksum"] = _checksum(stored)  # a consistent file whose random state is wrong

    bad = tampered(good_checkpoint, tmp_path, change)
    with pytest.raises(
        CheckpointError, match=rf"{bad}: damaged checkpoint: its random state is not one of PCG64"
    ):
        Checkpointed.restore(bad, CKPT_SCENE)


def test_a_good_checkpoint_resumes_bit_for_bit(good_checkpoint: Path) -> None:
    from granular_crack.engine.checkpoint import Checkpointed

    run = Checkpointed.restore(good_checkpoint, CKPT_SCENE)
    while not run.done:
        run.advance(100)
    direct = gc.simulate(CKPT_SCENE)
    assert np.array_equal(run.result().crack_time, direct.crack_time)
    assert np.array_equal(run.result().force, direct.force)


def test_a_newer_checkpoint_is_not_blamed_on_a_scene_key(good_checkpoint: Path, tmp_path: Path) -> None:
    import shutil

    from granular_crack.scenefile import write_scene

    scene_path = tmp_path / "s.toml"
    write_scene(CKPT_SCENE, scene_path)
    out = tmp_path / "x.h5"
    shutil.copy(good_checkpoint, f"{out}.ckpt")
    tampered_path = tampered(Path(f"{out}.ckpt"), tmp_path, _attr("format_version", 99))
    shutil.move(tampered_path, f"{out}.ckpt")
    res = CliRunner().invoke(
        main, ["run", str(scene_path), "--out", str(out), "--checkpoint-every", "10", "--quiet"]
    )
    assert res.exit_code == 2
    assert f"Error: {out}.ckpt: checkpoint format_version=99 is newer" in res.output, res.output
    assert "s.toml:" not in res.output


# --- sweeps: files trusted by name, processes that die, ports that are not schedulers -------

SWEEP = """[scene]
width = 24
height = 24
alpha = 0.8
max_avalanches = 100

[grid]
beta = [0.25, 1.0]

[seeds]
count = 2
"""


def make_sweep(folder: Path, text: str = SWEEP):  # type: ignore[no-untyped-def]
    from granular_crack.sweep import Sweep

    return Sweep.from_toml(text, directory=folder)


def test_a_truncated_run_file_is_redone_and_kept_aside(tmp_path: Path) -> None:
    from granular_crack.sweep import execute

    sweep = make_sweep(tmp_path / "o")
    first = execute(sweep, workers=1, pooled=False)
    victim = sweep.runs()[1].path
    good = victim.read_bytes()
    victim.write_bytes(good[: len(good) // 3])
    (tmp_path / "s.toml").write_text(SWEEP + '\n[output]\ndirectory = "o"\n')
    dry = CliRunner().invoke(main, ["sweep", str(tmp_path / "s.toml"), "--dry-run"])
    assert dry.exit_code == 0 and "4 runs (3 already done)" in dry.output
    assert f"{victim.stem}" in dry.output and "to run again (damaged run file" in dry.output
    res = CliRunner().invoke(main, ["sweep", str(tmp_path / "s.toml"), "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert "ran 1, skipped 3" in res.output and f"redone {victim.name}: damaged run file" in res.output
    aside = list(victim.parent.glob(f"{victim.name}.damaged-*"))
    assert len(aside) == 1 and aside[0].read_bytes() == good[: len(good) // 3]
    assert victim.read_bytes() != aside[0].read_bytes()
    assert gc.load(victim).n_avalanches == first[1]["avalanches"]


def test_a_run_file_that_contradicts_itself_is_redone_saying_so_once(tmp_path: Path) -> None:
    """Before: "damaged run file: damaged run file: seed=999 ..."."""
    import h5py

    from granular_crack.scenefile import scene_to_toml
    from granular_crack.sweep import execute, existing_run

    sweep = make_sweep(tmp_path / "o")
    execute(sweep, workers=1, pooled=False)
    run = sweep.runs()[1]
    with h5py.File(run.path, "a") as h5:
        h5.attrs["seed"] = 999
    result, why = existing_run(run.path, scene_to_toml(run.scene))
    assert result is None and why.startswith("damaged run file: seed=999 but the stored scene has"), why


def test_another_runs_file_copied_over_an_id_is_not_taken_for_it(tmp_path: Path) -> None:
    import shutil

    from granular_crack.sweep import execute, read_summary

    sweep = make_sweep(tmp_path)
    execute(sweep, workers=1, pooled=False)
    a, b = sweep.runs()[0], sweep.runs()[3]  # beta 0.25 and beta 1.0
    shutil.copy(b.path, a.path)
    rows = execute(sweep, workers=1, pooled=False)
    assert [r["skipped"] for r in rows] == [False, True, True, True]
    assert "another scene" in rows[0]["redone"]
    assert gc.load(a.path).scene == a.scene
    summary = read_summary(tmp_path / "summary.csv")
    assert [float(r["beta"]) for r in summary] == [0.25, 0.25, 1.0, 1.0]
    assert summary[0]["F_av"] != summary[3]["F_av"]


def test_a_run_that_cannot_be_written_keeps_the_others(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    import granular_crack.io as gio
    from granular_crack.sweep import SweepError, execute, read_summary

    sweep = make_sweep(tmp_path)
    unlucky = sweep.runs()[2].path
    real_save = gio.save

    def save(result, path, **kw):  # type: ignore[no-untyped-def]
        if Path(path) == unlucky:
            raise OSError(errno.ENOSPC, f"cannot write {path}: No space left on device")
        return real_save(result, path, **kw)

    monkeypatch.setattr(gio, "save", save)
    with pytest.raises(
        SweepError, match=r"1 of 4 runs could not be written \(.*No space left on device\); the other 3"
    ):
        execute(sweep, workers=1, pooled=False)
    assert len(read_summary(tmp_path / "summary.csv")) == 3
    assert not unlucky.exists() and leftovers(unlucky.parent) == []
    monkeypatch.setattr(gio, "save", real_save)
    rows = execute(sweep, workers=1, pooled=False)
    assert [r["skipped"] for r in rows] == [True, True, False, True]


def test_two_sweeps_into_one_folder_compute_each_run_once(tmp_path: Path) -> None:
    script = textwrap.dedent(
        f"""
        import sys
        import granular_crack.engine as engine
        from granular_crack.sweep import Sweep, execute, scene_id
        real = engine.simulate
        def simulate(scene, *args, **kwargs):
            with open({str(tmp_path / "computed.log")!r}, "a") as log:
                log.write(scene_id(scene) + "\\n")
            return real(scene, *args, **kwargs)
        engine.simulate = simulate
        text = {SWEEP.replace("count = 2", "count = 3")!r}
        sweep = Sweep.from_toml(text, directory=__import__("pathlib").Path({str(tmp_path / "o")!r}))
        rows = execute(sweep, workers=1, pooled=False)
        print(len(rows))
        """
    )
    procs = [
        subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True) for _ in range(2)
    ]
    outs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0] and [o.strip() for o in outs] == ["6", "6"]
    computed = (tmp_path / "computed.log").read_text().split()
    assert len(computed) == 6 and len(set(computed)) == 6  # each run once, by one of the two


def test_paths_sent_to_workers_are_absolute(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from granular_crack.sweep import execute

    monkeypatch.chdir(tmp_path)
    rows = execute(make_sweep(Path("rel")), workers=1, pooled=False)
    assert all(Path(r["file"]).is_absolute() and Path(r["file"]).is_relative_to(tmp_path) for r in rows)


def test_a_port_that_is_not_a_dask_scheduler_times_out(tmp_path: Path) -> None:
    import http.server
    import threading
    import time

    pytest.importorskip("distributed")
    from granular_crack.sweep import SweepError, execute

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        address = f"tcp://127.0.0.1:{server.server_address[1]}"
        start = time.perf_counter()
        with pytest.raises(
            SweepError, match=rf"scheduler='{address}' did not answer as a Dask scheduler within 1 s"
        ):
            execute(make_sweep(tmp_path / "o"), scheduler=address, timeout=1.0)
        assert time.perf_counter() - start < 10  # it hung forever
    finally:
        server.shutdown()
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("address", ["ucx://127.0.0.1:8786", "http://127.0.0.1:8787"])
def test_scheduler_addresses_of_other_protocols_are_refused(tmp_path: Path, address: str) -> None:
    pytest.importorskip("distributed")
    from granular_crack.sweep import SweepError, execute

    with pytest.raises(SweepError, match=r"is not allowed: the address must start with tcp://"):
        execute(make_sweep(tmp_path / "o"), scheduler=address)
    assert not (tmp_path / "o").exists()


def _marked(marker: str) -> list[int]:
    """Processes whose environment holds ``marker`` (Linux /proc)."""
    found = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                if marker.encode() in (proc / "environ").read_bytes():
                    found.append(int(proc.name))
            except OSError:
                continue
    return found


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs Linux /proc")
def test_killing_the_sweep_leaves_no_workers_behind(tmp_path: Path) -> None:
    import secrets
    import signal
    import time

    marker = f"GC_FAULT_TEST={secrets.token_hex(8)}"
    path = tmp_path / "s.toml"
    path.write_text(
        SWEEP.replace("width = 24", "width = 200")
        .replace("height = 24", "height = 200")
        .replace("max_avalanches = 100", "max_avalanches = 100000")
        .replace("count = 2", "count = 4")
    )
    env = {**os.environ, marker.split("=")[0]: marker.split("=")[1]}
    proc = subprocess.Popen(
        [*CLI, "sweep", str(path), "--workers", "2", "--quiet"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    claims = tmp_path / "sweep-out" / "runs" / ".claims"
    deadline = time.monotonic() + 120
    while len(list(claims.glob("*"))) < 2 and time.monotonic() < deadline:  # both workers are in a run
        time.sleep(0.2)
    assert len(_marked(marker)) >= 3  # the parent, its workers, the resource tracker
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 20  # without the fix they stayed for more than 60 s
    while _marked(marker) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = _marked(marker)
    for pid in left:  # do not leave them to the next test if the check fails
        with __import__("contextlib").suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    assert left == []


# --- Dask: a scheduler that dies, a worker that dies, addresses that go nowhere ----------

DASK_SWEEP = """[scene]
width = 100
height = 100
alpha = 0.8
max_avalanches = 2500

[grid]
beta = [0.25, 1.0]

[seeds]
count = 4
"""


@contextlib.contextmanager
def dask_cluster(folder: Path, workers: int):  # type: ignore[no-untyped-def]
    """A scheduler and ``workers`` single-threaded worker processes, each its own process group.

    Yields ``(address, scheduler, worker_processes)``; everything is killed on the way out.
    """
    import time

    distributed = pytest.importorskip("distributed")
    del distributed
    file = folder / "scheduler.json"
    common = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--scheduler-file", str(file)], **common,
    )  # fmt: skip
    procs = [scheduler]
    try:
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        for _ in range(workers):  # no nanny: a killed worker stays dead
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                 "--no-nanny", "--no-dashboard"], **common,
            ))  # fmt: skip
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(workers, timeout=60)
        yield address, scheduler, procs[1:]
    finally:
        for proc in procs:
            with contextlib.suppress(OSError):
                os.killpg(proc.pid, 9)
            proc.wait()


def _run_files(folder: Path, at_least: int, proc: subprocess.Popen, limit: float = 180) -> None:  # type: ignore[type-arg]
    import time

    deadline = time.monotonic() + limit
    while len(list(folder.glob("runs/*.h5"))) < at_least and proc.poll() is None:
        assert time.monotonic() < deadline, "the sweep wrote no run file"
        time.sleep(0.1)


@pytest.mark.slow
def test_a_scheduler_killed_mid_sweep_is_one_line_and_keeps_the_runs_done(tmp_path: Path) -> None:
    (tmp_path / "s.toml").write_text(DASK_SWEEP + '\n[output]\ndirectory = "o"\n')
    with dask_cluster(tmp_path, workers=2) as (address, scheduler, _):
        sweep = subprocess.Popen(
            [*CLI, "sweep", str(tmp_path / "s.toml"), "--scheduler", address, "--timeout", "5", "--quiet"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        _run_files(tmp_path / "o", 1, sweep)
        os.killpg(scheduler.pid, 9)
        _out, err = sweep.communicate(timeout=120)
    assert sweep.returncode == 1, err
    assert "Traceback" not in err and "__del__" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "the connection to the scheduler was lost" in lines[0], err
    done = sorted((tmp_path / "o" / "runs").glob("*.h5"))
    assert f"{len(done)} of 8 runs are done and kept" in lines[0]
    assert 1 <= len(done) < 8
    for path in done:  # each kept file is a whole run
        assert gc.load(path).stop_reason == "max_avalanches"
    assert leftovers(tmp_path / "o" / "runs") == []


@pytest.mark.slow
def test_a_dask_worker_killed_mid_sweep_costs_nothing(tmp_path: Path) -> None:
    (tmp_path / "s.toml").write_text(DASK_SWEEP + '\n[output]\ndirectory = "o"\n')
    with dask_cluster(tmp_path, workers=2) as (address, _, workers):
        sweep = subprocess.Popen(
            [*CLI, "sweep", str(tmp_path / "s.toml"), "--scheduler", address, "--quiet"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        _run_files(tmp_path / "o", 1, sweep)
        os.killpg(workers[0].pid, 9)  # mid-run: Dask gives its task to the other worker
        out, err = sweep.communicate(timeout=300)
    assert sweep.returncode == 0, err
    assert "ran 8, skipped 0" in out, out  # was "ran 7, skipped 5"-like counts for fresh runs
    from granular_crack.sweep import read_summary

    rows = read_summary(tmp_path / "o" / "summary.csv")
    assert len(rows) == 8 and all(r["skipped"] == "False" for r in rows)
    assert all(gc.load(p).n_avalanches == 2500 for p in (tmp_path / "o" / "runs").glob("*.h5"))


@pytest.mark.parametrize("kind", ["closed port", "http server"])
def test_a_bad_scheduler_address_is_one_line_on_stderr(tmp_path: Path, kind: str) -> None:
    import http.server
    import threading

    pytest.importorskip("distributed")
    (tmp_path / "s.toml").write_text(SWEEP)
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    address = "tcp://127.0.0.1:9" if kind == "closed port" else f"tcp://127.0.0.1:{server.server_address[1]}"
    try:
        proc = subprocess.run(
            [*CLI, "sweep", str(tmp_path / "s.toml"), "--scheduler", address, "--timeout", "1"],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    finally:
        server.shutdown()
    assert proc.returncode == 1
    # Nothing from Dask's own logging or from Client.__del__ at exit: the one line says it.
    assert proc.stderr.strip().count("\n") == 0 and address in proc.stderr, proc.stderr
    assert not (tmp_path / "sweep-out").exists()


def test_a_full_disk_in_a_pool_worker_keeps_the_other_runs(tmp_path: Path, warm_kernels: None) -> None:
    # Under a 40 kB file-size limit the file of 20 avalanches fits (26 kB), that of 3000 (82 kB) does not.
    text = SWEEP.replace("[grid]\nbeta = [0.25, 1.0]", "[grid]\nmax_avalanches = [20, 3000]")
    text = text.replace("width = 24\nheight = 24\n", "width = 80\nheight = 80\nbeta = 0.25\n")
    text = text.replace("max_avalanches = 100\n", "").replace("count = 2", "count = 1")
    (tmp_path / "s.toml").write_text(text + '\n[output]\ndirectory = "o"\n')
    args = [*CLI, "sweep", str(tmp_path / "s.toml"), "--workers", "2", "--quiet"]
    proc = subprocess.run(
        args, capture_output=True, text=True, timeout=300, preexec_fn=file_size_limit(40000)
    )
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "1 of 2 runs could not be written" in lines[0], proc.stderr
    assert "File too large" in lines[0] and "the other 1 are kept and in summary.csv" in lines[0]
    runs = tmp_path / "o" / "runs"
    kept = sorted(runs.glob("*.h5"))
    assert [gc.load(p).n_avalanches for p in kept] == [20] and leftovers(runs) == []
    from granular_crack.sweep import read_summary

    assert [r["max_avalanches"] for r in read_summary(tmp_path / "o" / "summary.csv")] == ["20"]


# --- extremes: the accepted range, at its ends ----------------------------------------------------

EXTREME = {"width": 30, "height": 30, "alpha": 0.9, "beta": 0.25, "seed": 2}


@pytest.fixture(scope="module")
def unit_threshold_runs() -> dict[str, gc.Result]:
    return {b: gc.simulate(gc.Scene(**EXTREME, backend=b)) for b in ("numba", "reference")}


@pytest.mark.parametrize("backend", ["numba", "reference"])
@pytest.mark.parametrize("threshold", [1e-300, 2.0**-996, 1e-150, 1e150, 2.0**996, 1e300])
def test_thresholds_across_the_accepted_range_give_the_run_at_threshold_1_scaled(
    unit_threshold_runs: dict[str, gc.Result], backend: str, threshold: float
) -> None:
    """docs/model.md: the rule compares stress with w_thr, so the run scales with it."""
    unit = unit_threshold_runs[backend]
    run = gc.simulate(gc.Scene(**EXTREME, threshold=threshold, backend=backend))
    assert run.stop_reason == unit.stop_reason == "all_cracked"
    assert np.array_equal(run.crack_time, unit.crack_time) and np.array_equal(run.sizes, unit.sizes)
    np.testing.assert_allclose(run.force / threshold, unit.force, rtol=1e-14)
    np.testing.assert_allclose(run.force_after / threshold, unit.force_after, rtol=1e-14)


@pytest.mark.parametrize("threshold", [5e-324, 1e-310, 9e-301, 1.1e300, 1e307, 1e308])
def test_thresholds_outside_the_range_are_refused_naming_it(threshold: float) -> None:
    with pytest.raises(ValueError, match=r"threshold must be a finite number in \[1e-300, 1e\+300\]"):
        gc.Scene(**EXTREME, threshold=threshold)


_KERNEL_MODULE = """
from numba import njit


@njit(cache=True)
def inner(x):
    return 2 * x


@njit(cache=True)
def outer(x):
    return inner(x) + 1
"""

_COMPILE_ON_A_FULL_DISK = """
import sys, warnings
sys.path.insert(0, sys.argv[1])
import kernel_module
if sys.argv[2] == "tolerant":
    from granular_crack._kernels.compilation import tolerate_cache_failures
    tolerate_cache_failures(vars(kernel_module))
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    print(kernel_module.outer(20))
for w in caught:
    print(f"{w.category.__name__}: {w.message}")
"""


@pytest.mark.parametrize("mode", ["tolerant", "plain"])
def test_a_first_compilation_on_a_full_disk_runs_and_warns(tmp_path: Path, mode: str) -> None:
    """numba writes its cache inside the compilation: a write that fails (here ``ulimit -f``, EFBIG)
    must not fail the run, only leave the next process to compile again. The plain function shows
    what numba alone does, so the test can fail."""
    (tmp_path / "kernel_module.py").write_text(_KERNEL_MODULE)
    proc = subprocess.run(
        [sys.executable, "-c", _COMPILE_ON_A_FULL_DISK, str(tmp_path), mode],
        capture_output=True, text=True, timeout=300, preexec_fn=file_size_limit(512),
        env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")},
    )  # fmt: skip
    if mode == "plain":
        assert proc.returncode != 0 and "File too large" in proc.stderr, proc.stderr
        return
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == "41"
    warned = [line for line in lines[1:] if line.startswith("CacheWriteWarning")]
    assert len(warned) == 1, lines  # once per process, though two kernels failed to save
    assert "File too large" in warned[0] and str(tmp_path / "cache") in warned[0]
    # No damaged entry left behind: nothing in the cache folder but what fits the limit.
    leftovers = [p for p in (tmp_path / "cache").rglob("*") if p.is_file() and ".tmp." in p.name]
    assert leftovers == []


def test_the_summary_does_not_claim_a_cache_that_was_not_written(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from granular_crack import cli
    from granular_crack._kernels import compilation

    clock = compilation.KernelTime(seconds=3.0, compiled=["run"])
    assert "cached for later runs" in cli._kernel_note(clock)
    monkeypatch.setattr(compilation, "_warned", ["run"])
    assert "not cached" in cli._kernel_note(clock)


def test_a_checkpoint_does_not_resume_onto_a_changed_graph_file(tmp_path: Path) -> None:
    """The scene names only the file: restore compared the scene text and resumed onto other edges."""
    pytest.importorskip("granular_crack_geometry")
    import networkx as nx

    from granular_crack.engine.checkpoint import Checkpointed, CheckpointError

    def layered(shift: int) -> nx.DiGraph:
        g = nx.DiGraph()
        for level in range(5):
            for k in range(12):
                g.add_node(f"{level}_{k}")
                if level:
                    g.add_edge(f"{level - 1}_{k}", f"{level}_{k}")
                    g.add_edge(f"{level - 1}_{(k + shift) % 12}", f"{level}_{k}")
        return g

    graph = tmp_path / "pile.graphml"
    nx.write_graphml(layered(1), graph)
    scene = gc.Scene(width=3, height=1, alpha=0.8, beta=0.4, seed=2, max_avalanches=40, lattice="dag",
                     lattice_params={"path": str(graph)})  # fmt: skip
    run = Checkpointed(scene)
    run.advance(2)
    saved = run.save(tmp_path / "c.h5")
    assert Checkpointed.restore(saved, scene).t == 2  # the same file: it resumes
    nx.write_graphml(layered(7), graph)  # same nodes, other edges
    with pytest.raises(CheckpointError, match=r"c.h5: the checkpoint was written on another lattice"):
        Checkpointed.restore(saved, scene)


def test_ctrl_c_stops_a_sweep_of_two_workers_at_once(tmp_path: Path) -> None:
    """A terminal's Ctrl-C (SIGINT to the process group). Before, the pool's exit waited for every
    queued run: 4 -> 38 of 40 run files in the 9.9 s after Ctrl-C, and workers took their own
    interrupt for a failed run and went on."""
    import signal
    import time

    (tmp_path / "s.toml").write_text(
        '[scene]\nwidth = 30\nheight = 30\nalpha = 0.9\nmax_avalanches = 300\nbackend = "reference"\n'
        '[grid]\nbeta = [0.25, 0.5]\n[seeds]\ncount = 30\n[output]\ndirectory = "o"\n'
    )
    command = [*CLI, "sweep", str(tmp_path / "s.toml"), "--workers", "2", "--quiet"]
    sweep = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True, cwd=tmp_path)  # fmt: skip
    _run_files(tmp_path / "o", 2, sweep)
    os.killpg(sweep.pid, signal.SIGINT)
    interrupted = time.monotonic()
    at_interrupt = len(list((tmp_path / "o").glob("runs/*.h5")))
    sweep.communicate(timeout=120)
    assert time.monotonic() - interrupted < 15 and sweep.returncode != 0
    kept = len(list((tmp_path / "o").glob("runs/*.h5")))
    # At most the runs in flight and the few already handed to the workers finish after it.
    assert kept <= at_interrupt + 6, (at_interrupt, kept)
    assert not (tmp_path / "o" / "summary.csv").exists()
    # Started again, it runs the rest and keeps what was done (a write cut off is a temporary,
    # which it removes).
    done = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"skipped {kept}" in done.stdout + done.stderr
    assert leftovers(tmp_path / "o" / "runs") == []
