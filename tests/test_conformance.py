"""granular_crack.testing: the built-ins pass the conformance check, and broken components fail it."""

from __future__ import annotations

import re

import attrs
import numba
import numpy as np
import pytest
from hypothesis import given, settings

import granular_crack as gc
from granular_crack import hooks
from granular_crack.crack import ThresholdCrackRule
from granular_crack.crack.threshold import reroute
from granular_crack.lattice import Lattice, LatticeGraph
from granular_crack.loading import ExtremalLoading, LoadingProtocol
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
from tests.test_hooks import RandomOvershootHook, RandomWeakeningHook
from tests.test_python_events import BadTest, Fatigue, NumpyExtremal, PickTwo, RandomWeakening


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
    with pytest.raises(
        ConformanceError,
        match=re.escape("'transfer sample' failed for q_distribution='global-state' (GlobalStateQ, seed=0)")
        + ".*same seed",
    ):
        check_scene(scene, registry=broken)
    # Given to the scene as an object, it is named by its name and class, not its repr.
    with pytest.raises(
        ConformanceError,
        match=re.escape("failed for q_distribution='global-state' (GlobalStateQ object, seed=0)"),
    ):
        check_scene(attrs.evolve(scene, q_distribution=GlobalStateQ()))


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
        r"runs its crack_hook 'threshold_crack_hook' \(compiled_crack = True\)",
    ):
        check_scene(scene, registry=registry)


@attrs.frozen
class MislabelledTest(ThresholdCrackRule):
    """Claims the paper's threshold test, but its Python one cracks grains at 90 % of the threshold."""

    name = "mislabelled-test"
    compiled_at_threshold = True

    def at_threshold(self, state):  # type: ignore[no-untyped-def]
        return ~state.cracked & (state.scale * state.stress >= 0.9 * state.thresholds)


def test_a_threshold_test_disagreeing_with_its_declaration_is_blamed() -> None:
    scene = gc.Scene(
        width=10, height=10, alpha=0.5, beta=0.25, max_avalanches=30, crack=MislabelledTest(alpha=0.5)
    )
    with pytest.raises(
        ConformanceError,
        match=r"'python and compiled paths agree' failed for crack='mislabelled-test' \(MislabelledTest.*"
        r"runs the paper's threshold test and its schedule \(compiled_at_threshold = True\)",
    ):
        check_scene(scene)


# -- components users write themselves: plain Python and compiled hooks (docs/plugins.md, 7 and 8) --

SCENE = {"width": 8, "height": 8, "alpha": 0.9, "beta": 0.25, "seed": 3, "max_avalanches": 30}


def _blamed_on(check: str, part: str) -> str:
    """The start of a failure blamed on one component: ``part`` is ``crack='x' (Class object``."""
    return re.escape(f"conformance check {check!r} failed for {part}, seed={SCENE['seed']}): ")


@numba.njit(cache=True)
def weaken_children(grains, params, pile, log):  # type: ignore[no-untyped-def]
    """The paper's rule, then each crack multiplies its intact children's thresholds by ``params[1]``."""
    hooks.threshold_crack(grains, params[0], pile, log)
    for g in grains:
        for e in range(pile.child_ptr[g], pile.child_ptr[g + 1]):
            c = pile.child_idx[e]
            if not pile.cracked[c]:
                hooks.set_threshold(pile, log, c, pile.thresholds[c] * params[1])


@attrs.frozen
class HookWeakening(ThresholdCrackRule):
    """A compiled hook (docs/plugins.md, section 8) and no Python crack() of its own."""

    name = "hook-weakening"
    factor: float = 0.8
    crack_hook = weaken_children

    def hook_parameters(self) -> tuple[float, ...]:
        return (self.alpha, self.factor)


@attrs.frozen
class TwinForgets(HookWeakening):
    """The hook above, and a Python crack() that forgets the weakening: the two disagree."""

    name = "twin-forgets"
    crack_hook = weaken_children  # declared next to crack(): the compiled engine runs the hook

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        state.crack_threshold(grains, self.alpha, stream)


