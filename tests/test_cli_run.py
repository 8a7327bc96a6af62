"""`granular-crack run FILE --out`, flag overrides, progress bar, `scene check`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from click.testing import CliRunner

import granular_crack as gc
from granular_crack.cli import main
from granular_crack.lattice import Lattice, RotatedSquareLattice
from granular_crack.scenefile import load_scene

SCENE = """# a small scene
width = 30
height = 20
alpha = 0.8
beta = 0.3
seed = 4
max_avalanches = 70
"""


def write(tmp_path: Path, text: str = SCENE, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_run_file_writes_the_run(tmp_path: Path) -> None:
    scene_file = write(tmp_path)
    out = tmp_path / "run.h5"
    res = CliRunner().invoke(main, ["run", str(scene_file), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    assert summary["out"] == str(out)
    back = gc.load(out)
    direct = gc.simulate(gc.Scene(width=30, height=20, alpha=0.8, beta=0.3, seed=4, max_avalanches=70))
    assert back.scene == direct.scene
    assert np.array_equal(back.crack_time, direct.crack_time)
    assert summary["avalanches"] == direct.n_avalanches


def test_flags_given_override_the_file_and_only_those(tmp_path: Path) -> None:
    scene_file = write(tmp_path)
    out = tmp_path / "run.h5"
    res = CliRunner().invoke(
        main, ["run", str(scene_file), "--beta", "0.5", "--avalanches", "0", "--out", str(out), "--quiet"]
    )
    assert res.exit_code == 0, res.output
    s = gc.load(out).scene
    assert s.beta == 0.5 and s.max_avalanches is None
    assert (s.width, s.height, s.alpha, s.seed) == (30, 20, 0.8, 4)  # from the file, not the flag defaults


def test_bad_scene_file_is_an_error_and_writes_nothing(tmp_path: Path) -> None:
    scene_file = write(tmp_path, SCENE + "colour = 1\n")
    out = tmp_path / "run.h5"
    res = CliRunner().invoke(main, ["run", str(scene_file), "--out", str(out)])
    assert res.exit_code == 2
    assert "colour" in res.output and ":8:" in res.output
    assert not out.exists()


def test_bad_override_is_an_error(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["run", str(write(tmp_path)), "--alpha", "2"])
    assert res.exit_code == 2 and "alpha=2.0" in res.output


def test_a_negative_avalanche_count_names_the_flag(tmp_path: Path) -> None:
    """Before, the message named the scene field, max_avalanches=-1, not the flag given."""
    res = CliRunner().invoke(main, ["run", "--avalanches", "-1"])
    assert res.exit_code == 2 and "'--avalanches': -1 is not in the range x>=0" in res.output, res.output


def test_missing_output_folder_fails_before_the_run(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["run", str(write(tmp_path)), "--out", str(tmp_path / "no" / "r.h5")])
    assert res.exit_code == 2 and "does not exist" in res.output


def test_no_progress_bar_when_not_a_terminal(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["run", str(write(tmp_path))])
    assert res.exit_code == 0
    assert "aval/s" not in res.output and "nu=" not in res.output


def test_progress_bar_on_a_terminal(tmp_path: Path) -> None:
    """Run the command under a pseudo-terminal: the bar appears, and --quiet removes it."""
    import pty

    def under_pty(*extra: str) -> str:
        scene = write(
            tmp_path,
            SCENE.replace("max_avalanches = 70", "max_avalanches = 300")
            .replace("width = 30", "width = 80")
            .replace("height = 20", "height = 80"),
        )
        leader, follower = pty.openpty()
        chunks: list[bytes] = []

        def drain() -> None:  # read as it comes, so a full pty buffer never blocks the child
            while True:
                try:
                    data = os.read(leader, 65536)
                except OSError:
                    return
                if not data:
                    return
                chunks.append(data)

        reader = threading.Thread(target=drain, daemon=True)
        reader.start()
        code = "from granular_crack.cli import main; main()"
        proc = subprocess.run(
            [sys.executable, "-c", code, "run", str(scene), *extra],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=follower,
            timeout=120,
            env={**os.environ, "COLUMNS": "100"},
        )
        os.close(follower)
        reader.join(timeout=10)
        os.close(leader)
        assert proc.returncode == 0
        return b"".join(chunks).decode(errors="replace")

    shown = under_pty()
    assert "300/300" in shown and "nu=" in shown
    assert "nu=" not in under_pty("--quiet")


def test_scene_check_accepts_and_rejects(tmp_path: Path) -> None:
    good = write(tmp_path)
    bad = write(tmp_path, SCENE.replace("beta = 0.3", "beta = -1"), "bad.toml")
    unknown = write(tmp_path, SCENE + 'lattice = "hexagonal"\n', "unknown.toml")
    res = CliRunner().invoke(main, ["scene", "check", str(good)])
    assert res.exit_code == 0 and "ok" in res.output
    res = CliRunner().invoke(main, ["scene", "check", str(good), str(bad), str(unknown)])
    assert res.exit_code == 1
    assert f"{bad}:5: beta=-1.0 is not allowed" in res.output
    assert f"{unknown}:8: lattice='hexagonal' is not a known lattice" in res.output


@pytest.mark.parametrize(
    ("lattice", "update", "words"),
    [
        ("rotated-square", "square", "square rows"),
        ("hard-walls", "band", "band rows"),
        ("three-children", "band", "band rows"),
        ("dag", "graph", "graph"),
    ],
)
def test_scene_check_names_the_lattice_update_that_the_run_takes(
    tmp_path: Path, lattice: str, update: str, words: str
) -> None:
    """What ``scene check`` says is read from the lattice's declarations; the run records what ran."""
    pytest.importorskip("granular_crack_geometry")
    text = SCENE + f'lattice = "{lattice}"\n'
    if lattice == "dag":  # the paper's lattice as a plain DAG: no stencil declared, so the graph update
        graph = tmp_path / "pile.graphml"
        nx.write_graphml(RotatedSquareLattice(width=6, height=5).to_networkx(), graph)
        text = SCENE.replace("width = 30", "width = 6").replace("height = 20", "height = 5")
        text += f'lattice = "dag"\n\n[lattice_params]\npath = "{graph}"\n'
    res = CliRunner().invoke(main, ["scene", "check", str(write(tmp_path, text))])
    assert res.exit_code == 0, res.output
    assert f"; lattice: {words} update; crack rule: compiled;" in res.output, res.output
    assert gc.simulate(load_scene(tmp_path / "s.toml")).update == update


