"""Scene files: every error names the key (and line), and writing is the inverse of reading."""

from __future__ import annotations

import attrs
import pytest
from hypothesis import given
from hypothesis import strategies as st

import granular_crack as gc
from granular_crack.scenefile import (
    SceneFileError,
    fields,
    load_scene,
    scene_from_toml,
    scene_to_toml,
    write_scene,
)

BASE = "width = 20\nheight = 10\nalpha = 0.9\nbeta = 0.25\n"


def error(text: str) -> SceneFileError:
    with pytest.raises(SceneFileError) as info:
        scene_from_toml(text, source="s.toml")
    return info.value


def test_minimal_file_takes_the_defaults() -> None:
    s = scene_from_toml(BASE)
    assert s == gc.Scene(width=20, height=10, alpha=0.9, beta=0.25)


def test_every_scene_field_is_a_key() -> None:
    assert list(fields()) == [f.name for f in attrs.fields(gc.Scene)]


def test_integers_are_accepted_for_floats() -> None:
    s = scene_from_toml("width = 20\nheight = 10\nalpha = 1\nbeta = 0\n")
    assert isinstance(s.alpha, float) and s.alpha == 1.0


@pytest.mark.parametrize(
    ("text", "key", "line", "words"),
    [
        (BASE + "colour = 3\n", "colour", 5, ["unknown key 'colour'", "width"]),
        (
            "width = 20\n# comment\nheight = 10\nalpha = 0.9\nbeta = 1.5\n",
            "beta",
            5,
            ["beta=1.5", "[0.0, 1.0]"],
        ),
        (BASE.replace("alpha = 0.9", 'alpha = "high"'), "alpha", 3, ["alpha", "number", "string"]),
        (BASE.replace("width = 20", "width = 2.5"), "width", 1, ["width", "integer", "float"]),
        (BASE.replace("width = 20", "width = true"), "width", 1, ["width", "integer", "boolean"]),
        (BASE.replace("width = 20", "width = 2"), "width", 1, ["width=2", ">= 3"]),
        (BASE + "seed = -1\n", "seed", 5, ["seed=-1", "[0, 9223372036854775807]"]),
        (BASE + "max_avalanches = 0\n", "max_avalanches", 5, ["max_avalanches=0", ">= 1"]),
        (BASE + "max_cracked_fraction = 0.0\n", "max_cracked_fraction", 5, ["(0.0, 1.0]"]),
        (BASE + "threshold = -1.0\n", "threshold", 5, ["threshold=-1.0", "[1e-300, 1e+300]"]),
        (BASE + "tie_tol = 0.5\n", "tie_tol", 5, ["tie_tol=0.5"]),
        (BASE + 'backend = "gpu"\n', "backend", 5, ["backend='gpu'", "numba, reference"]),
        (BASE + "lattice = 3\n", "lattice", 5, ["lattice", "string", "integer"]),
        (BASE + "q_params = 3\n", "q_params", 5, ["q_params", "table", "integer"]),
        (BASE + "[q_params]\nlo = [1, 2]\n", "q_params", 6, ["q_params", "lo"]),
        (BASE + "[q_params]\nlo.x = 1\n", "q_params.lo", 6, ["nested tables"]),
        (BASE + "[colour]\nred = 1\n", "colour", 5, ["unknown key 'colour'"]),
    ],
)
def test_errors_name_key_line_and_what_is_allowed(text: str, key: str, line: int, words: list[str]) -> None:
    err = error(text)
    assert err.key == key
    assert err.line == line
    message = str(err)
    assert message.startswith(f"s.toml:{line}: ")
    for word in words:
        assert word in message


def test_missing_required_key() -> None:
    err = error("width = 20\nalpha = 0.9\nbeta = 0.2\n")
    assert err.key == "height" and "missing required key 'height'" in str(err)


def test_invalid_toml_reports_the_line() -> None:
    err = error("width = 20\nheight = = 10\n")
    assert err.line == 2 and "not valid TOML" in str(err)


def test_unreadable_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(SceneFileError, match="cannot read"):
        load_scene(tmp_path / "missing.toml")


def test_component_parameters_are_tables() -> None:
    s = scene_from_toml(BASE + '[q_params]\na = 2.0\nname = "x"\nflag = true\n')
    assert dict(s.q_params) == {"a": 2.0, "name": "x", "flag": True}
    assert scene_from_toml(scene_to_toml(s)) == s


scenes = st.builds(
    gc.Scene,
    width=st.integers(3, 10**6),
    height=st.integers(1, 10**6),
    alpha=st.floats(0, 1),
    beta=st.floats(0, 1),
    seed=st.integers(0, 2**63 - 1),
    threshold=st.floats(1e-300, 1e300),
    tie_tol=st.floats(0, 1e-3),
    max_avalanches=st.none() | st.integers(1, 10**9),
    max_cracked_fraction=st.none() | st.floats(0, 1, exclude_min=True),
    backend=st.sampled_from(["numba", "reference"]),
    lattice=st.text(min_size=1, max_size=12),
    q_params=st.dictionaries(
        st.text(min_size=1, max_size=8),
        st.integers(-(2**63), 2**63 - 1) | st.floats(allow_nan=False) | st.text(max_size=8) | st.booleans(),
        max_size=3,
    ),
)


@given(scenes)
def test_writing_is_the_inverse_of_reading(scene: gc.Scene) -> None:
    assert scene_from_toml(scene_to_toml(scene)) == scene


def test_write_scene_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    s = gc.Scene(width=30, height=20, alpha=0.5, beta=0.1, seed=7, max_cracked_fraction=0.5)
    write_scene(s, tmp_path / "s.toml")
    assert load_scene(tmp_path / "s.toml") == s
    assert [p.name for p in tmp_path.iterdir()] == ["s.toml"]
