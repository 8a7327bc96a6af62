"""Compiled hooks (issue 11): a rule's per-crack and a protocol's per-load logic as numba functions.

The oracle is the reference backend (docs/model.md) running the *plain-Python*
version of the same rule or protocol: the hook-based component on the
compiled engine must give its run bit for bit in crack times, sizes and
sweeps, on several lattices, and resume exactly from a checkpoint. Bad hooks
fail with an error that names the component.
"""

from __future__ import annotations

from typing import Any

import attrs
import numba
import numpy as np
import pytest

import granular_crack as gc
from granular_crack import hooks
from granular_crack._kernels import incremental
from granular_crack.crack import CrackRule, ThresholdCrackRule
from granular_crack.engine.checkpoint import Checkpointed
from granular_crack.errors import ComponentError
from granular_crack.loading import ExtremalLoading, LoadingProtocol
from granular_crack.registry import Registry
from tests.test_python_events import NumpyExtremal, RandomWeakening

FACTOR = 0.9  # strong enough that the weakening changes a small pile's run


def weaken_neighbours(state, grains, factor: float) -> None:  # type: ignore[no-untyped-def]
    """The intact parents' and children's thresholds of ``grains`` times ``factor``, in plain Python."""
    g = state.graph
    for grain in grains.tolist():
        parents = g.parent_idx[g.parent_ptr[grain] : g.parent_ptr[grain + 1]]
        children = g.child_idx[g.child_ptr[grain] : g.child_ptr[grain + 1]]
        near = np.concatenate([parents, children])
        near = near[~state.cracked[near]]
        state.thresholds[near] *= factor


@attrs.frozen
class Weakening(ThresholdCrackRule):
    """Plain Python: the paper's rule, then the intact neighbours' thresholds times ``factor``."""

    name = "t-weakening"
    factor: float = FACTOR

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        weaken_neighbours(state, grains, self.factor)  # benchmarks/recorded_writes.py times this part


@numba.njit(cache=True)
def weaken(grains, params, pile, log):  # type: ignore[no-untyped-def]
    hooks.threshold_crack(grains, params[0], pile, log)
    for g in grains:
        for j in range(pile.parent_ptr[g], pile.parent_ptr[g + 1]):
            p = pile.parent_idx[j]
            if not pile.cracked[p]:
                hooks.set_threshold(pile, log, p, pile.thresholds[p] * params[1])
        for e in range(pile.child_ptr[g], pile.child_ptr[g + 1]):
            c = pile.child_idx[e]
            if not pile.cracked[c]:
                hooks.set_threshold(pile, log, c, pile.thresholds[c] * params[1])


@attrs.frozen
class WeakeningHook(ThresholdCrackRule):
    """:class:`Weakening` as a compiled hook (no Python ``crack()`` of its own)."""

    name = "t-weakening-hook"
    factor: float = FACTOR
    crack_hook = weaken

    def hook_parameters(self) -> tuple[float, ...]:
        return (self.alpha, self.factor)


@attrs.frozen
class PushFirstColumn(LoadingProtocol):
    """Plain Python: double ``f`` of column 0, then extremal loading on the field as it was, overshot."""

    name = "t-push"

    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        state.f[0] *= 2.0
        ratio = np.where(state.cracked, 0.0, state.stress / state.thresholds)
        trigger = int(np.argmax(ratio))
        if not ratio[trigger] > 0.0:
            return -1
        state.scale = float(1.0 / ratio[trigger]) * 1.01
        return trigger


@numba.njit(cache=True)
def push(scale, params, pile, log):  # type: ignore[no-untyped-def]
    hooks.set_f(pile, log, 0, pile.f[0] * 2.0)
    peak, trigger = hooks.most_loaded(pile)
    if trigger < 0:
        return 0.0, -1
    return (1.0 / peak) * params[0], trigger


@attrs.frozen
class PushFirstColumnHook(LoadingProtocol):
    name = "t-push-hook"
    load_hook = push

    def hook_parameters(self) -> tuple[float, ...]:
        return (1.01,)