@numba.njit(cache=True)
def set_children_thresholds(grains, params, pile, log):  # type: ignore[no-untyped-def]
    """The paper's rule, then each crack sets its intact children's thresholds to ``params[1]``."""
    hooks.threshold_crack(grains, params[0], pile, log)
    for g in grains:
        for e in range(pile.child_ptr[g], pile.child_ptr[g + 1]):
            if not pile.cracked[pile.child_idx[e]]:
                hooks.set_threshold(pile, log, pile.child_idx[e], params[1])


@attrs.frozen
class SetThresholds(ThresholdCrackRule):
    name = "set-thresholds"
    value: float = -1.0
    crack_hook = set_children_thresholds

    def hook_parameters(self) -> tuple[float, ...]:
        return (self.alpha, self.value)


@numba.njit(cache=True)
def lopsided(grains, params, pile, log):  # type: ignore[no-untyped-def]
    """The paper's rule, then every edge below a cracked grain gets share 0.75: they sum to 1.5."""
    hooks.threshold_crack(grains, params[0], pile, log)
    for g in grains:
        for e in range(pile.child_ptr[g], pile.child_ptr[g + 1]):
            hooks.set_share(pile, log, e, 0.75)


@attrs.frozen
class LopsidedHook(ThresholdCrackRule):
    name = "lopsided-hook"
    crack_hook = lopsided


@numba.njit(cache=True)
def halve_unnoted(grains, params, pile, log):  # type: ignore[no-untyped-def]
    """The paper's rule, then halves the children's thresholds without noting it."""
    hooks.threshold_crack(grains, params[0], pile, log)
    for g in grains:
        for e in range(pile.child_ptr[g], pile.child_ptr[g + 1]):
            if not pile.cracked[pile.child_idx[e]]:
                pile.thresholds[pile.child_idx[e]] *= 0.5


@attrs.frozen
class UnnotedHook(ThresholdCrackRule):
    name = "unnoted-hook"
    crack_hook = halve_unnoted


@numba.njit(cache=True)
def cracked_trigger(scale, params, pile, log):  # type: ignore[no-untyped-def]
    """The extremal loading, but once a grain is cracked it returns that grain as the trigger."""
    for g in range(pile.cracked.shape[0]):
        if pile.cracked[g]:
            return 1.0, g
    return hooks.extremal_load_hook(scale, params, pile, log)


@attrs.frozen
class CrackedTriggerHook(LoadingProtocol):
    name = "cracked-trigger-hook"
    load_hook = cracked_trigger


@numba.njit(cache=True)
def push_column(scale, params, pile, log):  # type: ignore[no-untyped-def]
    """Doubles column 0's force, then the extremal loading."""
    hooks.set_f(pile, log, 0, pile.f[0] * 2.0)
    peak, trigger = hooks.most_loaded(pile)
    if trigger < 0:
        return 0.0, -1
    return 1.0 / peak, trigger


@attrs.frozen
class PushHook(LoadingProtocol):
    name = "push-hook"
    load_hook = push_column


@numba.njit(cache=True)
def push_unnoted(scale, params, pile, log):  # type: ignore[no-untyped-def]
    """Doubles column 0's force without noting it, then the extremal loading."""
    pile.f[0] *= 2.0
    return hooks.extremal_load_hook(scale, params, pile, log)


@attrs.frozen
class PushUnnotedHook(LoadingProtocol):
    name = "push-unnoted-hook"
    load_hook = push_unnoted


@attrs.frozen
class CrackedTrigger(LoadingProtocol):
    """Plain Python: returns a cracked grain once there is one."""

    name = "cracked-trigger"

    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        if state.cracked.any():
            return int(np.flatnonzero(state.cracked)[0])
        return NumpyExtremal().load(state)


@attrs.frozen
class GlobalRandomRule(ThresholdCrackRule):
    """Plain Python drawing from NumPy's global generator: not reproducible from the seed."""

    name = "global-random"

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        g = state.graph
        for grain in grains.tolist():
            kids = g.child_idx[g.child_ptr[grain] : g.child_ptr[grain + 1]]
            kids = kids[~state.cracked[kids]]
            state.thresholds[kids] *= 0.5 + 0.5 * np.random.random(len(kids))