def test_scene_check_and_plugins_say_a_reference_run_and_each_lattice_update(tmp_path: Path) -> None:
    res = CliRunner().invoke(
        main, ["scene", "check", str(write(tmp_path, SCENE + 'backend = "reference"\n'))]
    )
    assert res.exit_code == 0, res.output
    assert "backend: reference, as the scene asks" in res.output and "lattice:" not in res.output
    listed = CliRunner().invoke(main, ["plugins"]).output.splitlines()
    square = next(ln for ln in listed if ln.strip().startswith("rotated-square "))
    assert square.endswith("[square rows update]"), square
    if any(ln.strip().startswith("hard-walls ") for ln in listed):  # granular-crack-geometry installed
        walls = next(ln for ln in listed if ln.strip().startswith("hard-walls "))
        dag = next(ln for ln in listed if ln.strip().startswith("dag "))
        assert walls.endswith("[band rows update]") and dag.endswith("scene check names it]"), (walls, dag)


def test_scene_check_passes_a_scene_too_big_for_this_machine_and_says_so(tmp_path: Path) -> None:
    text = SCENE.replace("width = 30", "width = 1000000").replace("height = 20", "height = 1000000")
    big = write(tmp_path, text)
    res = CliRunner().invoke(main, ["scene", "check", str(big)])
    assert res.exit_code == 0, res.output
    assert ": ok (1000000 x 1000000" in res.output
    assert "its lattice was not built" in res.output and "refused before allocating anything" in res.output