@numba.njit(cache=True)
def checking_extremal(scale, params, pile, log):  # type: ignore[no-untyped-def]
    """The extremal loading's hook, after checking every block's max against a division: a bad
    scale (NaN, so the run fails with BAD_LOAD) where a block's ``block_max`` is not exact."""
    n = pile.stress.shape[0]
    size = 1 << hooks.BLOCK_SHIFT
    for b in range(pile.block_max.shape[0]):
        m = 0.0
        for g in range(b * size, min((b + 1) * size, n)):
            if not pile.cracked[g]:
                r = pile.stress[g] / pile.thresholds[g]
                m = r if r > m else m
        if m != pile.block_max[b]:
            return np.nan, 0
    return hooks.extremal_load_hook(scale, params, pile, log)


@attrs.frozen
class CheckingExtremal(LoadingProtocol):
    """The extremal loading by a hook that reads every ``block_max`` (``reads_block_max``, the default)."""

    name = "t-checking-extremal"
    load_hook = checking_extremal


@attrs.frozen
class TopOnlyExtremal(CheckingExtremal):
    """The same hook declared as reading only the top (wrongly): it then meets the blocks' bounds."""

    name = "t-top-only-extremal"
    reads_block_max = False


# The random rules' spread (that of test_python_events.RandomWeakening, the crack hook's plain
# twin) and overshoot.
SPREAD, OVERSHOOT = 0.2, 0.05


@numba.njit(cache=True)
def random_weaken(grains, params, pile, log):  # type: ignore[no-untyped-def]
    hooks.threshold_crack(grains, params[0], pile, log)
    for g in grains:
        for e in range(pile.child_ptr[g], pile.child_ptr[g + 1]):
            c = pile.child_idx[e]
            if not pile.cracked[c]:
                u = hooks.uniform(pile)
                hooks.set_threshold(pile, log, c, pile.thresholds[c] * (1.0 - params[1] * u))


@attrs.frozen
class RandomWeakeningHook(ThresholdCrackRule):
    """``test_python_events.RandomWeakening`` as a compiled hook drawing from :func:`hooks.uniform`."""

    name = "t-random-weakening-hook"
    crack_hook = random_weaken

    def hook_parameters(self) -> tuple[float, ...]:
        return (self.alpha, SPREAD)


@attrs.frozen
class RandomOvershoot(LoadingProtocol):
    """Plain Python: extremal loading, the scale then overshot by ``1 + overshoot u``."""

    name = "t-random-overshoot"

    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        trigger = NumpyExtremal().load(state)
        if trigger >= 0:
            state.scale *= 1.0 + OVERSHOOT * float(state.stream.uniform())
        return trigger


@numba.njit(cache=True)
def random_overshoot(scale, params, pile, log):  # type: ignore[no-untyped-def]
    peak, trigger = hooks.most_loaded(pile)
    if trigger < 0:
        return 0.0, -1
    return (1.0 / peak) * (1.0 + params[0] * hooks.uniform(pile)), trigger


@attrs.frozen
class RandomOvershootHook(LoadingProtocol):
    name = "t-random-overshoot-hook"
    load_hook = random_overshoot

    def hook_parameters(self) -> tuple[float, ...]:
        return (OVERSHOOT,)


def not_jitted(grains, params, pile, log):  # type: ignore[no-untyped-def]
    pass


@numba.njit(cache=True)
def three_args(grains, params, pile):  # type: ignore[no-untyped-def]
    pass


@numba.njit(cache=True)
def scale_only(scale, params, pile, log):  # type: ignore[no-untyped-def]
    return 1.0


@numba.njit(cache=True)
def cracked_trigger(scale, params, pile, log):  # type: ignore[no-untyped-def]
    for g in range(pile.cracked.shape[0]):
        if pile.cracked[g]:
            return 1.0, g
    return hooks.extremal_load_hook(scale, params, pile, log)


@attrs.frozen
class NotJitted(ThresholdCrackRule):
    name = "t-not-jitted"
    crack_hook = not_jitted


@attrs.frozen
class ThreeArgs(ThresholdCrackRule):
    name = "t-three-args"
    crack_hook = three_args


@attrs.frozen
class ScaleOnly(LoadingProtocol):
    name = "t-scale-only"
    load_hook = scale_only


@attrs.frozen
class CrackedTrigger(LoadingProtocol):
    name = "t-cracked-trigger"
    load_hook = cracked_trigger