@attrs.frozen
class HiddenWrite(ThresholdCrackRule):
    """Plain Python writing thresholds through ``np.asarray``, which the compiled engine cannot see."""

    name = "hidden-write"

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        g = state.graph
        for grain in grains.tolist():
            kids = g.child_idx[g.child_ptr[grain] : g.child_ptr[grain + 1]]
            np.asarray(state.thresholds)[kids[~state.cracked[kids]]] *= 0.5


@pytest.mark.parametrize(
    "parts",
    [
        {"crack": RandomWeakening(alpha=0.9)},
        {"loading": NumpyExtremal()},
        {"crack": HookWeakening(alpha=0.9)},
        {"crack": HookWeakening(alpha=0.9), "loading": PushHook()},
        {"crack": RandomWeakeningHook(alpha=0.9), "loading": RandomOvershootHook()},
        {"crack": Fatigue(alpha=0.9)},
        {"crack": PickTwo(alpha=0.9)},
    ],
    ids=[
        "plain-rule",
        "plain-loading",
        "hook-rule",
        "hook-rule-and-loading",
        "hooks-drawing-uniforms",
        "own-threshold-test",
        "own-random-select",
    ],
)
def test_user_components_that_conform_pass_every_check(parts: dict) -> None:
    report = check_scene(gc.Scene(**SCENE, **parts))
    assert report.skipped == {}
    assert set(report.passed) >= {
        "thresholds in range",
        "shares sum to one",
        "valid trigger",
        "valid selection",
        "writes seen",
        "deterministic under a seed",
        "python and compiled paths agree",
    }


@settings(max_examples=5, deadline=None)
@given(scenes(max_width=8, max_height=8, max_avalanches=20, crack=HookWeakening(alpha=0.8)))
def test_a_conforming_hook_rule_conforms_on_random_scenes(scene: gc.Scene) -> None:
    check_scene(scene)


@pytest.mark.parametrize(
    ("parts", "check", "part", "detail"),
    [
        (
            {"crack": SetThresholds(alpha=0.9)},
            "thresholds in range",
            "crack='set-thresholds' (SetThresholds object",
            "after crack() in avalanche 1, sweep 1: grain 56 has threshold -1.0",
        ),
        (
            {"crack": SetThresholds(alpha=0.9, value=float("nan"))},
            "thresholds in range",
            "crack='set-thresholds' (SetThresholds object",
            "has threshold nan",
        ),
        (
            {"crack": LopsidedHook(alpha=0.9)},
            "shares sum to one",
            "crack='lopsided-hook' (LopsidedHook object",
            "shares sum to 1.5",
        ),
        (
            {"crack": UnnotedHook(alpha=0.9)},
            "writes seen",
            "crack='unnoted-hook' (UnnotedHook object",
            "without noting it, so the compiled engine would not see the change (write through "
            "hooks.set_threshold",
        ),
        (
            {"loading": PushUnnotedHook()},
            "writes seen",
            "loading='push-unnoted-hook' (PushUnnotedHook object",
            "load() before avalanche 1 changed f[0] from 1.0 to 2.0 without noting it, so the compiled "
            "engine would not see the change (write through hooks.set_f",
        ),
        (
            {"loading": CrackedTriggerHook()},
            "valid trigger",
            "loading='cracked-trigger-hook' (CrackedTriggerHook object",
            "before avalanche 2: loading protocol 'cracked-trigger-hook': load_hook returned scale 1.0",
        ),
        (
            {"crack": TwinForgets(alpha=0.9)},
            "python and compiled paths agree",
            "crack='twin-forgets' (TwinForgets object",
            "the compiled engine runs its crack_hook 'weaken_children' (compiled_crack = True), but its "
            "Python crack() does something else",
        ),
        (
            {"loading": CrackedTrigger()},
            "valid trigger",
            "loading='cracked-trigger' (CrackedTrigger object",
            "before avalanche 2: loading protocol 'cracked-trigger': load() returned grain",
        ),
        (
            {"crack": GlobalRandomRule(alpha=0.9)},
            "deterministic under a seed",
            "crack='global-random' (GlobalRandomRule object",
            "differ after crack() in avalanche 1, sweep 1",
        ),
        (
            {"crack": HiddenWrite(alpha=0.9)},
            "writes seen",
            "crack='hidden-write' (HiddenWrite object",
            "write through state.thresholds with NumPy, not np.asarray(state.thresholds)",
        ),
        (
            {"crack": BadTest(alpha=0.9, how="none")},
            "valid selection",
            "crack='bad-test' (BadTest object",
            "in avalanche 1: crack rule 'bad-test': select() returned no grain",
        ),
        (
            {"crack": BadTest(alpha=0.9, how="cracked")},
            "valid selection",
            "crack='bad-test' (BadTest object",
            "at_threshold() marked grain",
        ),
    ],
    ids=[
        "hook-negative-threshold",
        "hook-nan-threshold",
        "hook-shares-not-one",
        "hook-write-not-noted",
        "load-hook-write-not-noted",
        "load-hook-cracked-trigger",
        "hook-and-python-twin-disagree",
        "python-cracked-trigger",
        "python-global-rng",
        "python-hidden-write",
        "python-select-none",
        "python-test-marks-cracked",
    ],
)
def test_a_broken_user_component_is_blamed(parts: dict, check: str, part: str, detail: str) -> None:
    # Blamed by name and class, neither a built-in (threshold, extremal, q-model) nor a repr dump.
    with pytest.raises(ConformanceError, match=_blamed_on(check, part) + ".*" + re.escape(detail)) as err:
        check_scene(gc.Scene(**SCENE, **parts))
    assert "alpha=" not in str(err.value)


