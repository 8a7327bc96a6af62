"""``granular-crack study NAME --quick`` end to end on tiny piles: a page, its figures, resumable.

Not the physics: each study is shrunk to a few small runs (its plan is
patched), so that the command, the sweep engine underneath and the page
writing are exercised in seconds.
"""

from __future__ import annotations

import re
from pathlib import Path

import attrs
import pytest
from click.testing import CliRunner

from granular_crack.cli import main
from granular_crack.studies import STUDIES, study_module


def _tiny(plan):  # type: ignore[no-untyped-def]
    """The study's quick plan cut to 3 parts, 2 grid values and 2 seeds, on piles 8 to 16 wide."""

    def small(quick: bool):  # type: ignore[no-untyped-def]
        out = []
        for i, part in enumerate(plan(quick)[:3]):
            square = part.base.get("height") == part.base.get("width")
            base = {**part.base, "width": 8 + 4 * i, "height": 8 + 4 * i if square else 6}
            grid = {k: tuple(v[:2]) for k, v in part.grid.items()}
            out.append(attrs.evolve(part, base=base, grid=grid, seeds=part.seeds[:2]))
        return out

    return small


@pytest.mark.parametrize("name", list(STUDIES))
def test_study_quick_writes_its_page_and_resumes(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    module = study_module(name)
    monkeypatch.setattr(module, "plan", _tiny(module.plan))
    args = [
        "study",
        name,
        "--quick",
        "--workers",
        "1",
        "--quiet",
        "--out",
        str(tmp_path / "runs"),
        "--docs",
        str(tmp_path / "docs"),
    ]
    first = CliRunner().invoke(main, args)
    assert first.exit_code == 0, first.output
    page = tmp_path / "docs" / f"{name}.md"
    text = page.read_text()
    assert text.startswith(f"# {module.TITLE}")
    assert f"`granular-crack study {name} --quick --docs {tmp_path / 'docs'}`" in text and "## Answer" in text
    figures = re.findall(r"\]\(([^)]+\.png)\)", text)
    assert figures
    for name_ in figures:
        assert (tmp_path / "docs" / name_).is_file()
    runs = sorted((tmp_path / "runs").rglob("*.h5"))
    assert runs
    stamps = [p.stat().st_mtime_ns for p in runs]
    again = CliRunner().invoke(main, args)
    assert again.exit_code == 0, again.output
    assert [p.stat().st_mtime_ns for p in runs] == stamps  # nothing ran again


def test_an_unknown_study_names_the_allowed_ones() -> None:
    out = CliRunner().invoke(main, ["study", "nope", "--quick"])
    assert out.exit_code != 0
    assert "finite-size" in out.output
    with pytest.raises(ValueError, match="study 'nope' does not exist: the studies are finite-size"):
        study_module("nope")