@attrs.frozen
class NoHook(CrackRule):
    """Declares a compiled crack() and provides no hook."""

    name = "t-no-hook"
    compiled_at_threshold = True
    compiled_crack = True
    alpha: float = 0.8
    tie_tol: float = 1e-12

    def thresholds(self, graph, rng):  # type: ignore[no-untyped-def]
        return np.ones(graph.n_grains)

    def at_threshold(self, state):  # type: ignore[no-untyped-def]
        return ~state.cracked & (state.scale * state.stress >= state.thresholds * (1 - self.tie_tol))

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        state.crack_threshold(grains, self.alpha, stream)


class Plugin:
    @gc.hookimpl
    def register_crack_rules(self) -> list:
        return [Weakening, WeakeningHook, RandomWeakening, RandomWeakeningHook, NotJitted, ThreeArgs, NoHook]

    @gc.hookimpl
    def register_loading_protocols(self) -> list:
        return [
            PushFirstColumn, PushFirstColumnHook, RandomOvershoot, RandomOvershootHook, ScaleOnly,
            CrackedTrigger, CheckingExtremal, TopOnlyExtremal,
        ]  # fmt: skip


@pytest.fixture(scope="module")
def registry() -> Registry:
    reg = Registry()
    reg.register(Plugin(), name="hooks-test")
    return reg


def _same(a: gc.Result, b: gc.Result) -> None:
    assert a.stop_reason == b.stop_reason
    for name in ("crack_time", "sizes", "sweeps", "trigger"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.force, b.force)


def _scene(**kw: Any) -> gc.Scene:
    base: dict[str, Any] = {"width": 12, "height": 10, "alpha": 0.7, "beta": 0.5, "seed": 2}
    base.update(max_avalanches=60)
    base.update(kw)
    return gc.Scene(**base)


LATTICES = [{}, {"lattice": "hard-walls"}, {"lattice": "three-children"}]


@pytest.mark.parametrize("lattice", LATTICES, ids=lambda d: d.get("lattice", "rotated-square"))
def test_a_hook_rule_gives_the_plain_python_rules_reference_run(registry: Registry, lattice: dict) -> None:
    compiled = gc.simulate(_scene(crack="t-weakening-hook", **lattice), registry=registry, strict=True)
    reference = gc.simulate(_scene(crack="t-weakening", **lattice), backend="reference", registry=registry)
    assert compiled.backend == "numba" and "python" not in compiled.update
    assert compiled.n_avalanches > 5
    _same(reference, compiled)
    # The oracle could not agree by accident: the weakening changes the paper's run.
    paper = gc.simulate(_scene(**lattice), registry=registry)
    assert not np.array_equal(paper.crack_time, compiled.crack_time)


def test_a_load_hook_that_reads_block_max_gets_every_block_exact(registry: Registry) -> None:
    """With thresholds per grain (the weakening rule) the kernel keeps upper bounds of most blocks'
    maxima. A load hook that reads ``block_max`` itself (the default declaration) sees them exact,
    and runs as the extremal loading; declared as reading only the top, it meets a bound."""
    checked = gc.simulate(_scene(crack="t-weakening-hook", loading="t-checking-extremal"), registry=registry)
    reference = gc.simulate(_scene(crack="t-weakening"), backend="reference", registry=registry)
    assert checked.backend == "numba" and checked.n_avalanches > 5
    _same(reference, checked)
    with pytest.raises(ValueError, match="t-top-only-extremal"):
        gc.simulate(_scene(crack="t-weakening-hook", loading="t-top-only-extremal"), registry=registry)


def test_a_subclass_with_a_load_hook_of_its_own_reads_every_block_max_by_default() -> None:
    """``ExtremalLoading`` declares it reads only the top; a subclass with a hook of its own does not."""

    class OwnHook(ExtremalLoading):
        name = "t-own-hook"
        load_hook = checking_extremal

    class OwnHookTopOnly(ExtremalLoading):
        name = "t-own-hook-top"
        load_hook = checking_extremal
        reads_block_max = False

    class OwnLoad(ExtremalLoading):  # plain Python: most_loaded() alone
        name = "t-own-load"

        def load(self, state):  # type: ignore[no-untyped-def]
            return super().load(state)

    assert ExtremalLoading.reads_block_max is False and LoadingProtocol.reads_block_max is True
    assert OwnHook.reads_block_max is True and OwnHookTopOnly.reads_block_max is False
    assert OwnLoad.reads_block_max is False and not OwnLoad.compiled_load


