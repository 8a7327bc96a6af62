"""The public surface: what the API reference documents is declared (``__all__``), and plugins use only it."""

from __future__ import annotations

import ast
import importlib
import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api"


def documented_modules() -> list[str]:
    names = set()
    for page in API.glob("*.md"):
        names.update(re.findall(r"^\.\. automodule:: (\S+)", page.read_text(), flags=re.M))
    return sorted(names)


def test_the_reference_documents_every_subpackage() -> None:
    modules = set(documented_modules())
    subpackages = {
        "granular_crack." + p.parent.name
        for p in (ROOT / "granular_crack").glob("*/__init__.py")
        if not p.parent.name.startswith("_")
    }
    assert subpackages <= modules, subpackages - modules


# reproduce is documented as a module only: its functions serve `granular-crack reproduce`.
@pytest.mark.parametrize("name", [m for m in documented_modules() if m != "granular_crack.reproduce"])
def test_documented_modules_declare_their_surface(name: str) -> None:
    module = importlib.import_module(name)
    assert hasattr(module, "__all__"), f"{name} has no __all__"
    missing = [n for n in module.__all__ if not hasattr(module, n)]
    assert not missing, f"{name}.__all__ names what it does not define: {missing}"
    assert len(set(module.__all__)) == len(module.__all__)


def public_imports(source: str) -> list[tuple[str, str]]:
    """``(module, name)`` of every ``from granular_crack... import name`` in ``source``."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "granular_crack":
            out.extend((node.module, alias.name) for alias in node.names)  # type: ignore[misc]
        elif isinstance(node, ast.Import):
            out.extend((a.name, "") for a in node.names if a.name.split(".")[0] == "granular_crack")
    return out


def plugin_sources() -> list[tuple[str, str]]:
    files = [(str(p.relative_to(ROOT)), p.read_text()) for p in ROOT.glob("plugins/*/granular_crack_*/*.py")]
    # The plugin guide's code, which readers copy.
    guide = (ROOT / "docs" / "plugins.md").read_text()
    files += [("docs/plugins.md", block) for block in re.findall(r"```python\n(.*?)```", guide, flags=re.S)]
    return files


@pytest.mark.parametrize(("where", "source"), plugin_sources(), ids=lambda v: v if "\n" not in v else "")
def test_plugins_use_only_the_public_surface(where: str, source: str) -> None:
    bad = []
    for module, name in public_imports(source):
        if any(part.startswith("_") for part in module.split(".")):
            bad.append(f"{module}.{name}")
            continue
        if name == "":  # import granular_crack(.sub): a subpackage is public when documented
            if module != "granular_crack" and module not in documented_modules():
                bad.append(module)
            continue
        mod = importlib.import_module(module)
        if name not in getattr(mod, "__all__", ()):
            bad.append(f"{module}.{name}")
    assert not bad, f"{where} imports names outside the public surface: {bad}"


def test_the_import_check_can_fail() -> None:
    assert public_imports("from granular_crack.engine.reference import stress_field") == [
        ("granular_crack.engine.reference", "stress_field")
    ]
    assert "stress_field" not in getattr(
        importlib.import_module("granular_crack.engine.reference"), "__all__", ()
    )


def test_typed_and_licensed() -> None:
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "py.typed" in meta["tool"]["setuptools"]["package-data"]["granular_crack"]
    assert (ROOT / "granular_crack" / "py.typed").is_file()
    assert meta["project"]["license"] == "MIT"
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


def test_ci_installs_and_builds_what_the_readme_says() -> None:
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    build = re.search(r"\.venv/bin/sphinx-build [^\n`]*", readme)
    assert build and build.group(0).strip() in ci
    assert extras(readme) <= extras(ci), extras(readme) - extras(ci)
    ahead = re.search(r"\.venv/bin/granular-crack compile[^\n`&]*", readme)  # the set-up's compile step
    assert ahead and ahead.group(0).strip() in ci


def extras(text: str) -> set[str]:
    """The extras of every ``-e ".[a,b]"`` install in ``text``."""
    return {e for group in re.findall(r'-e "\.\[([^\]]+)\]"', text) for e in group.split(",")}
