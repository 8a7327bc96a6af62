"""`granular-crack plot` and `granular-crack reproduce` at small sizes: files appear, numbers are sane."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import granular_crack as gc
from granular_crack.cli import main
from granular_crack.figures import brick_image
from granular_crack.reproduce import FIGURES, experiments

PNG = b"\x89PNG\r\n\x1a\n"


def test_brick_image_is_the_lattice_geometry() -> None:
    c = np.zeros((2, 3), dtype=np.int64)
    c[0, 0] = 1
    c[1, 2] = 1  # odd row: shifted right by half a grain, wraps around
    img = brick_image(c)
    assert img.shape == (2, 6)
    assert img[0].tolist() == [True, True, False, False, False, False]
    assert img[1].tolist() == [True, False, False, False, False, True]


def test_plot_draws_a_run(tmp_path: Path) -> None:
    r = gc.simulate(gc.Scene(width=40, height=30, alpha=0.9, beta=0.25, seed=1, max_avalanches=150))
    gc.save(r, tmp_path / "run.h5")
    res = CliRunner().invoke(main, ["plot", str(tmp_path / "run.h5")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "run.png").read_bytes().startswith(PNG)


def test_plot_rejects_a_file_that_is_not_a_run(tmp_path: Path) -> None:
    (tmp_path / "x.h5").write_bytes(b"not hdf5")
    res = CliRunner().invoke(main, ["plot", str(tmp_path / "x.h5")])
    assert res.exit_code == 2 and "cannot read the run" in res.output


def test_experiments_are_the_papers_scenes() -> None:
    exps = experiments()
    m = exps["m-9-25"].scene
    assert (m.width, m.height, m.alpha, m.beta, m.max_avalanches) == (500, 500, 0.9, 0.25, 5000)
    assert exps["m-5-5"].scene.max_avalanches == 10000
    f = exps["f-1-25"].scene
    assert (f.width, f.height, f.alpha, f.beta) == (200, 200, 0.1, 0.25)


def test_reproduce_unknown_figure_is_an_error(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["reproduce", "fig-99", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "fig-99" in res.output and "morph-9-25" in res.output


@pytest.mark.parametrize("flag", ["--size-scale", "--time-scale"])
def test_reproduce_rejects_bad_scales(tmp_path: Path, flag: str) -> None:
    res = CliRunner().invoke(main, ["reproduce", flag, "0", "--out", str(tmp_path)])
    assert res.exit_code == 2 and flag in res.output


def test_reproduce_everything_small(tmp_path: Path) -> None:
    """All figures and the document at a tenth of the paper's sizes and times."""
    doc = tmp_path / "reproduction.md"
    args = [
        "reproduce",
        "--out",
        str(tmp_path / "fig"),
        "--runs",
        str(tmp_path / "runs"),
        "--doc",
        str(doc),
        "--size-scale",
        "0.1",
        "--time-scale",
        "0.1",
        "--boot",
        "10",
        "--seeds",
        "2",
        "--quiet",
    ]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    for name in FIGURES:
        assert (tmp_path / "fig" / f"{name}.png").read_bytes().startswith(PNG), name
    text = doc.read_text()
    assert "Reduced sizes" in text and "| F_av at beta = 1 " in text and "tau" in text
    assert "(fig/morph-9-25.png)" in text
    # The cache is reused: a second run makes the same document numbers without running again.
    mtimes = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs").iterdir()}
    res = CliRunner().invoke(main, [*args[:1], "fav-beta", *args[1:]])
    assert res.exit_code == 0, res.output
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs").iterdir()} == mtimes


def test_plot_run_of_a_crack_map_that_is_not_a_grid(tmp_path: Path) -> None:
    import attrs

    from granular_crack.figures import plot_run

    r = gc.simulate(gc.Scene(width=20, height=10, alpha=0.9, beta=0.25, seed=1, max_avalanches=40))
    flat = attrs.evolve(r, crack_time=r.crack_time.ravel())
    plot_run(flat, tmp_path / "flat.png")
    assert (tmp_path / "flat.png").read_bytes().startswith(PNG)