def test_a_hook_rule_on_the_reference_backend_runs_its_hook(registry: Registry) -> None:
    hooked = gc.simulate(_scene(crack="t-weakening-hook"), backend="reference", registry=registry)
    plain = gc.simulate(_scene(crack="t-weakening"), backend="reference", registry=registry)
    _same(plain, hooked)


@pytest.mark.parametrize("lattice", [{}, {"lattice": "three-children"}], ids=["rotated-square", "three"])
def test_a_load_hook_gives_the_plain_python_protocols_reference_run(
    registry: Registry, lattice: dict
) -> None:
    compiled = gc.simulate(_scene(loading="t-push-hook", **lattice), registry=registry, strict=True)
    reference = gc.simulate(_scene(loading="t-push", **lattice), backend="reference", registry=registry)
    assert "python" not in compiled.update
    _same(reference, compiled)
    paper = gc.simulate(_scene(**lattice), registry=registry)
    assert not np.array_equal(paper.crack_time, compiled.crack_time)


def test_hooks_together_and_with_a_python_component(registry: Registry) -> None:
    reference = gc.simulate(
        _scene(crack="t-weakening", loading="t-push"), backend="reference", registry=registry
    )
    both = gc.simulate(_scene(crack="t-weakening-hook", loading="t-push-hook"), registry=registry)
    _same(reference, both)
    mixed = gc.simulate(_scene(crack="t-weakening-hook", loading="t-push"), registry=registry)
    assert mixed.update.endswith("python load()")
    _same(reference, mixed)


@pytest.mark.parametrize(
    "hooked",
    [
        {"crack": "t-weakening-hook", "loading": "t-push-hook"},
        {"crack": "t-random-weakening-hook", "loading": "t-random-overshoot-hook"},  # both draw
    ],
    ids=["hooks", "hooks-drawing-uniforms"],
)
def test_a_checkpointed_hook_run_resumes_bit_for_bit(registry: Registry, tmp_path, hooked: dict) -> None:  # type: ignore[no-untyped-def]
    scene = _scene(width=14, height=12, seed=5, max_avalanches=80, **hooked)
    whole = gc.simulate(scene, registry=registry)
    run = Checkpointed(scene, registry=registry)
    run.advance(23)
    path = run.save(tmp_path / "c.h5")
    back = Checkpointed.restore(path, scene, registry=registry)
    while not back.done:
        back.advance(17)
    resumed = back.result()
    for name in ("crack_time", "sizes", "sweeps", "trigger", "force", "force_after"):
        np.testing.assert_array_equal(getattr(resumed, name), getattr(whole, name), err_msg=name)


@numba.njit(cache=True)
def _draw(pile, n):  # type: ignore[no-untyped-def]
    out = np.empty(n)
    for i in range(n):
        out[i] = hooks.uniform(pile)
    return out


def test_uniform_is_the_generators_own_sequence() -> None:
    """A hook's draws and the generator's ``random()`` from Python are one sequence, both ways."""
    state, _ = _tiny_state()
    rng = np.random.Generator(np.random.PCG64(7))
    twin = np.random.Generator(np.random.PCG64(7)).random(8)
    pile = hooks.state_pile(state, np.zeros(0), blocks=False)._replace(uniforms=hooks.uniform_source(rng))
    np.testing.assert_array_equal(_draw(pile, 3), twin[:3])
    np.testing.assert_array_equal(rng.random(2), twin[3:5])  # Python goes on where the hook stopped
    np.testing.assert_array_equal(_draw(pile, 3), twin[5:])
    rng.bit_generator.state = np.random.PCG64(7).state  # a restored state is the one drawn from
    np.testing.assert_array_equal(_draw(pile, 2), twin[:2])


def test_uniform_without_a_generator_raises() -> None:
    state, _ = _tiny_state()
    pile = hooks.state_pile(state, np.zeros(0), blocks=False)._replace(uniforms=hooks.uniform_source(None))
    with pytest.raises(ValueError, match="no generator"):
        _draw(pile, 1)


def _tiny_state():  # type: ignore[no-untyped-def]
    from granular_crack.components import build
    from granular_crack.engine.driver import initial_state

    scene = gc.Scene(width=4, height=3, alpha=0.9, beta=0.25, seed=1)
    return initial_state(scene, build(scene, Registry(load_entry_points=False)))


RANDOM = {"crack": ("random-weakening", "t-random-weakening-hook")}
RANDOM_LOAD = {"loading": ("t-random-overshoot", "t-random-overshoot-hook")}