def test_a_registered_broken_hook_is_blamed_by_its_registered_name() -> None:
    class Plugin:
        @gc.hookimpl
        def register_crack_rules(self) -> list:
            return [SetThresholds]

    registry = Registry(load_entry_points=False)
    registry.register(Plugin(), name="set-thresholds")
    scene = gc.Scene(**SCENE, crack="set-thresholds", crack_params={"value": 0.0})
    with pytest.raises(
        ConformanceError,
        match=_blamed_on("thresholds in range", "crack='set-thresholds' (SetThresholds")
        + r"after crack\(\) in avalanche 1, sweep 1: grain \d+ has threshold 0.0",
    ):
        check_scene(scene, registry=registry)


@numba.njit(cache=True)
def last_tie_hook(scale, params, pile, log):  # type: ignore[no-untyped-def]
    """The most loaded intact grain, the highest on a tie (the extremal loading takes the lowest)."""
    best, g = 0.0, -1
    for i in range(pile.stress.shape[0]):
        if not pile.cracked[i]:
            r = pile.stress[i] / pile.thresholds[i]
            if r >= best and r > 0.0:
                best, g = r, i
    return (0.0, -1) if g < 0 else (1.0 / best, g)


@attrs.frozen
class LastTie(ExtremalLoading):
    """A load hook whose Python twin, the extremal load(), breaks ties the other way."""

    name = "last-tie"
    load_hook = last_tie_hook
    reads_block_max = False

    def load(self, state):  # type: ignore[no-untyped-def]
        return ExtremalLoading.load(self, state)


def test_a_hook_whose_python_twin_differs_in_the_triggers_alone_is_blamed() -> None:
    """Same sizes and crack times, other triggers (beta 0 makes ties): the kit compared neither
    triggers nor sweeps, and forces to 1e-9 only, and passed it."""
    scene = gc.Scene(width=8, height=6, alpha=0.7, beta=0.0, seed=3, max_avalanches=40,
                     lattice="hard-walls", loading=LastTie())  # fmt: skip
    blamed = r"'python and compiled paths agree' failed for loading='last-tie'.*trigger differ"
    with pytest.raises(ConformanceError, match=blamed):
        check_scene(scene)
