"""Every scene file in docs/examples/ is valid and runs (shortened to a few avalanches)."""

from __future__ import annotations

import re
from importlib import metadata
from pathlib import Path

import attrs
import numpy as np
import pytest
from click.testing import CliRunner

import granular_crack as gc
from granular_crack.cli import main
from granular_crack.scenefile import load_scene

EXAMPLES = sorted((Path(__file__).parent.parent / "docs" / "examples").glob("*.toml"))


def test_there_are_examples() -> None:
    assert len(EXAMPLES) >= 3


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_checks_and_runs(path: Path, tmp_path: Path) -> None:
    required = re.findall(r"^# requires: (\S+)", path.read_text(), flags=re.M)
    for dist in required:
        try:
            metadata.distribution(dist)
        except metadata.PackageNotFoundError:
            pytest.skip(f"{path.name} needs the plugin distribution {dist}")
    res = CliRunner().invoke(main, ["scene", "check", str(path)])
    assert res.exit_code == 0, res.output
    scene = load_scene(path)
    # Shortened: the same scene on a smaller pile, for a few avalanches.
    small = attrs.evolve(
        scene,
        width=min(scene.width, 40),
        height=min(scene.height, 40),
        max_avalanches=min(scene.max_avalanches or 50, 50),
    )
    out = tmp_path / "run.h5"
    res = CliRunner().invoke(
        main,
        [
            "run",
            str(path),
            "--width",
            str(small.width),
            "--height",
            str(small.height),
            "--avalanches",
            str(small.max_avalanches),
            "--out",
            str(out),
            "--quiet",
        ],
    )
    assert res.exit_code == 0, res.output
    back = gc.load(out)
    assert back.scene == small
    assert np.array_equal(back.crack_time, gc.simulate(small).crack_time)