@pytest.mark.parametrize(
    "parts",
    [RANDOM, RANDOM_LOAD, {**RANDOM, **RANDOM_LOAD}],
    ids=["crack", "load", "both"],
)
@pytest.mark.parametrize("lattice", [{}, {"lattice": "three-children"}], ids=["rotated-square", "three"])
def test_hooks_drawing_uniforms_give_their_plain_python_twins_reference_run(
    registry: Registry, parts: dict, lattice: dict
) -> None:
    plain = {field: names[0] for field, names in parts.items()}
    hooked = {field: names[1] for field, names in parts.items()}
    reference = gc.simulate(_scene(**plain, **lattice), backend="reference", registry=registry)
    compiled = gc.simulate(_scene(**hooked, **lattice), registry=registry, strict=True)
    assert "python" not in compiled.update
    assert compiled.n_avalanches > 5
    _same(reference, compiled)
    _same(reference, gc.simulate(_scene(**hooked, **lattice), backend="reference", registry=registry))
    paper = gc.simulate(_scene(**lattice), registry=registry)
    assert not np.array_equal(paper.crack_time, compiled.crack_time)


def test_a_hook_and_a_python_component_share_the_uniforms(registry: Registry) -> None:
    """A hooked crack rule and a plain-Python protocol draw alternately from one generator."""
    reference = gc.simulate(
        _scene(crack="random-weakening", loading="t-random-overshoot"), backend="reference",
        registry=registry,
    )  # fmt: skip
    mixed = gc.simulate(
        _scene(crack="t-random-weakening-hook", loading="t-random-overshoot"), registry=registry
    )
    assert mixed.update.endswith("python load()")
    _same(reference, mixed)


def test_a_user_hook_needs_no_new_kernel(registry: Registry) -> None:
    """The kernel takes a hook's address, so it is compiled (and cached) once for every hook."""
    gc.simulate(_scene(), registry=registry)
    before = list(incremental.run.signatures)
    gc.simulate(_scene(crack="t-weakening-hook", loading="t-push-hook"), registry=registry)
    assert list(incremental.run.signatures) == before


def test_the_builtin_components_declare_their_hooks() -> None:
    assert ThresholdCrackRule.crack_hook is hooks.threshold_crack_hook
    assert ExtremalLoading.load_hook is hooks.extremal_load_hook
    assert ThresholdCrackRule(alpha=0.5).hook_parameters() == (0.5,)
    assert WeakeningHook.compiled_crack and not Weakening.compiled_crack
    assert PushFirstColumnHook.compiled_load and not PushFirstColumn.compiled_load


@pytest.mark.parametrize(
    ("parts", "error", "words"),
    [
        ({"crack": "t-not-jitted"}, TypeError, ["crack rule 't-not-jitted': crack_hook", "not jitted"]),
        ({"crack": "t-three-args"}, TypeError, ["crack rule 't-three-args': crack_hook", "does not compile"]),
        (
            {"loading": "t-scale-only"},
            TypeError,
            ["loading protocol 't-scale-only': load_hook", "does not compile"],
        ),
        ({"crack": "t-no-hook"}, TypeError, ["crack rule 't-no-hook'", "no crack_hook"]),
        (
            {"loading": "t-cracked-trigger"},
            ValueError,
            ["loading protocol 't-cracked-trigger'", "intact grain"],
        ),
    ],
)
def test_bad_hooks_name_the_component(registry: Registry, parts: dict, error: type, words: list) -> None:
    with pytest.raises(error) as info:
        gc.simulate(_scene(**parts), registry=registry)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("backend", ["reference", "numba"])
@pytest.mark.parametrize("rule", [Weakening, WeakeningHook])
def test_a_threshold_weakened_out_of_range_fails_alike_in_python_and_in_a_hook(
    backend: str, rule: type
) -> None:
    """A factor 0 sets neighbours' thresholds to 0: the kernel checks what a hook wrote as the
    reference backend checks the pile after crack() (before, a 0 threshold ran on)."""
    scene = gc.Scene(
        width=8, height=8, alpha=0.8, beta=0.3, seed=1, max_avalanches=30, crack=rule(alpha=0.8, factor=0.0)
    )
    with pytest.raises(
        ComponentError, match=rf"crack rule '{rule.name}': crack\(\) wrote threshold 0.0 at grain \d+"
    ):
        gc.simulate(scene, backend=backend)


