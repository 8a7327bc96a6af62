"""granular-crack-geometry: registration, the lattices' graphs, the rules, conformance and whole runs."""

from __future__ import annotations

import warnings

import networkx as nx
import numpy as np
import pytest
from granular_crack_geometry import (
    DagLattice,
    HardWallLattice,
    RandomThresholdCrackRule,
    ThreeChildLattice,
    UniformAdditiveLoading,
)
from hypothesis import given, settings
from hypothesis import strategies as st

import granular_crack as gc
from granular_crack.engine import BackendFallbackWarning
from granular_crack.lattice import LatticeGraph
from granular_crack.registry import Registry
from granular_crack.testing import check_scene, layered_children, level_totals, scenes

ALTERNATIVES = {
    "hard-walls": {"lattice": "hard-walls"},
    "three-children": {"lattice": "three-children"},
    "random-threshold": {"crack": "random-threshold", "crack_params": {"spread": 0.3}},
    "uniform-additive": {"loading": "uniform-additive"},
    "uniform-additive-steps": {"loading": "uniform-additive", "loading_params": {"step": 0.05}},
}


def test_the_entry_point_registers_every_component() -> None:
    registry = Registry(load_entry_points=True)
    expected = {
        ("lattice", "hard-walls"): HardWallLattice,
        ("lattice", "three-children"): ThreeChildLattice,
        ("lattice", "dag"): DagLattice,
        ("crack", "random-threshold"): RandomThresholdCrackRule,
        ("loading", "uniform-additive"): UniformAdditiveLoading,
    }
    for (interface, name), cls in expected.items():
        assert registry.get(interface, name) is cls
    entry = next(e for e in registry.entries("lattice") if e.name == "hard-walls")
    assert entry.distribution == "granular-crack-geometry"


def test_hard_walls_give_wall_grains_one_child_and_conserve_every_row() -> None:
    g = HardWallLattice(width=5, height=4).graph()
    kids = g.n_children().reshape(4, 5)
    assert kids[0].tolist() == [1, 2, 2, 2, 2]  # even row: k = 0 has no left-bottom child
    assert kids[1].tolist() == [2, 2, 2, 2, 1]  # odd row: k = L-1 has no right-bottom child
    assert kids[3].tolist() == [0] * 5
    scene = gc.Scene(width=5, height=4, alpha=0.5, beta=1.0, seed=2, lattice="hard-walls")
    w = gc.stress_field(scene)
    np.testing.assert_allclose(w.sum(axis=1), 5.0, rtol=1e-12)


def test_three_children_lattice_loads_three_grains_below() -> None:
    g = ThreeChildLattice(width=4, height=3).graph()
    assert g.child_idx[g.child_ptr[0] : g.child_ptr[1]].tolist() == [7, 4, 5]
    assert g.parent_idx[g.parent_ptr[4] : g.parent_ptr[5]].tolist() == [3, 0, 1]  # left-top first
    scene = gc.Scene(width=4, height=3, alpha=0.5, beta=1.0, lattice="three-children")
    np.testing.assert_allclose(gc.stress_field(scene).sum(axis=1), 4.0, rtol=1e-12)


@settings(max_examples=30, deadline=None)
@given(layered_children())
def test_dag_lattice_of_a_layered_networkx_graph_conserves_each_level(dag: tuple) -> None:
    children, column, n_columns = dag
    dg = nx.DiGraph()
    for g, cs in enumerate(children):
        dg.add_node(f"{g:03d}", column=column[g])
        dg.add_edges_from((f"{g:03d}", f"{c:03d}") for c in cs)
    lattice = DagLattice.from_networkx(dg)
    graph = lattice.graph()
    assert graph.n_grains == len(children)
    assert lattice.conserves_level_totals
    rng = np.random.default_rng(0)
    share = gc.transfer.QModel(gc.transfer.UniformQ(beta=1.0)).initial_shares(graph, rng)
    f = rng.random(n_columns)
    stress = gc.engine.reference.stress_field(graph, f, share)
    totals = level_totals(graph, stress)
    np.testing.assert_allclose(totals, totals[0], rtol=1e-12)


