"""granular_crack.testing: the built-ins pass the conformance check, and broken components fail it."""

from __future__ import annotations

import attrs
import numpy as np
import pytest
from hypothesis import given, settings

import granular_crack as gc
from granular_crack.crack import ThresholdCrackRule
from granular_crack.crack.threshold import reroute
from granular_crack.lattice import Lattice, LatticeGraph
from granular_crack.registry import Registry
from granular_crack.testing import (
    ConformanceError,
    check_scene,
    check_transfer_rule,
    lattice_graphs,
    level_totals,
    scenes,
)
from granular_crack.transfer import QDistribution, QModel, UniformQ


def test_the_paper_model_conforms() -> None:
    report = check_scene(gc.Scene(width=16, height=16, alpha=0.9, beta=0.25, seed=2, max_avalanches=80))
    assert set(report.passed) >= {
        "no negative stress",
        "level totals conserved",
        "deterministic under a seed",
        "python and compiled paths agree",
    }
    assert report.skipped == {}


@settings(max_examples=25)
@given(scenes())
def test_the_paper_model_conforms_on_random_scenes(scene: gc.Scene) -> None:
    check_scene(scene)


@settings(max_examples=40)
@given(lattice_graphs())
def test_random_layered_graphs_conserve_every_level(graph: LatticeGraph) -> None:
    rng = np.random.default_rng(1)
    share = QModel(UniformQ(beta=1.0)).initial_shares(graph, rng)
    stress = gc.engine.reference.stress_field(graph, np.ones(graph.n_columns), share)
    totals = level_totals(graph, stress)
    np.testing.assert_allclose(totals, totals[0], rtol=1e-12)
    assert (stress >= 0).all()


# -- the check can fail ---------------------------------------------------------------------------


@attrs.frozen
class GlobalStateQ(QDistribution):
    """Draws from a generator of its own: not reproducible from the run's seed."""

    name = "global-state"
    _rng: np.random.Generator = attrs.field(factory=np.random.default_rng)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self._rng.random(n)


@attrs.frozen
class LeakyLattice(Lattice):
    """Claims conservation, but the middle grain of row 1 has no children: load leaks."""

    name = "leaky"

    width: int = 4
    height: int = 3

    def graph(self) -> LatticeGraph:
        w = self.width
        children = [[w + k, w + (k + 1) % w] for k in range(w)]
        children += [[2 * w + k, 2 * w + (k + 1) % w] if k != 1 else [] for k in range(w)]
        children += [[] for _ in range(w)]
        return LatticeGraph.from_children(
            children, column=[k for _ in range(3) for k in range(w)], n_columns=w
        )


class Broken:
    @gc.hookimpl
    def register_q_distributions(self) -> list:
        return [GlobalStateQ]

    @gc.hookimpl
    def register_lattices(self) -> list:
        return [LeakyLattice]


@pytest.fixture
def broken() -> Registry:
    registry = Registry(load_entry_points=False)
    registry.register(Broken(), name="broken")
    return registry


def test_a_law_ignoring_the_seed_fails_determinism(broken: Registry) -> None:
    # The q law is blamed, not the q-model that passes its values on.
    with pytest.raises(
        ConformanceError,
        match=r"q distribution 'global-state': sample\(\) gave different values for the same seed",
    ):
        check_transfer_rule(QModel(GlobalStateQ()))
    scene = gc.Scene(width=6, height=6, alpha=0.9, beta=0.2, max_avalanches=5, q_distribution="global-state")
    with pytest.raises(ConformanceError, match="same seed"):
        check_scene(scene, registry=broken)


def test_a_lattice_that_leaks_load_fails_conservation(broken: Registry) -> None:
    scene = gc.Scene(width=4, height=3, alpha=0.9, beta=0.2, max_avalanches=3, lattice="leaky")
    with pytest.raises(
        ConformanceError, match=r"'level totals conserved' failed for lattice='leaky'.*level 2"
    ):
        check_scene(scene, registry=broken)


@attrs.frozen
class MislabelledRule(ThresholdCrackRule):
    """Claims the compiled kernel, but its Python path forgets ``f -> alpha f``."""

    name = "mislabelled"

    # Claims, wrongly, that the compiled kernel runs this rule's crack() (a plain
    # override of crack() would run as written, on the compiled engine).
    compiled_crack = True

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        g_ = state.graph
        for g in grains.tolist():
            for j in range(g_.parent_ptr[g], g_.parent_ptr[g + 1]):
                reroute(state, int(g_.parent_idx[j]), int(g_.parent_edge[j]), g, stream)


def test_a_python_path_disagreeing_with_its_compiled_path_fails() -> None:
    class Plugin:
        @gc.hookimpl
        def register_crack_rules(self) -> list:
            return [MislabelledRule]

    registry = Registry(load_entry_points=False)
    registry.register(Plugin(), name="mislabelled")
    scene = gc.Scene(width=10, height=10, alpha=0.5, beta=0.25, max_avalanches=30, crack="mislabelled")
    with pytest.raises(
        ConformanceError,
        match=r"'python and compiled paths agree' failed for crack='mislabelled' \(MislabelledRule.*"
        r"declares compiled_crack = True",
    ):
        check_scene(scene, registry=registry)