@numba.njit(cache=True)
def set_column_one(grains, params, pile, log):  # type: ignore[no-untyped-def]
    hooks.threshold_crack(grains, params[0], pile, log)
    if params[2] == 0.0:
        hooks.set_f(pile, log, 1, params[1])
    else:  # edge 5's share instead
        hooks.set_share(pile, log, 5, params[1])


@attrs.frozen
class ColumnOneHook(ThresholdCrackRule):
    """The paper's rule, then column 1's force set to ``value``, as a compiled hook only."""

    name = "t-column-one"
    value: float = -1.0
    share: bool = False  # set edge 5's share instead
    crack_hook = set_column_one

    def hook_parameters(self) -> tuple[float, ...]:
        return (self.alpha, self.value, float(self.share))


@pytest.mark.parametrize("value", [-1.0, np.nan, np.inf])
def test_a_hook_that_writes_a_bad_column_force_names_its_rule(value: float) -> None:
    """The kernel checks the columns a hook wrote, as it checks a plain-Python crack()'s
    (tests/test_python_events.py); before, -1 stopped the run as precision_limit."""
    scene = gc.Scene(width=8, height=8, alpha=0.8, beta=0.3, seed=1, max_avalanches=30,
                     crack=ColumnOneHook(alpha=0.8, value=value))  # fmt: skip
    with pytest.raises(ComponentError, match=rf"crack rule 't-column-one': crack\(\) wrote the piston force "
                       rf"f\[1\] = {value!r}; column forces must be finite and >= 0"):  # fmt: skip
        gc.simulate(scene, backend="numba")
    # A share, in float64 and in float32 (the kernel's own float32 shares are what is named)
    for precision in ("float64", "float32"):
        bad_share = attrs.evolve(
            scene, crack=ColumnOneHook(alpha=0.8, value=value, share=True), precision=precision
        )
        with pytest.raises(ComponentError, match=rf"crack\(\) wrote share\[5\] = {value!r}; shares must be"):
            gc.simulate(bad_share, backend="numba")


@numba.njit(cache=True)
def heal_parents(grains, params, pile, log):  # type: ignore[no-untyped-def]
    hooks.threshold_crack(grains, params[0], pile, log)
    for g in grains:
        for j in range(pile.parent_ptr[g], pile.parent_ptr[g + 1]):
            pile.cracked[pile.parent_idx[j]] = False  # not allowed: the kernel would not see it


@numba.njit(cache=True)
def write_stress(grains, params, pile, log):  # type: ignore[no-untyped-def]
    hooks.threshold_crack(grains, params[0], pile, log)
    pile.stress[grains[0]] = 0.0


@attrs.frozen
class HealingHook(ThresholdCrackRule):
    name = "t-healing-hook"
    crack_hook = heal_parents


@attrs.frozen
class StressHook(ThresholdCrackRule):
    name = "t-stress-hook"
    crack_hook = write_stress


@pytest.mark.parametrize("backend", ["reference", "numba"])
@pytest.mark.parametrize("rule", [HealingHook, StressHook])
def test_a_hook_that_writes_cracked_or_stress_does_not_compile(backend: str, rule: type) -> None:
    """The pile's cracked and stress are read-only views. Before, a hook that healed grains ran, and
    the compiled engine, which does not see such a write, gave another run: 19 avalanches against
    the reference backend's 27 (this scene)."""
    scene = gc.Scene(width=8, height=8, alpha=0.8, beta=0.3, seed=1, max_avalanches=30, crack=rule(alpha=0.8))
    with pytest.raises(
        TypeError, match=rf"crack rule '{rule.name}': crack_hook .* does not compile .*readonly"
    ):
        gc.simulate(scene, backend=backend)


@numba.njit(cache=True)
def zero_share(grains, params, pile, log):  # type: ignore[no-untyped-def]
    hooks.threshold_crack(grains, params[0], pile, log)
    hooks.set_share(pile, log, 5, 0.0)  # a split that is not (q, 1 - q)


@attrs.frozen
class ZeroShareHook(ThresholdCrackRule):
    name = "t-zero-share"
    crack_hook = zero_share