def test_dag_lattice_from_a_file_runs_to_its_stop_rule(tmp_path) -> None:
    dg = nx.DiGraph()
    for i in range(5):  # a 6-row binary "pyramid" seen from the top: 6 grains wide at every row
        for k in range(6):
            dg.add_edge(f"{i}-{k}", f"{i + 1}-{k}")
            dg.add_edge(f"{i}-{k}", f"{i + 1}-{(k + 1) % 6}")
    path = tmp_path / "pile.edgelist"
    nx.write_edgelist(dg, path, data=False)
    scene = gc.Scene(
        width=3, height=1, alpha=0.9, beta=0.25, seed=1, max_cracked_fraction=1.0,
        lattice="dag", lattice_params={"path": str(path)},
    )  # fmt: skip
    report = check_scene(scene)
    assert "level totals conserved" in report.passed
    result = gc.simulate(scene)
    assert result.stop_reason == "all_cracked"
    assert result.crack_time.shape == (36,)


def test_dag_lattice_errors_name_the_parameter(tmp_path) -> None:
    base = dict(width=3, height=1, alpha=0.9, beta=0.25, lattice="dag")
    with pytest.raises(ValueError, match=r"lattice 'dag' needs a graph: lattice_params=\{'path'"):
        gc.simulate(gc.Scene(**base))
    with pytest.raises(ValueError, match=r"lattice_params path='.*missing.graphml' cannot be read"):
        gc.simulate(gc.Scene(**base, lattice_params={"path": str(tmp_path / "missing.graphml")}))
    cyclic = nx.DiGraph([("a", "b"), ("b", "a")])
    with pytest.raises(ValueError, match="must be a non-empty directed acyclic graph"):
        DagLattice.from_networkx(cyclic).graph()


def test_random_thresholds_lie_in_their_range_and_keep_the_compiled_path() -> None:
    rule = RandomThresholdCrackRule(alpha=0.9, threshold=2.0, spread=0.25)
    graph = HardWallLattice(width=10, height=10).graph()
    thr = rule.thresholds(graph, np.random.default_rng(3))
    assert thr.min() >= 1.5 and thr.max() <= 2.5 and thr.std() > 0.1
    assert rule.kernel_parameters() == (0.9, 1e-12)
    with pytest.raises(ValueError, match=r"crack rule 'random-threshold': spread=1.5 is not allowed"):
        gc.simulate(gc.Scene(width=5, height=5, alpha=0.5, beta=0.1, crack="random-threshold",
                             crack_params={"spread": 1.5}))  # fmt: skip


def test_uniform_additive_loading_brings_exactly_one_grain_to_threshold() -> None:
    scene = gc.Scene(width=8, height=8, alpha=0.9, beta=0.5, seed=5, max_avalanches=1,
                     loading="uniform-additive")  # fmt: skip
    result = gc.simulate(scene, strict=True)  # load() runs in Python, on the compiled engine
    assert result.backend == "numba" and result.update == "square, python load()"
    # From zero force, the first avalanche starts when f reaches 1 / max(unit stress).
    unit = gc.stress_field(scene)
    assert result.force[0] == pytest.approx(1.0 / unit.max(), rel=1e-12)
    assert result.trigger[0] == int(np.argmax(unit))


@pytest.mark.parametrize("name", sorted(ALTERNATIVES))
def test_each_component_conforms(name: str) -> None:
    scene = gc.Scene(
        width=12, height=12, alpha=0.9, beta=0.25, seed=4, max_avalanches=60, **ALTERNATIVES[name]
    )
    report = check_scene(scene)
    # Every component runs on the compiled engine now, a plain-Python load() included.
    assert "python and compiled paths agree" in report.passed


@settings(max_examples=15, deadline=None)
@given(data=st.data(), name=st.sampled_from(sorted(ALTERNATIVES)))
def test_each_component_conforms_on_random_scenes(data: st.DataObject, name: str) -> None:
    check_scene(data.draw(scenes(**ALTERNATIVES[name])))


@pytest.mark.parametrize("name", sorted(ALTERNATIVES))
def test_a_scene_with_each_component_runs_to_its_stop_rule(name: str) -> None:
    scene = gc.Scene(width=30, height=30, alpha=0.9, beta=0.25, seed=1, max_cracked_fraction=0.3,
                     **ALTERNATIVES[name])  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BackendFallbackWarning)
        result = gc.simulate(scene)
    assert result.stop_reason == "max_cracked_fraction"
    assert result.cracked_fraction[-1] >= 0.3
    assert result.backend == "numba"


