"""``granular-crack animate`` and the frames it draws: the crack map growing, F(t) beside it."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import granular_crack as gc
from granular_crack.cli import main
from granular_crack.figures import animation_times, ffmpeg_settings, growth_image

PIL = pytest.importorskip("PIL.Image")
FAST = ["--frames", "4", "--dpi", "30", "--quiet"]


@pytest.fixture(scope="module")
def run_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("anim") / "run.h5"
    gc.save(gc.simulate(gc.Scene(width=12, height=8, alpha=0.9, beta=0.25, seed=2, max_avalanches=30)), path)
    return path


def plain_growth(crack_time: np.ndarray, t: int) -> np.ndarray:
    """Pixel by pixel: grain (i, k) covers pixels 2k and 2k+1 of row i, shifted right by one on odd rows."""
    h, w = crack_time.shape
    out = np.full((h, 2 * w), np.nan)
    for i in range(h):
        for k in range(w):
            if 0 < crack_time[i, k] <= t:
                for x in (2 * k, 2 * k + 1):
                    out[i, (x + i % 2) % (2 * w)] = crack_time[i, k]
    return out


@given(
    hnp.arrays(np.int64, st.tuples(st.integers(1, 6), st.integers(3, 7)), elements=st.integers(0, 9)),
    st.integers(0, 10),
)
def test_growth_image_against_a_plain_loop(crack_time: np.ndarray, t: int) -> None:
    np.testing.assert_array_equal(growth_image(crack_time, t), plain_growth(crack_time, t))


def test_animation_times() -> None:
    assert animation_times(5, 60).tolist() == [1, 2, 3, 4, 5]
    times = animation_times(1000, 7)
    assert times.tolist() == sorted(set(times.tolist())) and len(times) == 7
    assert (times[0], times[-1]) == (1, 1000)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="frames"):
            animation_times(10, bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="no avalanches"):
        animation_times(0, 5)


def frames_of(path: Path) -> list[np.ndarray]:
    im = PIL.open(path)
    out = []
    for j in range(im.n_frames):
        im.seek(j)
        out.append(np.asarray(im.convert("RGB")))
    return out


def test_animate_writes_a_growing_gif(run_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "a.gif"
    res = CliRunner().invoke(main, ["animate", str(run_file), "--out", str(out), *FAST])
    assert res.exit_code == 0, res.output
    assert f"wrote {out}" in res.output
    frames = frames_of(out)
    assert len(frames) == 4
    # The crack map is the left half of the frame: its coloured (not white, not grey) pixels grow.
    coloured = [
        int(np.count_nonzero(np.ptp(f[:, : f.shape[1] // 2].astype(int), axis=2) > 60)) for f in frames
    ]
    assert coloured == sorted(coloured) and coloured[0] < coloured[-1], coloured
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]  # no temporary left


def test_default_output_is_beside_the_run(run_file: Path, tmp_path: Path) -> None:
    local = tmp_path / "r.h5"
    local.write_bytes(run_file.read_bytes())
    res = CliRunner().invoke(main, ["animate", str(local), *FAST])
    assert res.exit_code == 0, res.output
    suffix = ".mp4" if ffmpeg_settings() is not None else ".gif"
    assert local.with_suffix(suffix).is_file()


def test_bad_suffix_is_an_error(run_file: Path, tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["animate", str(run_file), "--out", str(tmp_path / "a.png"), *FAST])
    assert res.exit_code == 2
    assert "'.png' is not allowed" in res.output and ".gif" in res.output and ".mp4" in res.output
    assert not list(tmp_path.iterdir())


def test_mp4_without_ffmpeg_says_so(run_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from matplotlib import animation

    monkeypatch.setattr(animation.writers, "is_available", lambda name: name != "ffmpeg")
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # nor the video extra's ffmpeg
    res = CliRunner().invoke(main, ["animate", str(run_file), "--out", str(tmp_path / "a.mp4"), *FAST])
    assert res.exit_code == 2 and "needs ffmpeg" in res.output and "GIF" in res.output
    assert not list(tmp_path.iterdir())


def test_mp4_with_ffmpeg(run_file: Path, tmp_path: Path) -> None:
    # The test extra brings imageio-ffmpeg, so this runs wherever the README's install ran.
    if ffmpeg_settings() is None:
        pytest.skip("neither ffmpeg nor the video extra is installed")
    out = tmp_path / "a.mp4"
    res = CliRunner().invoke(main, ["animate", str(run_file), "--out", str(out), *FAST])
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[4:8] == b"ftyp"


def test_missing_crack_map_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "r.h5"
    scene = gc.Scene(width=8, height=6, alpha=0.9, beta=0.25, max_avalanches=5, crack_map=False)
    gc.save(gc.simulate(scene), path)
    res = CliRunner().invoke(main, ["animate", str(path), "--out", str(tmp_path / "a.gif"), *FAST])
    assert res.exit_code == 2 and "kept no crack map" in res.output
    assert not (tmp_path / "a.gif").exists()


def test_output_folder_errors(run_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    res = CliRunner().invoke(main, ["animate", str(run_file), "--out", str(tmp_path / "no" / "a.gif"), *FAST])
    assert res.exit_code == 2 and "does not exist" in res.output
    readable = os.access
    # Root may write anywhere: pretend the folder is read-only.
    monkeypatch.setattr(os, "access", lambda p, mode, **k: mode != os.W_OK and readable(p, mode, **k))
    res = CliRunner().invoke(main, ["animate", str(run_file), "--out", str(tmp_path / "a.gif"), *FAST])
    assert res.exit_code == 2 and "not writable" in res.output


def test_not_a_run_file(tmp_path: Path) -> None:
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"nope")
    res = CliRunner().invoke(main, ["animate", str(bad), "--out", str(tmp_path / "a.gif"), *FAST])
    assert res.exit_code == 2 and "cannot read the run" in res.output


def test_a_failed_write_leaves_nothing(
    run_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from matplotlib import animation

    def broken(self: object) -> None:
        raise OSError("disk full")

    out = tmp_path / "a.gif"
    out.write_bytes(b"the old file")
    monkeypatch.setattr(animation.PillowWriter, "finish", broken)
    with pytest.raises(OSError, match="disk full"):
        gc_figures_animate(run_file, out)
    assert out.read_bytes() == b"the old file"
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]


def gc_figures_animate(run_file: Path, out: Path) -> None:
    from granular_crack.figures import animate_run

    animate_run(gc.load(run_file), out, frames=3, dpi=20)


def test_animate_reports_progress(run_file: Path, tmp_path: Path) -> None:
    from granular_crack.figures import animate_run

    seen: list[tuple[int, int]] = []
    animate_run(
        gc.load(run_file), tmp_path / "a.gif", frames=3, dpi=20, progress=lambda i, n: seen.append((i, n))
    )
    assert seen == [(0, 3), (1, 3), (2, 3)]


@pytest.mark.parametrize(("option", "value"), [("--fps", "0"), ("--dpi", "5"), ("--frames", "0")])
def test_bad_numbers(run_file: Path, tmp_path: Path, option: str, value: str) -> None:
    res = CliRunner().invoke(
        main, ["animate", str(run_file), "--out", str(tmp_path / "a.gif"), "--quiet", option, value]
    )
    assert res.exit_code == 2 and f"{option[2:]}={value}" in res.output
    assert not list(tmp_path.iterdir())


def test_figures_keep_a_notebooks_inline_backend() -> None:
    import matplotlib

    pytest.importorskip("matplotlib_inline")
    from granular_crack.figures import _plt

    before = matplotlib.get_backend()
    try:
        matplotlib.use("module://matplotlib_inline.backend_inline")
        _plt()
        assert matplotlib.get_backend() == "module://matplotlib_inline.backend_inline"
    finally:
        matplotlib.use(before)


def test_mp4_without_ffmpeg_on_the_path_uses_the_video_extra(
    run_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("imageio_ffmpeg")
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))  # no ffmpeg to find
    out = tmp_path / "a.mp4"
    res = CliRunner().invoke(main, ["animate", str(run_file), "--out", str(out), *FAST])
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[4:8] == b"ftyp"