@pytest.mark.parametrize("lattice", ["rotated-square", "hard-walls"])
def test_a_hook_that_writes_any_split_runs_right_on_square_rows(lattice: str) -> None:
    """On the paper's lattice a hook's split that is not (q, 1 - q) switched the rows to band rows
    that the run had no shares for (the square-only kernel, an empty in_share): the field was
    wrong (check_every read a stress of 3e-307) and the run differed from the reference's."""
    if lattice != "rotated-square":
        pytest.importorskip("granular_crack_geometry")
    scene = gc.Scene(width=8, height=10, alpha=0.9, beta=0.3, seed=1, max_avalanches=40, lattice=lattice,
                     crack=ZeroShareHook(alpha=0.9))  # fmt: skip
    fast, oracle = gc.simulate(scene, backend="numba"), gc.simulate(scene, backend="reference")
    np.testing.assert_array_equal(fast.crack_time, oracle.crack_time)
    np.testing.assert_array_equal(fast.force, oracle.force)
    assert gc.simulate(attrs.evolve(scene, check_every=1)).n_avalanches == fast.n_avalanches


@pytest.mark.parametrize("lattice", ["rotated-square", "hard-walls"])
def test_a_split_a_hook_wrote_survives_a_chunked_float32_run(lattice: str) -> None:
    """A float32 run set every two-way split to (q, 1 - q) in float32 each time it was entered, a
    chunked or resumed one too (each chunk starts from the state the last left, as a restored
    checkpoint does): the split the hook had written was lost, and the run differed from the
    whole one in every column."""
    if lattice != "rotated-square":
        pytest.importorskip("granular_crack_geometry")
    scene = gc.Scene(width=8, height=10, alpha=0.9, beta=0.3, seed=1, max_avalanches=40, lattice=lattice,
                     crack=ZeroShareHook(alpha=0.9), precision="float32")  # fmt: skip
    whole = gc.simulate(scene)
    run = Checkpointed(scene)
    while not run.done:
        run.advance(5)
    chunked = run.result()
    for name in ("crack_time", "sizes", "sweeps", "trigger", "force", "force_after"):
        np.testing.assert_array_equal(getattr(chunked, name), getattr(whole, name), err_msg=name)


@numba.njit(cache=True)
def nan_and_no_scale(scale, params, pile, log):  # type: ignore[no-untyped-def]
    hooks.set_threshold(pile, log, 0, np.nan)
    _, trigger = hooks.most_loaded(pile)
    return 0.0 * params[0], trigger


@attrs.frozen
class NanAndNoScaleHook(LoadingProtocol):
    """A load hook that writes a NaN threshold and returns a scale of 0: two faults at once."""

    name = "t-nan-and-no-scale"
    load_hook = nan_and_no_scale

    def hook_parameters(self) -> tuple[float, ...]:
        return (1.0,)


@pytest.mark.parametrize("backend", ["reference", "numba"])
def test_a_load_hook_with_two_faults_is_named_for_the_same_one_on_every_backend(backend: str) -> None:
    """The hook's (scale, trigger) first, then what it wrote, as the reference backend checks them."""
    scene = gc.Scene(
        width=8, height=8, alpha=0.8, beta=0.3, seed=1, max_avalanches=5, loading=NanAndNoScaleHook()
    )
    with pytest.raises(
        ComponentError, match=r"'t-nan-and-no-scale': load_hook returned scale 0.0 and trigger"
    ):
        gc.simulate(scene, backend=backend)


@numba.njit(cache=True)
def trigger_minus_two(scale, params, pile, log):  # type: ignore[no-untyped-def]
    return 1.0, -2


@attrs.frozen
class MinusTwoHook(LoadingProtocol):
    """A load hook that returns trigger -2: neither a grain nor -1 (no load)."""

    name = "t-minus-two"
    load_hook = trigger_minus_two


@pytest.mark.parametrize("backend", ["reference", "numba"])
def test_a_load_hook_trigger_below_minus_one_fails_alike_on_every_backend(backend: str) -> None:
    """Before, the compiled engine took -2 for no load and stopped (no_load), and the reference
    backend raised, naming load() instead of the hook."""
    scene = gc.Scene(width=8, height=8, alpha=0.8, beta=0.3, seed=1, max_avalanches=5, loading=MinusTwoHook())
    with pytest.raises(ComponentError, match=r"'t-minus-two': load_hook returned scale 1.0 and trigger -2; "):
        gc.simulate(scene, backend=backend)