def test_component_parameter_errors_name_the_line_of_their_table(tmp_path: Path) -> None:
    """Found only when the components are built, after the file was read; still located."""
    table = write(tmp_path, SCENE + "\n[q_params]\nnope = 1\n", "table.toml")
    inline = write(tmp_path, SCENE + "q_params = {nope = 1}\n", "inline.toml")
    message = "q_params={'nope': 1} is not allowed: q distribution 'uniform' has no parameter 'nope'"
    res = CliRunner().invoke(main, ["scene", "check", str(table), str(inline)])
    assert res.exit_code == 1
    assert f"{table}:9: {message}" in res.output
    assert f"{inline}:8: {message}" in res.output
    res = CliRunner().invoke(main, ["run", str(table), "--quiet"])
    assert res.exit_code == 2
    assert f"{table}:9: {message}" in res.output


def test_scene_check_print_is_a_valid_scene_file(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["scene", "check", "--print", str(write(tmp_path))])
    assert res.exit_code == 0
    text = res.output.split("\n", 1)[1]
    assert gc.Scene(width=30, height=20, alpha=0.8, beta=0.3, seed=4, max_avalanches=70) == (
        __import__("granular_crack.scenefile").scenefile.scene_from_toml(text)
    )


def test_record_keeps_the_named_recorders_only(tmp_path: Path) -> None:
    from granular_crack.io import load_records

    out = tmp_path / "run.h5"
    res = CliRunner().invoke(main, ["run", str(write(tmp_path)), "--out", str(out), "--record", "summary"])
    assert res.exit_code == 0, res.output
    records = load_records(out)
    assert list(records) == ["summary"]
    assert records["summary"]["avalanches"] == gc.load(out).n_avalanches
    res = CliRunner().invoke(main, ["run", str(write(tmp_path)), "--out", str(out)])
    assert load_records(out) == {}


def test_record_errors(tmp_path: Path) -> None:
    out = tmp_path / "run.h5"
    res = CliRunner().invoke(main, ["run", str(write(tmp_path)), "--out", str(out), "--record", "nope"])
    assert res.exit_code == 2 and "nope" in res.output and "summary" in res.output
    assert not out.exists()
    res = CliRunner().invoke(main, ["run", str(write(tmp_path)), "--record", "summary"])
    assert res.exit_code == 2 and "recorders need --out" in res.output


def test_a_scene_file_names_its_recorders(tmp_path: Path) -> None:
    from granular_crack.io import load_records

    out = tmp_path / "run.h5"
    scene_file = write(tmp_path, SCENE + 'record = ["crack-map"]\n')
    res = CliRunner().invoke(main, ["run", str(scene_file), "--out", str(out), "--record", "summary"])
    assert res.exit_code == 0, res.output
    records = load_records(out)
    assert sorted(records) == ["crack-map", "summary"]
    np.testing.assert_array_equal(records["crack-map"]["crack_time"], gc.load(out).crack_time)
    assert gc.load(out).scene.record == ("crack-map",)


def test_scene_check_refuses_an_unknown_recorder(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["scene", "check", str(write(tmp_path, SCENE + 'record = ["nope"]\n'))])
    assert res.exit_code == 1
    assert "'nope'" in res.output and "summary" in res.output