@pytest.mark.parametrize(
    ("lattice", "reach"), [("hard-walls", [1, 0, 0, 1]), ("three-children", [1, 1, 1, 1])]
)
def test_lattices_of_rows_run_on_the_band_kernel_exactly(lattice: str, reach: list[int]) -> None:
    """Both lattices get the band update; it and the graph update equal the reference run."""
    from granular_crack.components import build
    from granular_crack.engine import initial_state, numba_backend
    from granular_crack.engine.trace import Limits

    scene = gc.Scene(width=16, height=20, alpha=0.8, beta=0.5, seed=3, max_cracked_fraction=0.5,
                     lattice=lattice)  # fmt: skip
    components = build(scene)
    assert numba_backend.band_reach(components.lattice.graph()).tolist() == reach
    expected = gc.simulate(scene, backend="reference")
    for update in ("band", "graph"):
        state, stream = initial_state(scene, components)
        trace = numba_backend.run(
            state, stream, components.crack, components.loading, Limits(None, 0.5),
            check_every=1, update=update,
        )  # fmt: skip
        np.testing.assert_array_equal(trace.sizes, expected.sizes)
        np.testing.assert_array_equal(state.crack_time, expected.crack_time.ravel())
        np.testing.assert_allclose(trace.force, expected.force, rtol=1e-12)
    state, stream = initial_state(scene, components)
    with pytest.raises(ValueError, match="update='square' needs the rotated square lattice"):
        numba_backend.run(state, stream, components.crack, components.loading, Limits(5, None),
                          update="square")  # fmt: skip


def test_scene_check_reads_a_dag_lattice_file_and_names_the_line(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from click.testing import CliRunner

    from granular_crack.cli import main

    missing = tmp_path / "missing.graphml"
    path = tmp_path / "pile.toml"
    path.write_text(f'width = 3\nheight = 3\nalpha = 0.9\nbeta = 0.25\nlattice = "dag"\n'
                    f'lattice_params = {{path = "{missing}"}}\n')  # fmt: skip
    res = CliRunner().invoke(main, ["scene", "check", str(path)])
    assert res.exit_code == 1
    assert f"{path}:6: lattice_params path='{missing}' cannot be read" in res.output
    nx.write_graphml(nx.DiGraph([("a", "b"), ("a", "c")]), missing)
    res = CliRunner().invoke(main, ["scene", "check", str(path)])
    assert res.exit_code == 0 and ": ok (" in res.output


def _walls_written_out(h: int, w: int) -> LatticeGraph:
    """Hard walls cell by cell (the plugin's definition before it declared a stencil)."""
    children: list[list[int]] = []
    for i in range(h):
        odd = i % 2
        for k in range(w):
            ks = [k - 1 + odd, k + odd]
            children.append([(i + 1) * w + c for c in ks if 0 <= c < w] if i < h - 1 else [])
    return LatticeGraph.from_children(children, column=np.tile(np.arange(w), h), n_columns=w, shape=(h, w))


def _three_written_out(h: int, w: int) -> LatticeGraph:
    children: list[list[int]] = []
    parent_order: list[list[int]] = []
    for i in range(h):
        for k in range(w):
            children.append([(i + 1) * w + (k + d) % w for d in (-1, 0, 1)] if i < h - 1 else [])
            parent_order.append([(i - 1) * w + (k + d) % w for d in (-1, 0, 1)] if i >= 1 else [])
    return LatticeGraph.from_children(
        children, column=np.tile(np.arange(w), h), n_columns=w, shape=(h, w), parent_order=parent_order
    )


@pytest.mark.parametrize(("cls", "written_out"), [(HardWallLattice, _walls_written_out),
                                                  (ThreeChildLattice, _three_written_out)])  # fmt: skip
@pytest.mark.parametrize(("h", "w"), [(1, 3), (2, 3), (5, 4), (6, 7), (9, 12)])
def test_lattices_of_rows_declare_the_stencil_of_their_definition(cls, written_out, h: int, w: int) -> None:  # type: ignore[no-untyped-def]
    g = cls(width=w, height=h).graph()
    assert g.stencil is cls.stencil
    expected = written_out(h, w)
    for name in ("child_ptr", "child_idx", "parent_ptr", "parent_idx", "parent_edge", "column", "level"):
        np.testing.assert_array_equal(getattr(g, name), getattr(expected, name), err_msg=name)


def test_a_dag_declares_no_stencil_and_runs_on_the_graph_update() -> None:
    from granular_crack.engine import numba_backend

    g = DagLattice.from_networkx(HardWallLattice(width=5, height=4).to_networkx()).graph()
    assert g.stencil is None
    assert numba_backend.band_reach(g) is None and numba_backend.rotated_square_width(g) == 0
