"""docs/plugins.md works: its files make a distribution that is listed and used, its code runs.

``pip install -e my-grains`` is emulated by writing the distribution's
metadata (with the entry points of the page's ``pyproject.toml``) next to
its sources on ``sys.path``, which is what ``importlib.metadata`` sees after
an install.
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

from granular_crack import registry as registry_module
from granular_crack.cli import main
from granular_crack.registry import DISABLE_ENV
from granular_crack.testing import make_distribution

DOC = Path(__file__).resolve().parents[1] / "docs" / "plugins.md"
BLOCK = re.compile(r"<!-- (file: (?P<path>\S+)|(?P<run>run)) -->\n```(?P<lang>\w+)\n(?P<code>.*?)```", re.S)


def blocks() -> tuple[dict[str, str], list[str]]:
    files: dict[str, str] = {}
    runs: list[str] = []
    for m in BLOCK.finditer(DOC.read_text()):
        if m["run"]:
            runs.append(m["code"])
        else:
            files[m["path"]] = m["code"]
    return files, runs


@pytest.fixture
def installed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    files, runs = blocks()
    for rel, code in files.items():
        target = tmp_path / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(code)
    project = tomllib.loads(files["my-grains/pyproject.toml"])["project"]
    make_distribution(
        tmp_path / "my-grains",
        project["name"],
        project["version"],
        entry_points=project["entry-points"]["granular_crack"],
    )
    monkeypatch.syspath_prepend(str(tmp_path / "my-grains"))
    monkeypatch.delenv(DISABLE_ENV, raising=False)
    registry_module.reset_registry()
    yield tmp_path, runs
    registry_module.reset_registry()
    for name in [m for m in sys.modules if m == "my_grains" or m.startswith("my_grains.")]:
        del sys.modules[name]


def test_the_page_has_the_tutorials_files_and_code() -> None:
    files, runs = blocks()
    assert {"my-grains/pyproject.toml", "my-grains/my_grains/laws.py", "my-grains/my_grains/rules.py",
            "my-grains/my_grains/plugin.py", "my-grains/tests/test_my_grains.py"} <= set(files)  # fmt: skip
    assert runs


def test_the_tutorials_components_are_listed_and_used(installed) -> None:  # type: ignore[no-untyped-def]
    _, runs = installed
    out = CliRunner().invoke(main, ["plugins"])
    assert out.exit_code == 0, out.output
    lines = out.output.splitlines()
    for name, cls in (
        ("arcsine", "my_grains.laws.ArcsineQ"),
        ("deeper-is-stronger", "my_grains.rules.DeeperIsStrongerRule"),
    ):
        line = next(ln for ln in lines if ln.strip().startswith(name + " "))
        assert "my-grains 0.1.0" in line and cls in line
    for code in runs:
        exec(compile(code, str(DOC), "exec"), {})  # the page's own asserts check the run


def test_the_tutorials_own_tests_pass(installed) -> None:  # type: ignore[no-untyped-def]
    tmp_path, _ = installed
    namespace: dict = {}
    path = tmp_path / "my-grains" / "tests" / "test_my_grains.py"
    exec(compile(path.read_text(), str(path), "exec"), namespace)
    tests = [f for n, f in namespace.items() if n.startswith("test_")]
    assert len(tests) == 2
    for test in tests:
        test()