def test_an_error_that_names_no_key_of_the_file_is_reported_as_it_is(tmp_path: Path) -> None:
    """A checkpoint of another scene is not the scene file's fault: no file line is made up for it."""
    other = write(tmp_path, SCENE.replace("seed = 4", "seed = 5"), "other.toml")
    scene_file = write(tmp_path)
    out = tmp_path / "run.h5"
    res = CliRunner().invoke(main, ["run", str(other), "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    os.replace(out, f"{out}.ckpt")  # any HDF5 file that is not this scene's checkpoint
    res = CliRunner().invoke(main, ["run", str(scene_file), "--out", str(out), "--checkpoint-every", "10"])
    assert res.exit_code == 2
    assert f"Error: {out}.ckpt: not a granular-crack checkpoint" in res.output
    assert str(scene_file) not in res.output


@pytest.mark.parametrize("every", ["nans", "0s", "-3", "ten"])
def test_a_checkpoint_interval_that_is_no_interval_is_refused(tmp_path: Path, every: str) -> None:
    """("infs" is allowed: a run that saves no checkpoint before its end, tests/test_faults.py.)"""
    res = CliRunner().invoke(
        main, ["run", str(write(tmp_path)), "--out", str(tmp_path / "r.h5"), "--checkpoint-every", every]
    )
    assert res.exit_code == 2 and f"--checkpoint-every {every!r} is not allowed" in res.output
    assert not list(tmp_path.glob("r.h5*"))


def test_a_checkpoint_path_that_is_a_folder_is_named_in_one_line(tmp_path: Path) -> None:
    """Before, h5py's multi-line error was printed."""
    out = tmp_path / "r.h5"
    Path(f"{out}.ckpt").mkdir()
    res = CliRunner().invoke(
        main, ["run", str(write(tmp_path)), "--out", str(out), "--checkpoint-every", "10", "--quiet"]
    )
    assert res.exit_code == 2 and f"Error: {out}.ckpt: is a folder, not a checkpoint file" in res.output


class _NotAGraph(Lattice):
    name = "not-a-graph"

    def __init__(self, width: int = 8, height: int = 8) -> None:
        pass

    def graph(self):  # type: ignore[no-untyped-def, override]
        return [[1], []]


class _RaisingGraph(_NotAGraph):
    name = "raising-graph"

    def graph(self):  # type: ignore[no-untyped-def, override]
        raise RuntimeError("boom in graph()")


def test_a_lattice_whose_graph_is_broken_is_named_by_plugins_scene_check_and_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Before: 'decided by its graph' in the listing, and an AttributeError or a traceback."""
    from granular_crack import registry as registry_module
    from granular_crack.cli_plugins import lattice_path
    from granular_crack.errors import ComponentError
    from granular_crack.registry import Registry

    assert lattice_path(_NotAGraph) == "broken: graph() returned a list, not a LatticeGraph"
    assert (
        lattice_path(_RaisingGraph) == "broken: an 8 x 8 one's graph() raised RuntimeError: boom in graph()"
    )
    assert lattice_path(RotatedSquareLattice) == "square rows update"
    for backend in ("reference", "numba"):
        scene = gc.Scene(width=8, height=8, alpha=0.9, beta=0.3, max_avalanches=5, lattice=_NotAGraph())
        with pytest.raises(
            ComponentError, match=r"lattice 'not-a-graph': graph\(\) returned \[\[1\], \[\]\]; it "
        ):
            gc.simulate(scene, backend=backend)

    class P:
        @gc.hookimpl
        def register_lattices(self) -> list:
            return [_NotAGraph, _RaisingGraph]

    reg = Registry()
    reg.register(P(), name="broken-lattices")
    monkeypatch.setattr(registry_module, "_REGISTRY", reg)
    for name, message in (
        ("not-a-graph", "lattice 'not-a-graph': graph() returned [[1], []]; it must return a"),
        ("raising-graph", "lattice 'raising-graph': graph() raised RuntimeError: boom in graph()"),
    ):
        res = CliRunner().invoke(
            main, ["scene", "check", str(write(tmp_path, SCENE + f'lattice = "{name}"\n'))]
        )
        assert res.exit_code == 1 and message in res.output, res.output
        assert res.exception is None or isinstance(res.exception, SystemExit)
