"""Plain-Python crack rules and loading protocols on the compiled engine (issue 11).

The compiled engine keeps the field for every component and calls a plain
``crack()`` or ``load()`` at its events; the reference backend (docs/model.md,
the oracle) runs the same components through their Python methods after
recomputing the whole field every sweep. Both must give the same run, bit for
bit in crack times, sizes and sweeps, for rules that draw random numbers and
write any of the state's arrays, and a checkpointed run must resume exactly.
"""

from __future__ import annotations

import re
import warnings
from types import SimpleNamespace

import attrs
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import granular_crack as gc
from granular_crack import io
from granular_crack.crack import ThresholdCrackRule
from granular_crack.engine import BackendFallbackError, BackendFallbackWarning, PrecisionLimitWarning
from granular_crack.engine.checkpoint import Checkpointed
from granular_crack.engine.state import PileState, Recorded
from granular_crack.errors import ComponentError
from granular_crack.lattice import RotatedSquareLattice
from granular_crack.loading import ExtremalLoading, LoadingProtocol
from granular_crack.registry import Registry
from granular_crack.testing import scenes


@attrs.frozen
class RandomWeakening(ThresholdCrackRule):
    """super().crack(), then the intact children's thresholds drop by a random factor."""

    name = "random-weakening"

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        g = state.graph
        for grain in grains.tolist():
            kids = g.child_idx[g.child_ptr[grain] : g.child_ptr[grain + 1]]
            kids = kids[~state.cracked[kids]]
            state.thresholds[kids] *= 1.0 - 0.2 * stream.uniform(len(kids))


@attrs.frozen
class NoReroute(ThresholdCrackRule):
    """Only ``f -> alpha f``, written out in Python (no reroute)."""

    name = "no-reroute"

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        for g in grains.tolist():
            state.f[state.graph.column[g]] *= self.alpha


@attrs.frozen
class Contagious(ThresholdCrackRule):
    """A crack also breaks each intact child with probability 0.3 (writes ``cracked``)."""

    name = "contagious"

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        g = state.graph
        for grain in grains.tolist():
            kids = g.child_idx[g.child_ptr[grain] : g.child_ptr[grain + 1]]
            for c, u in zip(kids.tolist(), stream.uniform(len(kids)).tolist(), strict=True):
                if u < 0.3:
                    state.cracked[c] = True


@attrs.frozen
class LopsidedSplits(ThresholdCrackRule):
    """After the paper's rule, a cracked grain's intact parents keep only half their left share.

    The splits are then no longer ``(q, 1 - q)``, which the square rows rely on.
    """

    name = "lopsided"

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        g = state.graph
        for grain in grains.tolist():
            for p in g.parent_idx[g.parent_ptr[grain] : g.parent_ptr[grain + 1]].tolist():
                if not state.cracked[p] and g.child_ptr[p + 1] > g.child_ptr[p]:
                    state.share[g.child_ptr[p]] *= 0.5


@attrs.frozen
class StressWriter(ThresholdCrackRule):
    """The paper's rule, and crack() then zeroes the whole stress field.

    The field is a function of ``f`` and the shares: both backends recompute it
    whole after such a write, which the write therefore does not survive. (An
    incremental update alone would heal only the grains below the cracks.)
    """

    name = "stress-writer"

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        state.stress[:] = 0.0


@attrs.frozen
class Ageing(ThresholdCrackRule):
    """The paper's rule, then every threshold changes by a random -0.1 to +0.1 % (a whole-array write)."""

    name = "ageing"

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        state.thresholds *= 0.999 + 0.002 * stream.uniform(state.thresholds.shape[0])


@attrs.frozen
class Creep(ExtremalLoading):
    """Every column's force grows by a random 1 % (a write of the whole ``f``), then the extremal step."""

    name = "creep"

    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        np.multiply(state.f, 1.0 + 0.01 * state.stream.uniform(state.f.shape[0]), out=state.f)
        return super().load(state)


@attrs.frozen
class NumpyExtremal(LoadingProtocol):
    """The extremal loading again, in NumPy."""

    name = "numpy-extremal"

    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        ratio = np.where(state.cracked, 0.0, state.stress / state.thresholds)
        trigger = int(np.argmax(ratio))
        if not ratio[trigger] > 0.0:
            return -1
        state.scale = float(1.0 / ratio[trigger])
        return trigger


@attrs.frozen
class Overshoot(LoadingProtocol):
    """Extremal, then a random overshoot of up to 5 %, and a random column's force doubled first."""

    name = "overshoot"

    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        k = int(state.stream.uniform() * state.f.shape[0])
        state.f[k] *= 2.0
        ratio = np.where(state.cracked, 0.0, state.stress / state.thresholds)
        trigger = int(np.argmax(ratio))
        if not ratio[trigger] > 0.0:
            return -1
        # The field is stale here (f changed): the protocol sees what the reference backend shows it.
        state.scale = float(1.0 / ratio[trigger]) * (1.0 + 0.05 * float(state.stream.uniform()))
        return trigger


#: (fast, NumPy) answers of most_loaded() that differed, in CheckedExtremal's load() calls.
MOST_LOADED_MISMATCHES: list[tuple[tuple[float, int], tuple[float, int]]] = []


@attrs.frozen
class CheckedExtremal(ExtremalLoading):
    """The extremal loading through super().load(), checking state.most_loaded() against NumPy first."""

    name = "checked-extremal"

    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        fast, numpy = state.most_loaded(), PileState.most_loaded(state)
        if fast != numpy:
            MOST_LOADED_MISMATCHES.append((fast, numpy))
        return super().load(state)


@attrs.frozen
class Strengthening(ExtremalLoading):
    """Before each step, the most loaded grain's threshold goes up by half; then the extremal loading.

    Its most_loaded() after the write must not come from the kernel's max structure, which no
    longer matches the thresholds.
    """

    name = "strengthening"

    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        _, grain = state.most_loaded()
        if grain >= 0:
            state.thresholds[grain] *= 1.5
        return super().load(state)


@attrs.frozen
class Fatigue(ThresholdCrackRule):
    """Its own at_threshold(): a grain below a cracked parent cracks at 90 % of its threshold."""

    name = "fatigue"

    def at_threshold(self, state):  # type: ignore[no-untyped-def]
        g = state.graph
        parent_of_edge = np.repeat(np.arange(g.n_grains), np.diff(g.child_ptr))
        below = np.zeros(g.n_grains, dtype=bool)
        below[g.child_idx[state.cracked[parent_of_edge]]] = True
        limit = state.thresholds * np.where(below, 0.9, 1.0 - self.tie_tol)
        return ~state.cracked & (state.scale * state.stress >= limit)


@attrs.frozen
class Stubborn(ThresholdCrackRule):
    """Its own at_threshold(): a grain cracks at 105 % of its threshold, but a trigger cracks anyway.

    The loading brings the trigger only to its threshold, so the test never marks it: the engine
    must add it on an avalanche's first sweep, as the reference backend does.
    """

    name = "stubborn"

    def at_threshold(self, state):  # type: ignore[no-untyped-def]
        return ~state.cracked & (state.scale * state.stress >= 1.05 * state.thresholds)


@attrs.frozen
class RandomPick(ThresholdCrackRule):
    """Its own select(): one grain at threshold drawn at random per sweep; crack() stays compiled."""

    name = "random-pick"

    def select(self, state, grains, stream):  # type: ignore[no-untyped-def]
        if len(grains) < 2:
            return grains
        j = int(stream.uniform() * len(grains))
        return grains[j : j + 1]


@attrs.frozen
class PickTwo(RandomWeakening):
    """Its own select(): two grains at threshold drawn at random crack per sweep; a Python crack()."""

    name = "pick-two"

    def select(self, state, grains, stream):  # type: ignore[no-untyped-def]
        k = len(grains)
        if k <= 2:
            return grains
        u = stream.uniform(2)
        i, j = int(u[0] * k), int(u[1] * (k - 1))
        return np.sort(grains[[i, j + (j >= i)]])


class Plugin:
    @gc.hookimpl
    def register_crack_rules(self) -> list:
        rules = [RandomWeakening, NoReroute, Contagious, LopsidedSplits, StressWriter, Ageing]
        return [*rules, Fatigue, Stubborn, RandomPick, PickTwo]

    @gc.hookimpl
    def register_loading_protocols(self) -> list:
        return [NumpyExtremal, Overshoot, CheckedExtremal, Strengthening, Creep]


@pytest.fixture(scope="module")
def registry() -> Registry:
    reg = Registry()
    reg.register(Plugin(), name="python-events")
    return reg


def _runs(scene: gc.Scene, registry: Registry) -> tuple[gc.Result, gc.Result]:
    with warnings.catch_warnings():
        warnings.simplefilter("error", BackendFallbackWarning)
        compiled = gc.simulate(scene, registry=registry)
    reference = gc.simulate(scene, backend="reference", registry=registry)
    return reference, compiled


def _same(a: gc.Result, b: gc.Result) -> None:
    assert a.stop_reason == b.stop_reason
    for name in ("crack_time", "sizes", "sweeps", "trigger"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.force, b.force)


LATTICES = [
    {},
    {"lattice": "hard-walls"},
    {"lattice": "three-children"},
]
COMPONENTS = [
    {"crack": "random-weakening"},
    {"crack": "no-reroute"},
    {"crack": "contagious"},
    {"crack": "lopsided"},
    {"crack": "stress-writer"},
    {"crack": "ageing"},
    {"loading": "numpy-extremal"},
    {"loading": "overshoot"},
    {"loading": "uniform-additive"},
    {"loading": "checked-extremal"},
    {"loading": "strengthening"},
    {"loading": "creep"},
    {"crack": "random-weakening", "loading": "checked-extremal"},
    {"crack": "random-weakening", "loading": "overshoot"},
    {"crack": "random-weakening", "crack_params": {"schedule": "sequential"}},
    {"crack": "contagious", "crack_params": {"schedule": "random"}},
    {"crack": "fatigue"},
    {"crack": "stubborn"},
    {"crack": "random-pick"},
    {"crack": "pick-two"},
    # Its own select() ignores the schedule: the kernel must not pick among what it chose.
    {"crack": "pick-two", "crack_params": {"schedule": "sequential"}},
    {"crack": "fatigue", "loading": "overshoot"},
]


@pytest.mark.parametrize("lattice", LATTICES, ids=lambda d: d.get("lattice", "rotated-square"))
@pytest.mark.parametrize("parts", COMPONENTS, ids=lambda d: "+".join(map(str, d.values())))
@pytest.mark.parametrize("seed", [1])
def test_python_components_give_the_reference_run(
    registry: Registry, lattice: dict, parts: dict, seed: int
) -> None:
    scene = gc.Scene(
        width=12, height=10, alpha=0.7, beta=0.5, seed=seed, max_avalanches=60, **lattice, **parts
    )
    reference, compiled = _runs(scene, registry)
    assert compiled.backend == "numba" and reference.backend == "reference"
    assert compiled.n_avalanches > 5
    _same(reference, compiled)


def test_the_python_rules_are_not_the_papers(registry: Registry) -> None:
    """The equality above could not hold by accident: each rule changes the run."""
    scene = gc.Scene(width=12, height=10, alpha=0.7, beta=0.5, seed=1, max_avalanches=60)
    paper = gc.simulate(scene, registry=registry)
    same_as_paper = (
        {"loading": "numpy-extremal"},
        {"loading": "checked-extremal"},
        {"crack": "stress-writer"},
    )
    for parts in COMPONENTS:
        if parts in same_as_paper or "crack_params" in parts:
            continue
        other = gc.simulate(attrs.evolve(scene, **parts), registry=registry)
        assert not np.array_equal(other.crack_time, paper.crack_time), parts
    for parts in same_as_paper:  # the paper's model written again; a stress write is recomputed away
        _same(paper, gc.simulate(attrs.evolve(scene, **parts), registry=registry))


@pytest.mark.parametrize("lattice", LATTICES, ids=lambda d: d.get("lattice", "rotated-square"))
@pytest.mark.parametrize("crack", ["threshold", "random-weakening"])
def test_most_loaded_reads_the_kernels_max_structure_with_numpys_answer(
    registry: Registry, monkeypatch, lattice: dict, crack: str
) -> None:  # type: ignore[no-untyped-def]
    # Inside a plain-Python load() on the compiled engine, state.most_loaded() comes from the
    # kernel's max structure (hooks.most_loaded, counted here), with NumPy's answer every time;
    # the reference backend's state never reads it. Per-grain thresholds with random-weakening.
    from granular_crack import hooks

    calls = []
    compiled_most_loaded = hooks.most_loaded
    monkeypatch.setattr(hooks, "most_loaded", lambda pile: calls.append(1) or compiled_most_loaded(pile))
    MOST_LOADED_MISMATCHES.clear()
    scene = gc.Scene(
        width=16, height=12, alpha=0.7, beta=0.5, seed=3, max_avalanches=25, loading="checked-extremal",
        crack=crack, **lattice,
    )  # fmt: skip
    reference, compiled = _runs(scene, registry)
    _same(reference, compiled)
    # Twice per loading step (the check, then super().load()), and no step after the last avalanche.
    assert compiled.stop_reason == "max_avalanches"
    assert len(calls) == 2 * compiled.n_avalanches
    assert MOST_LOADED_MISMATCHES == []
    calls.clear()
    gc.simulate(scene, registry=registry, backend="reference")
    assert calls == [] and MOST_LOADED_MISMATCHES == []


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 5000),
    seed=st.integers(0, 2**32 - 1),
    levels=st.integers(1, 6),
    thresholds=st.sampled_from(["one", "power of two", "per grain"]),
    cracked_fraction=st.sampled_from([0.0, 0.3, 0.9, 1.0]),
)
def test_the_max_structures_most_loaded_is_numpys_with_ties(
    n: int, seed: int, levels: int, thresholds: str, cracked_fraction: float
) -> None:
    # What RecordedState.most_loaded reads (hooks.most_loaded over incremental.blocks, with the
    # uniform power-of-two shortcut where it applies) against PileState.most_loaded's argmax:
    # few distinct stress levels make ties, within blocks and across superblocks (2048 grains).
    from granular_crack import hooks
    from granular_crack._kernels import incremental

    rng = np.random.default_rng(seed)
    stress = rng.integers(0, levels + 1, n) / levels
    thr = {
        "one": np.ones(n),
        "power of two": np.full(n, 0.25),
        "per grain": rng.choice([0.5, 0.75, 1.0], n),
    }[thresholds]
    cracked = rng.random(n) < cracked_fraction
    inv = incremental.uniform_inverse(thr)
    assert inv > 0.0 or thresholds == "per grain"  # the shortcut's path is the one tested
    blocks = incremental.blocks(stress, thr, cracked, inv)
    none = np.zeros(0, dtype=np.int64)
    pile = hooks.Pile(
        none, none, none, none, none, none, np.zeros(1), np.zeros(0), thr, cracked, stress,
        np.zeros(0), blocks.bmax, blocks.smax, np.zeros(2, dtype=np.int64),
    )  # fmt: skip
    peak, grain = hooks.most_loaded(pile)
    fast = (float(peak), int(grain)) if grain >= 0 and peak > 0.0 else (0.0, -1)
    numpy = PileState.most_loaded(SimpleNamespace(stress=stress, thresholds=thr, cracked=cracked))  # type: ignore[arg-type]
    assert fast == numpy


def test_most_loaded_after_a_write_is_numpys() -> None:
    # A protocol that writes a threshold, the stress or a cracked flag before asking gets the
    # answer for what it wrote, not the kernel's stale max structure (NumPy's, then).
    scene = gc.Scene(width=8, height=6, alpha=0.7, beta=0.5, seed=1, max_avalanches=5)
    seen = []

    @attrs.frozen
    class Writes(ExtremalLoading):
        name = "writes"

        def load(self, state) -> int:  # type: ignore[no-untyped-def]
            before = state.most_loaded()
            _, grain = before
            for name, value in (("thresholds", 4.0), ("stress", 0.0), ("cracked", True)):
                getattr(state, name)[grain] = value
                seen.append((name, before, state.most_loaded(), PileState.most_loaded(state)))
                state.stress[grain] = state.stress[grain]  # all three written from here on
            return super().load(state)

    result = gc.simulate(attrs.evolve(scene, loading=Writes()))
    assert result.backend == "numba" and len(seen) >= 3
    for name, _, after, numpy in seen:
        assert after == numpy, name
    assert seen[0][2] != seen[0][1]  # the write moved the answer: a stale read would be caught


@pytest.mark.parametrize(
    "parts",
    [{"crack": "random-weakening", "loading": "overshoot"}, {"crack": "contagious"}, {"crack": "pick-two"}],
)
def test_a_checkpointed_python_run_resumes_bit_for_bit(registry: Registry, tmp_path, parts: dict) -> None:  # type: ignore[no-untyped-def]
    scene = gc.Scene(width=14, height=12, alpha=0.8, beta=0.4, seed=5, max_avalanches=80, **parts)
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


def test_components_declare_what_the_kernels_run() -> None:
    class OwnCrack(ThresholdCrackRule):
        def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
            super().crack(state, grains, stream)

    class OwnTest(ThresholdCrackRule):
        def at_threshold(self, state):  # type: ignore[no-untyped-def]
            return super().at_threshold(state)

    class Declared(ThresholdCrackRule):
        compiled_crack = True

        def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
            super().crack(state, grains, stream)

    class OwnLoad(ExtremalLoading):
        def load(self, state) -> int:  # type: ignore[no-untyped-def]
            return super().load(state)

    assert ThresholdCrackRule.compiled_crack and ThresholdCrackRule.compiled_at_threshold
    assert not OwnCrack.compiled_crack and OwnCrack.compiled_at_threshold
    assert OwnTest.compiled_crack and not OwnTest.compiled_at_threshold
    assert Declared.compiled_crack
    assert ExtremalLoading.compiled_load and not OwnLoad.compiled_load
    assert not OwnLoad().compiled


def test_a_random_select_calls_resume_alike_over_variate_refills(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A refill of the variates in the middle of a sweep must not ask for the test again.

    Blocks of 8 variates make the compiled crack hook stop for a refill (NEED_VARIATES) every few
    sweeps; each extra call of a select() that draws would shift the run's stream.
    """
    from granular_crack.engine.stream import VariateStream

    calls = {"reference": 0, "numba": 0}
    backend = ["reference"]
    select = RandomPick.select

    def counted(self, state, grains, stream):  # type: ignore[no-untyped-def]
        calls[backend[0]] += 1
        return select(self, state, grains, stream)

    monkeypatch.setattr(VariateStream.__init__, "__defaults__", (8,))
    rule = RandomPick(alpha=0.8)
    monkeypatch.setattr(RandomPick, "select", counted)
    scene = gc.Scene(width=12, height=12, alpha=0.8, beta=0.3, seed=2, max_avalanches=60, crack=rule)
    reference = gc.simulate(scene, backend="reference")
    backend[0] = "numba"
    compiled = gc.simulate(scene, strict=True)
    assert compiled.update == "square, python at_threshold()/select()"
    assert calls["numba"] == calls["reference"] > 100
    _same(reference, compiled)


def test_a_rule_with_its_own_threshold_test_runs_compiled_even_strict(registry: Registry) -> None:
    scene = gc.Scene(width=8, height=8, alpha=0.9, beta=0.3, max_avalanches=5, crack="fatigue")
    result = gc.simulate(scene, registry=registry, strict=True)
    assert result.backend == "numba" and result.update == "square, python at_threshold()/select()"


def test_strict_makes_a_fallback_an_error(registry: Registry, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    # No component is refused by the compiled engine today; the fallback stays for one that is.
    from granular_crack.engine import numba_backend

    monkeypatch.setattr(numba_backend, "supports", lambda crack, loading: f"crack rule {crack.name!r} is odd")
    scene = gc.Scene(width=8, height=8, alpha=0.9, beta=0.3, max_avalanches=5, crack="fatigue")
    with pytest.raises(BackendFallbackError, match="strict=True: backend='numba' cannot run this scene"):
        gc.simulate(scene, registry=registry, strict=True)
    with pytest.warns(BackendFallbackWarning, match="crack rule 'fatigue' is odd"):
        assert gc.simulate(scene, registry=registry).backend == "reference"
    assert gc.simulate(scene, registry=registry, backend="reference", strict=True).backend == "reference"


@attrs.frozen
class BadTest(ThresholdCrackRule):
    """A threshold test or update order that breaks the contract in the way ``how`` names."""

    name = "bad-test"
    how: str = "shape"

    def at_threshold(self, state):  # type: ignore[no-untyped-def]
        at = super().at_threshold(state)
        if self.how == "shape":
            return at[:-1]
        if self.how == "cracked":
            return at | state.cracked
        if self.how == "writes":
            state.thresholds[0] *= 2.0
        if self.how == "none-mask":
            return None
        return at

    def select(self, state, grains, stream):  # type: ignore[no-untyped-def]
        if self.how == "none":
            return grains[:0]
        if self.how == "twice":
            return np.concatenate([grains, grains[:1]])
        if self.how == "stranger":
            return np.setdiff1d(np.arange(state.graph.n_grains), grains)[:1]
        if self.how == "float":
            return grains.astype(float)
        if self.how == "int":
            return int(grains[0])
        if self.how == "huge":
            return np.array([2**64 - 1], dtype=np.uint64)
        return grains


@pytest.mark.parametrize("backend", ["reference", "numba"])
@pytest.mark.parametrize(
    ("how", "message"),
    [
        (
            "shape",
            r"at_threshold\(\) returned an array of dtype bool and shape \(79,\); it must return a "
            r"boolean mask of shape \(80,\)",
        ),
        ("cracked", r"at_threshold\(\) marked grain \d+, which is cracked"),
        ("none", r"select\(\) returned no grain; it must return some of the \d+ grains at threshold"),
        ("twice", r"select\(\) returned a grain twice"),
        ("stranger", r"select\(\) returned grain \d+, which is not at threshold"),
        ("float", r"select\(\) returned an array of dtype float64 and shape"),
        ("int", r"select\(\) returned \d+ \(int\); it must return grain numbers, a 1-d integer array"),
        ("huge", rf"select\(\) returned grain {2**64 - 1}, which is not at threshold"),
        ("none-mask", r"at_threshold\(\) returned None \(NoneType\); it must return a boolean mask"),
    ],
)
def test_a_broken_threshold_test_fails_alike_on_every_backend(backend: str, how: str, message: str) -> None:
    scene = gc.Scene(
        width=8, height=10, alpha=0.9, beta=0.3, max_avalanches=40, crack=BadTest(alpha=0.9, how=how)
    )
    with pytest.raises(ValueError, match=r"crack rule 'bad-test': " + message):
        gc.simulate(scene, backend=backend)


def test_a_threshold_test_that_writes_the_pile_is_refused() -> None:
    scene = gc.Scene(
        width=8, height=10, alpha=0.9, beta=0.3, max_avalanches=5, crack=BadTest(alpha=0.9, how="writes")
    )
    with pytest.raises(ValueError, match=r"at_threshold\(\) or select\(\) wrote the pile's thresholds"):
        gc.simulate(scene)


@attrs.frozen
class ScaleWriter(ThresholdCrackRule):
    """Changes ``state.scale`` in the method ``where`` names (only ``load()`` may)."""

    name = "scale-writer"
    where: str = "crack"

    def at_threshold(self, state):  # type: ignore[no-untyped-def]
        at = super().at_threshold(state)
        if self.where == "at_threshold" and state.cracked.any():
            state.scale *= 1.5
        return at

    def select(self, state, grains, stream):  # type: ignore[no-untyped-def]
        if self.where == "select":
            state.scale = 2.0 * state.scale
        return grains

    def crack(self, state, grains, stream):  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        if self.where == "crack":
            state.scale = float(state.scale) * 0.5


@pytest.mark.parametrize("backend", ["reference", "numba"])
@pytest.mark.parametrize("where", ["at_threshold", "select", "crack"])
def test_a_crack_rule_that_sets_the_scale_fails_alike_on_every_backend(backend: str, where: str) -> None:
    """Before, the backends read the changed scale at different times: 7 avalanches against 8."""
    scene = gc.Scene(
        width=8, height=10, alpha=0.9, beta=0.3, max_avalanches=40, crack=ScaleWriter(alpha=0.9, where=where)
    )
    with pytest.raises(ValueError, match=rf"crack rule 'scale-writer': {where}\(\) set state.scale from "):
        gc.simulate(scene, backend=backend)


@attrs.frozen
class BadScale(ExtremalLoading):
    """The extremal loading, then ``state.scale = value``."""

    name = "bad-scale"
    value: object = 0.0

    def load(self, state):  # type: ignore[no-untyped-def]
        trigger = super().load(state)
        state.scale = self.value
        return trigger


@pytest.mark.parametrize("backend", ["reference", "numba"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf"), "1.0", True])
def test_a_load_that_leaves_a_bad_scale_fails_alike_on_every_backend(backend: str, value: object) -> None:
    """Before, 0 divided by zero in the compiled engine and NaN ran on both, recording NaN forces."""
    base = {"width": 8, "height": 10, "alpha": 0.9, "beta": 0.3, "max_avalanches": 40}
    scene = gc.Scene(**base, loading=BadScale(value=value))
    with pytest.raises(ValueError, match=r"loading protocol 'bad-scale': load\(\) set state.scale = "):
        gc.simulate(scene, backend=backend)
    # A NumPy float is a number too: the run goes on (the scale of 3 cracks all in the first avalanches).
    ok = gc.Scene(**base, loading=BadScale(value=np.float32(3)))
    result = gc.simulate(ok, backend=backend)
    assert result.stop_reason == "all_cracked" and np.isfinite(result.force).all()


def _recorded(n: int = 6) -> Recorded:
    return Recorded.wrap(np.zeros(n))


@pytest.mark.parametrize(
    ("write", "expected"),
    [
        (lambda a: a.__setitem__(2, 1.0), [2]),
        (lambda a: a.__setitem__(-1, 1.0), [5]),
        (lambda a: a.__setitem__(slice(1, 3), 1.0), [1, 2]),
        (lambda a: a.__setitem__(np.array([4, 0]), 1.0), [0, 4]),
        (lambda a: a.__setitem__(np.array([-1, 0]), 1.0), [0, 5]),  # wrapped as NumPy does
        (lambda a: a.__setitem__(np.array([[3], [-2]], dtype=np.int32), 1.0), [3, 4]),
        (lambda a: a.__setitem__(np.array([2], dtype=np.uint8), 1.0), [2]),
        (lambda a: a.__setitem__([1, -1], 1.0), [1, 5]),
        (lambda a: a.__setitem__(np.arange(6) > 3, 1.0), [4, 5]),
        (lambda a: a.__setitem__(np.array([-1, 2]), 1.0), [2, 5]),  # a few: wrapped in Python
        (lambda a: a.__setitem__(np.tile(np.array([-1, 2]), 20), 1.0), [2, 5]),  # many: by NumPy
        (lambda a: a.note(np.array([7, -7])), [1, 5]),  # noted by hand: never out of range
        (lambda a: np.multiply.at(a, np.array([3]), 2.0), [3]),
        (lambda a: a.put([1], [2.0]), [1]),
        (lambda a: a.put(np.array([7], dtype=np.uint32), [2.0], mode="wrap"), [1]),
        (lambda a: a.put(np.array([-7, 9]), [2.0], mode="clip"), [0, 5]),
        (lambda a: np.put(a, np.array([8]), 2.0, mode="wrap"), [2]),
        (lambda a: np.put(a, [-1], 2.0), [5]),
        # Before, these went unseen (the field was silently stale on the compiled engine).
        (lambda a: a.flat.__setitem__(3, 2.0), [3]),
        (lambda a: a.flat.__setitem__([0, -1], 2.0), [0, 5]),
    ],
)
def test_recorded_arrays_note_the_entries_written(write, expected) -> None:  # type: ignore[no-untyped-def]
    a = _recorded()
    write(a)
    idx, whole = a.take_log()
    assert not whole
    assert sorted(set(np.asarray(idx).tolist())) == expected
    assert a.take_log() == (None, False)  # taking the log empties it


@pytest.mark.parametrize(
    "write",
    [
        lambda a: a.__iadd__(1.0),
        lambda a: np.multiply(a, 2.0, out=a),
        lambda a: a.fill(3.0),
        lambda a: np.copyto(a, 1.0),
        lambda a: a[1:4].__setitem__(0, 1.0),  # through a slice: every entry
        # Before, these went unseen (the field was silently stale on the compiled engine).
        lambda a: a.partition(2),
        lambda a: a[1:].partition(2),
        lambda a: np.put_along_axis(a, np.array([1]), 2.0, axis=0),
        lambda a: a[1:].flat.__setitem__(0, 1.0),
    ],
)
def test_recorded_arrays_note_whole_writes(write) -> None:  # type: ignore[no-untyped-def]
    a = _recorded()
    a[...] = np.arange(6.0)[::-1]  # not sorted: partition moves entries
    a.take_log()
    write(a)
    assert a.take_log()[1]


def test_a_recorded_arrays_flat_reads_as_numpys() -> None:
    a = _recorded()
    a[...] = np.arange(6.0)
    assert a.flat[2] == 2.0 and list(a.flat) == list(range(6)) and len(a.flat) == 6
    assert np.array_equal(np.asarray(a.flat), np.arange(6.0))
    # The rest of numpy.flatiter (a first version had only indexing: copy() and next() failed).
    assert np.array_equal(a.flat.copy(), np.arange(6.0)) and next(a.flat) == 0.0
    assert a.flat.base is not None and a.flat.index == 0
    assert a.take_log()[1]  # the setup's write (every entry); the reads note nothing more
    assert a.take_log() == (None, False)
    a.flat = 3.0  # assigned whole, as NumPy does
    assert a.take_log()[1] and (np.asarray(a) == 3.0).all()


def test_a_reused_index_array_does_not_change_the_log() -> None:
    a = _recorded()
    idx = np.array([1, 2])
    a[idx] = 7.0
    idx[:] = 4  # the rule reuses its array: the log keeps what was written
    logged, whole = a.take_log()
    assert not whole and sorted(np.asarray(logged).tolist()) == [1, 2]


def test_super_crack_refills_the_variates_it_needs() -> None:
    """RecordedState.crack_threshold with the stream drained: it refills, as the oracle does."""
    from granular_crack.components import build
    from granular_crack.engine import initial_state
    from granular_crack.engine.state import RecordedState, crack_threshold

    scene = gc.Scene(width=8, height=6, alpha=0.7, beta=0.5, seed=3, max_avalanches=5)
    grains = np.array([9, 10, 20], dtype=np.int64)
    runs = []
    for compiled in (True, False):
        state, stream = initial_state(scene, build(scene))
        stream.pos = len(stream.buffer)  # no variate left: the first reroute must refill
        state.cracked[grains] = True
        if compiled:
            view = RecordedState(state, stream)
            view.crack_threshold(grains, 0.7, stream)
            cols, _ = view.f.take_log()  # type: ignore[attr-defined]
            edges, _ = view.share.take_log()  # type: ignore[attr-defined]
            assert sorted(set(cols.tolist())) == sorted(set(state.graph.column[grains].tolist()))
            assert edges is not None and edges.size > 0
        else:
            crack_threshold(state, grains, 0.7, stream)
        runs.append((state.f.copy(), state.share.copy(), stream.pos, stream.buffer.copy()))
    (f1, s1, p1, b1), (f2, s2, p2, b2) = runs
    assert p1 == p2 > 0 and np.array_equal(b1, b2)
    assert np.array_equal(f1, f2) and np.array_equal(s1, s2)


def test_threshold_crack_logged_changes_nothing_without_the_variates() -> None:
    from granular_crack._kernels.incremental import threshold_crack_logged, threshold_crack_need
    from granular_crack.lattice import RotatedSquareLattice

    g = RotatedSquareLattice(width=6, height=4).graph()
    share = np.full(g.child_idx.shape[0], 0.5)
    f = np.ones(g.n_columns)
    cracked = np.zeros(24, dtype=np.bool_)
    grains = np.array([7, 8], dtype=np.int64)
    cracked[grains] = True
    need, _ = threshold_crack_need(grains, g.parent_ptr, g.parent_idx, g.child_ptr)
    args = (g.child_ptr, g.child_idx, g.parent_ptr, g.parent_idx, g.parent_edge, g.column, f, share, cracked)
    variates = np.full(need - 1, 0.25)
    pos, n, _, _ = threshold_crack_logged(grains, 0.7, *args, variates, 0)
    assert (pos, n) == (-1, need)
    assert np.all(f == 1.0) and np.all(share == 0.5)  # nothing changed
    pos, n, cols, edges = threshold_crack_logged(grains, 0.7, *args, np.full(need, 0.25), 0)
    assert 0 <= pos <= need and n > 0
    assert np.allclose(f[cols], 0.7)
    assert set(edges[:n].tolist()) >= {e for e in range(len(share)) if share[e] != 0.5}


def test_reading_a_recorded_array_notes_nothing() -> None:
    a = _recorded()
    b = a[np.array([1, 2])]
    assert type(b) is np.ndarray  # a copy: a plain array, at NumPy's speed
    b *= 2.0  # not the engine's array
    assert type(a[1:3]) is Recorded  # a view still records (test_recorded_arrays_note_whole_writes)
    _ = a * 2.0 + a.sum() + np.where(a > 0, a, 0.0)
    assert type(_) is np.ndarray
    assert a.take_log() == (None, False)


def test_scene_and_simulate_take_component_objects(registry: Registry) -> None:
    """No registration needed: Scene(crack=RandomWeakening(alpha=0.7)) runs as the registered name does."""
    by_name = gc.Scene(width=12, height=10, alpha=0.7, beta=0.5, seed=1, max_avalanches=40,
                       crack="random-weakening", loading="overshoot")  # fmt: skip
    by_object = attrs.evolve(by_name, crack=RandomWeakening(alpha=0.7), loading=Overshoot())
    _same(gc.simulate(by_name, registry=registry), gc.simulate(by_object))
    from granular_crack.scenefile import scene_to_toml

    with pytest.raises(
        ValueError, match=r"crack=.* is a component object, and a scene file names its components"
    ):
        scene_to_toml(by_object)
    with pytest.raises(TypeError, match="crack=3 is not allowed: crack must be a registered name or a"):
        gc.simulate(attrs.evolve(by_name, crack=3))
    # In memory, the scene is kept as its repr (a file that cannot rebuild it is refused, above).
    ds = gc.simulate(by_object).to_xarray()
    assert "scene_toml" not in ds.attrs and "RandomWeakening(alpha=0.7" in ds.attrs["scene_repr"]


def test_a_component_object_refuses_scene_values_it_would_override() -> None:
    """Before, the object's alpha ran while the scene's was recorded, and crack_params were ignored."""
    base = {"width": 8, "height": 10, "alpha": 0.9, "beta": 0.3, "max_avalanches": 5}
    rule = ThresholdCrackRule(alpha=0.1)
    overridden = r"alpha=0.9 is not allowed with crack=ThresholdCrackRule\(alpha=0.1.*whose alpha is 0.1: "
    with pytest.raises(ValueError, match=overridden + "the object's alpha runs and the scene's is recorded"):
        gc.simulate(gc.Scene(**base, crack=rule))
    with pytest.raises(ValueError, match=r"crack_params=\{'tie_tol': 0.0\} is not allowed with crack="):
        gc.simulate(gc.Scene(**{**base, "alpha": 0.1}, crack=rule, crack_params={"tie_tol": 0.0}))
    with pytest.raises(
        ValueError, match=r"width=8 is not allowed with lattice=RotatedSquareLattice\(.*whose width"
    ):
        gc.simulate(gc.Scene(**base, lattice=RotatedSquareLattice(width=4, height=4)))
    agreed = gc.simulate(gc.Scene(**base, lattice=RotatedSquareLattice(width=8, height=10)))
    assert agreed.crack_time.shape == (10, 8)


def test_a_q_law_object_refuses_scene_values_it_would_override() -> None:
    """Before, a q law object (or the law inside a q-model object) ran while the scene's beta,
    q_distribution and q_params were recorded, or silently ignored."""
    from granular_crack.transfer.q_model import QModel, UniformQ

    base = {"width": 8, "height": 10, "alpha": 0.9, "beta": 0.25, "max_avalanches": 5}
    with pytest.raises(
        ValueError, match=r"beta=0.25 is not allowed with q_distribution=UniformQ\(beta=1.0\)"
    ):
        gc.simulate(gc.Scene(**base, q_distribution=UniformQ(beta=1.0)))
    with pytest.raises(ValueError, match=r"q_params=\{'a': 1\} is not allowed with q_distribution="):
        gc.simulate(gc.Scene(**base, q_distribution=UniformQ(beta=0.25), q_params={"a": 1}))
    model = QModel(distribution=UniformQ(beta=1.0))
    with pytest.raises(
        ValueError, match=r"beta=0.25 is not allowed with q_distribution=UniformQ\(beta=1.0\)"
    ):
        gc.simulate(gc.Scene(**base, transfer=model))
    with pytest.raises(ValueError, match=r"q_distribution='beta' is not allowed with transfer=QModel\("):
        gc.simulate(gc.Scene(**base, transfer=model, q_distribution="beta", q_params={"a": 3.0}))
    # Agreeing values run, the law's own beta (the same run as by names).
    by_name = gc.simulate(gc.Scene(**{**base, "beta": 1.0}))
    for scene in (
        gc.Scene(**{**base, "beta": 1.0}, q_distribution=UniformQ(beta=1.0)),
        gc.Scene(**{**base, "beta": 1.0}, transfer=model),
    ):
        np.testing.assert_array_equal(gc.simulate(scene).crack_time, by_name.crack_time)


def test_a_class_defined_again_and_registered_again_replaces_the_first() -> None:
    """A notebook cell run twice: the same qualified name, registered again, is no duplicate."""
    reg = Registry(load_entry_points=False)
    made = []
    for factor in (0.5, 0.25):

        @attrs.frozen
        class Halving(ThresholdCrackRule):
            name = "halving"
            f: float = factor

        class P:
            @gc.hookimpl
            def register_crack_rules(self) -> list:
                return [Halving]

        reg.register(P(), name="notebook")
        made.append(Halving)
    assert reg.get("crack", "halving") is made[1]
    reg.register(P(), name="another-cell")  # the same class from two plugins: still one entry
    assert reg.get("crack", "halving") is made[1]


def test_the_cli_says_which_path_runs_and_strict_fails(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from click.testing import CliRunner

    from granular_crack import registry as registry_module
    from granular_crack.cli import main

    scene = tmp_path / "s.toml"
    scene.write_text(
        'width = 8\nheight = 8\nalpha = 0.9\nbeta = 0.3\nmax_avalanches = 5\nloading = "uniform-additive"\n'
    )
    out = CliRunner().invoke(main, ["scene", "check", str(scene)])
    assert out.exit_code == 0, out.output
    assert "crack rule: compiled; loading: compiled engine, python load() per avalanche" in out.output
    listed = CliRunner().invoke(main, ["plugins"])
    line = next(ln for ln in listed.output.splitlines() if ln.strip().startswith("threshold "))
    assert line.endswith("[compiled]")

    class P:
        @gc.hookimpl
        def register_crack_rules(self) -> list:
            return [OwnTestRule]

    reg = Registry()
    reg.register(P(), name="own-test")
    monkeypatch.setattr(registry_module, "_REGISTRY", reg)
    scene.write_text(
        'width = 8\nheight = 8\nalpha = 0.9\nbeta = 0.3\nmax_avalanches = 5\ncrack = "own-test"\n'
    )
    res = CliRunner().invoke(main, ["run", str(scene), "--quiet", "--strict"])
    assert res.exit_code == 0, res.output
    assert (
        "backend=numba" in res.output
        and "update       : square, python at_threshold()/select()" in res.output
    )
    out = CliRunner().invoke(main, ["scene", "check", str(scene)])
    assert "crack rule: compiled engine, python at_threshold()/select() per sweep;" in out.output
    # A component the compiled engine refused would fall back, in one warning line, or fail strictly.
    from granular_crack.engine import numba_backend

    monkeypatch.setattr(numba_backend, "supports", lambda crack, loading: "crack rule 'own-test' is odd")
    res = CliRunner().invoke(main, ["run", str(scene), "--quiet"])
    assert res.exit_code == 0, res.output
    warning = [ln for ln in res.output.splitlines() if ln.startswith("warning:")]
    assert len(warning) == 1 and "crack rule 'own-test' is odd" in warning[0]
    assert "backend=reference" in res.output and "update       : full" in res.output
    res = CliRunner().invoke(main, ["run", str(scene), "--quiet", "--strict"])
    assert res.exit_code != 0 and "strict=True: backend='numba' cannot run this scene" in res.output


@attrs.frozen
class OwnTestRule(ThresholdCrackRule):
    name = "own-test"

    def at_threshold(self, state):  # type: ignore[no-untyped-def]
        return super().at_threshold(state)


@settings(max_examples=12, deadline=None)
@given(
    scene=scenes(max_width=9, max_height=8, max_avalanches=30, crack="random-weakening", loading="overshoot")
)
def test_random_scenes_with_python_components_give_the_reference_run(scene: gc.Scene) -> None:
    reg = _REGISTRY
    _same(*_runs(scene, reg))


_REGISTRY = Registry(load_entry_points=False)
_REGISTRY.register(Plugin(), name="python-events")


@pytest.mark.parametrize("crack", ["fatigue", "pick-two"])
@settings(max_examples=8, deadline=None)
@given(data=st.data())
def test_random_scenes_with_a_python_threshold_test_give_the_reference_run(crack: str, data) -> None:  # type: ignore[no-untyped-def]
    """Its own at_threshold() (fatigue) or select() (pick-two, with a Python crack()), any small scene."""
    scene = data.draw(scenes(max_width=9, max_height=8, max_avalanches=30, crack=crack))
    _same(*_runs(scene, _REGISTRY))


def test_a_contagious_rules_run_file_loads_back(registry: Registry, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Its rule cracks grains its avalanches do not count: the file is whole, not damaged."""
    scene = gc.Scene(width=20, height=20, alpha=0.8, beta=0.3, seed=1, crack="contagious")
    run = gc.simulate(scene, registry=registry)
    assert run.cracked_fraction[-1] * 400 > run.sizes.sum()  # it did crack more than it counted
    back = gc.load(gc.save(run, tmp_path / "c.h5"))
    np.testing.assert_array_equal(back.crack_time, run.crack_time)
    np.testing.assert_array_equal(back.cracked_fraction, run.cracked_fraction)


@attrs.frozen
class FirstGrainAlways(LoadingProtocol):
    """Returns grain 0 every time, cracked or not."""

    name = "first-grain-always"

    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        state.scale = 1.0 / float(state.stress[0] / state.thresholds[0])
        return 0


@pytest.mark.parametrize("backend", ["reference", "numba"])
def test_a_cracked_trigger_fails_on_every_backend(backend: str) -> None:
    # Grain 0 cracks in the first avalanche; the second load() returns it again.
    scene = gc.Scene(
        width=6, height=6, alpha=0.9, beta=0.25, seed=1, max_avalanches=5, loading=FirstGrainAlways()
    )
    with pytest.raises(
        ValueError, match=r"'first-grain-always': load\(\) returned grain 0, which is cracked"
    ):
        gc.simulate(scene, backend=backend)


@attrs.frozen
class NotesOddArrays(ThresholdCrackRule):
    """The paper's rule, then a threshold write noted through an int32, read-only index array."""

    name = "notes-odd-arrays"

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        kids = state.graph.child_idx[state.graph.child_ptr[grains[0]] : state.graph.child_ptr[grains[0] + 1]]
        idx = kids[~state.cracked[kids]].astype(np.int32)
        idx.setflags(write=False)
        np.asarray(state.thresholds)[idx] *= 0.9
        if isinstance(state.thresholds, Recorded):  # the compiled engine's view of the pile
            state.thresholds.noted(idx)


def test_noted_indices_of_any_integer_array_reach_the_kernel() -> None:
    # The kernel is called through its compiled entry point, which checks no types: the
    # engine hands it the noted indices as writable int64 arrays, whatever they came as.
    scene = gc.Scene(
        width=12, height=12, alpha=0.9, beta=0.25, seed=2, max_avalanches=40, crack=NotesOddArrays(alpha=0.9)
    )
    compiled = gc.simulate(scene)
    reference = gc.simulate(scene, backend="reference")
    np.testing.assert_array_equal(compiled.crack_time, reference.crack_time)
    np.testing.assert_array_equal(compiled.sizes, reference.sizes)


def test_take_indices_hands_the_kernel_one_int64_array() -> None:
    """What the engine passes the kernel after an event: None, the indices, or every index."""
    a = _recorded()
    assert a.take_indices() is None  # nothing written
    a[[4, 1]] = 2.0
    a[np.array([-1])] = 3.0
    a.noted(np.array([2], dtype=np.int32))  # compiled code's own, of another dtype
    idx = a.take_indices()
    assert type(idx) is np.ndarray and idx.dtype == np.int64
    assert idx.flags.c_contiguous and idx.flags.writeable
    assert sorted(idx.tolist()) == [1, 2, 4, 5]
    assert a.take_indices() is None  # taking them empties the log
    a += 1.0
    np.testing.assert_array_equal(a.take_indices(), np.arange(a.shape[0]))
    assert a.take_indices() is None


@pytest.mark.parametrize(
    ("parts", "what"),
    [
        ({"crack": "fatigue"}, "crack rule 'fatigue'"),
        ({"crack": "random-weakening"}, "crack rule 'random-weakening'"),
        ({"loading": "numpy-extremal"}, "loading protocol 'numpy-extremal'"),
    ],
)
@pytest.mark.parametrize(
    ("option", "exact"),
    [({"tolerance": 0.01}, "0.0"), ({"precision": "float32"}, "'float64'"), ({"force_step": 0.1}, "0.0")],
)
def test_approximate_settings_are_refused_for_plain_python_components(
    registry: Registry, parts: dict, what: str, option: dict, exact: str
) -> None:
    scene = gc.Scene(width=8, height=8, alpha=0.9, beta=0.3, max_avalanches=5, **parts, **option)
    [(name, value)] = option.items()
    with pytest.raises(
        ValueError, match=rf"{name}={value!r} needs compiled components, and {what} is plain Python; "
        rf"use {name}={exact}",
    ):  # fmt: skip
        gc.simulate(scene, registry=registry)


@pytest.mark.parametrize(
    ("key", "message"),
    [
        (
            'crack = "bad-test"\ncrack_params = { how = "twice" }',
            "crack rule 'bad-test': select() returned a grain twice",
        ),
        ('loading = "bad-scale"', "loading protocol 'bad-scale': load() set state.scale = 0.0"),
    ],
)
def test_the_cli_reports_a_broken_component_as_its_error_not_a_usage_error(  # type: ignore[no-untyped-def]
    key: str, message: str, tmp_path, monkeypatch
) -> None:
    from click.testing import CliRunner

    from granular_crack import registry as registry_module
    from granular_crack.cli import main

    class P:
        @gc.hookimpl
        def register_crack_rules(self) -> list:
            return [BadTest]

        @gc.hookimpl
        def register_loading_protocols(self) -> list:
            return [BadScale]

    reg = Registry()
    reg.register(P(), name="broken")
    monkeypatch.setattr(registry_module, "_REGISTRY", reg)
    scene = tmp_path / "s.toml"
    scene.write_text(f"width = 8\nheight = 10\nalpha = 0.9\nbeta = 0.3\nmax_avalanches = 40\n{key}\n")
    out = tmp_path / "run.h5"
    res = CliRunner().invoke(main, ["run", str(scene), "--quiet", "--out", str(out)])
    assert res.exit_code == 1, res.output
    assert f"Error: the run stopped: {message}" in res.output and "Usage:" not in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]  # nothing written


@attrs.frozen
class WholeArrays(ThresholdCrackRule):
    """``crack()`` assigns whole arrays: ``state.<name> = value(state)``."""

    name = "whole-arrays"
    what: str = "f"
    how: str = "list"

    def crack(self, state, grains, stream):  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        current = getattr(state, self.what)
        value = {
            "list": current.tolist(),
            "scalar": 1.5,
            "short": current[:-1].copy(),
            "none": None,
            "copy": np.array(current),
        }[self.how]
        setattr(state, self.what, value)
        if self.how == "copy":  # written after the assignment: the pile took a copy, on both backends
            value *= 0.9


@pytest.mark.parametrize("what", ["f", "thresholds"])
def test_a_whole_array_assignment_is_taken_alike_on_every_backend(what: str) -> None:
    """Before: a list ran on the compiled engine and was a TypeError on the reference backend."""
    base = {"width": 8, "height": 10, "alpha": 0.9, "beta": 0.3, "seed": 2, "max_avalanches": 30}
    for how in ("list", "scalar", "copy"):
        scene = gc.Scene(**base, crack=WholeArrays(alpha=0.9, what=what, how=how))
        _same(*(gc.simulate(scene, backend=b) for b in ("reference", "numba")))
    for how, shown in (("short", r"an array of shape \(\d+,\)"), ("none", r"a NoneType of shape \(\)")):
        scene = gc.Scene(**base, crack=WholeArrays(alpha=0.9, what=what, how=how))
        for backend in ("reference", "numba"):
            with pytest.raises(ValueError, match=rf"state.{what} = {shown}: it must be numbers of"):
                gc.simulate(scene, backend=backend)


@attrs.frozen
class BadThresholdLoad(ExtremalLoading):
    """The extremal loading, then ``state.thresholds[3] = value``."""

    name = "bad-threshold-load"
    value: float = float("nan")

    def load(self, state):  # type: ignore[no-untyped-def]
        trigger = super().load(state)
        state.thresholds[3] = self.value
        return trigger


@attrs.frozen
class BadThresholdCrack(ThresholdCrackRule):
    """The paper's crack, then every intact grain's threshold set to ``value`` on the second sweep."""

    name = "bad-threshold-crack"
    value: float = 0.0

    def crack(self, state, grains, stream):  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        if state.cracked.sum() > 1:
            state.thresholds[~state.cracked] = self.value


@pytest.mark.parametrize("backend", ["reference", "numba"])
@pytest.mark.parametrize("value", [float("nan"), 0.0, -1.0, 1e301])
def test_a_threshold_written_out_of_range_fails_alike_on_every_backend(backend: str, value: float) -> None:
    """Before, a NaN written by load() ran on both: 1 avalanche on one, 4 on the other."""
    base = {"width": 8, "height": 10, "alpha": 0.9, "beta": 0.3, "seed": 1, "max_avalanches": 40}
    wrote = r"loading protocol 'bad-threshold-load': load\(\) wrote threshold .* at grain 3; thresholds must"
    with pytest.raises(ValueError, match=wrote + r" be in \[1e-300, 1e\+300\]"):
        gc.simulate(gc.Scene(**base, loading=BadThresholdLoad(value=value)), backend=backend)
    with pytest.raises(ValueError, match=r"crack rule 'bad-threshold-crack': crack\(\) wrote threshold "):
        gc.simulate(gc.Scene(**base, crack=BadThresholdCrack(alpha=0.9, value=value)), backend=backend)


@pytest.mark.parametrize("backend", ["reference", "numba"])
def test_initial_thresholds_of_a_bad_shape_or_value_are_refused_naming_the_class(backend: str) -> None:
    """Before, a subclass that keeps the built-in's name was refused as "crack rule 'threshold':
    thresholds must be in [...] and of shape (80,)", without the shape it returned."""

    @attrs.frozen
    class Unnamed(ThresholdCrackRule):
        value: float = 1.0
        short: bool = False

        def thresholds(self, graph, rng):  # type: ignore[no-untyped-def]
            values = np.full(graph.n_grains, self.value)
            values[5] = self.value if self.short else np.nan
            return values[:-1] if self.short else values

    base = {"width": 8, "height": 10, "alpha": 0.9, "beta": 0.3, "max_avalanches": 5}
    who = r"crack rule 'threshold' \(.*Unnamed\): thresholds\(\) returned "
    with pytest.raises(ValueError, match=who + r"an array of shape \(79,\); .* shape \(80,\)"):
        gc.simulate(gc.Scene(**base, crack=Unnamed(alpha=0.9, short=True)), backend=backend)
    with pytest.raises(ValueError, match=who + r"nan for grain 5; thresholds must be in \[1e-300"):
        gc.simulate(gc.Scene(**base, crack=Unnamed(alpha=0.9)), backend=backend)


@attrs.frozen
class WritingTest(ThresholdCrackRule):
    """The paper's rule, whose threshold test writes the pile: in place, or a whole array."""

    name = "writing-test"
    how: str = "in place"

    def at_threshold(self, state):  # type: ignore[no-untyped-def]
        if self.how == "in place":
            state.thresholds[0] *= 0.5
        if self.how == "itself":  # no write: the array assigned to itself
            state.f = state.f
        return super().at_threshold(state)

    def select(self, state, grains, stream):  # type: ignore[no-untyped-def]
        if self.how == "whole":
            state.f = state.f * 1.0
        if self.how == "grains":
            grains[::-1].sort()
        return super().select(state, grains, stream)


@pytest.mark.parametrize("backend", ["reference", "numba"])
@pytest.mark.parametrize(
    ("how", "words"),
    [
        ("in place", "at_threshold() or select() wrote the pile's thresholds; the threshold test only"),
        ("whole", "at_threshold() or select() wrote the pile's f; the threshold test only reads the pile"),
        ("grains", "select() wrote a read-only array (sort array is read-only); the grains it is given"),
    ],
)
def test_a_threshold_test_that_writes_the_pile_fails_alike(backend: str, how: str, words: str) -> None:
    """The compiled engine refused it; the reference backend let the test write (and ran on). Then
    the messages differed: the reference's named no array, and select() writing its own read-only
    grains was a bare ValueError on the compiled engine and "wrote the pile" on the reference."""
    scene = gc.Scene(width=8, height=10, alpha=0.9, beta=0.3, seed=1, max_avalanches=40,
                     crack=WritingTest(alpha=0.9, how=how))  # fmt: skip
    with pytest.raises(ComponentError) as info:
        gc.simulate(scene, backend=backend)
    assert str(info.value) == f"crack rule 'writing-test': {words}" + str(info.value).split(words)[1]
    assert words in str(info.value)


def test_an_array_assigned_to_itself_in_the_threshold_test_is_no_write() -> None:
    """Before, the reference backend refused ``state.f = state.f`` (its assignment copies) and the
    compiled engine ran it."""
    scene = gc.Scene(width=8, height=10, alpha=0.9, beta=0.3, seed=1, max_avalanches=40,
                     crack=WritingTest(alpha=0.9, how="itself"))  # fmt: skip
    _same(*[gc.simulate(scene, backend=b) for b in ("reference", "numba")])


@attrs.frozen
class CrackTimeAssign(ThresholdCrackRule):
    """The paper's crack, then the whole crack map assigned: every cracked grain dated 7."""

    name = "crack-time-assign"

    def crack(self, state, grains, stream):  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        state.crack_time = np.where(state.cracked, 7, 0)


def test_a_crack_map_assigned_whole_is_kept_alike(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Before, the compiled engine dropped ``state.crack_time = ...`` (the view's attribute was
    rebound, not the engine's array), and the crack maps differed."""
    scene = gc.Scene(width=8, height=10, alpha=0.9, beta=0.3, seed=1, max_avalanches=40,
                     crack=CrackTimeAssign(alpha=0.9))  # fmt: skip
    runs = [gc.simulate(scene, backend=b) for b in ("reference", "numba")]
    _same(*runs)
    assert set(np.unique(runs[1].crack_time)) <= {0, 7} and runs[1].crack_time.any()
    # Dates ahead of the run are the rule's own: its run file and checkpoints are read back.
    reg = Registry(load_entry_points=False)

    class P:
        @gc.hookimpl
        def register_crack_rules(self) -> list:
            return [CrackTimeAssign]

    reg.register(P(), name="crack-time")
    named = attrs.evolve(scene, crack="crack-time-assign", max_avalanches=3)
    short = gc.simulate(named, registry=reg)
    assert short.crack_time.max() == 7 > short.n_avalanches
    np.testing.assert_array_equal(io.load(io.save(short, tmp_path / "r.h5")).crack_time, short.crack_time)
    run = Checkpointed(attrs.evolve(named, max_avalanches=40), registry=reg)
    run.advance(3)
    back = Checkpointed.restore(run.save(tmp_path / "c.ckpt"), run.scene, registry=reg)
    back.advance()
    _same(back.result(), gc.simulate(attrs.evolve(named, max_avalanches=40), registry=reg))


@attrs.frozen
class HiddenWriteTest(ThresholdCrackRule):
    """A threshold test that writes around the recording (np.asarray), which no engine sees."""

    name = "hidden-write-test"

    def at_threshold(self, state):  # type: ignore[no-untyped-def]
        np.asarray(state.thresholds)[:] *= 0.999
        return super().at_threshold(state)


def test_a_threshold_test_writing_around_the_recording_is_caught_by_the_reference() -> None:
    """The compiled engine cannot see such a write; the reference backend is where it is caught,
    naming the array (a first version of its recorded view let it run on: 20 avalanches there, 1
    on the compiled engine)."""
    scene = gc.Scene(width=8, height=10, alpha=0.9, beta=0.3, seed=1, max_avalanches=40,
                     crack=HiddenWriteTest(alpha=0.9))  # fmt: skip
    with pytest.raises(ComponentError, match=r"changed the pile's thresholds without writing through"):
        gc.simulate(scene, backend="reference")


@attrs.frozen
class WriteThenBadSelect(ThresholdCrackRule):
    """Two faults: the test writes the pile, and select() returns no grain."""

    name = "write-then-bad-select"

    def at_threshold(self, state):  # type: ignore[no-untyped-def]
        state.thresholds[0] *= 1.0
        return super().at_threshold(state)

    def select(self, state, grains, stream):  # type: ignore[no-untyped-def]
        return grains[:0]


@pytest.mark.parametrize("backend", ["reference", "numba"])
def test_a_test_with_two_faults_is_named_for_the_first_on_every_backend(backend: str) -> None:
    """Before, the compiled engine checked the writes after select() (its empty selection was
    named) and the reference right after at_threshold()."""
    scene = gc.Scene(width=8, height=10, alpha=0.9, beta=0.3, seed=1, max_avalanches=40,
                     crack=WriteThenBadSelect(alpha=0.9))  # fmt: skip
    with pytest.raises(ComponentError, match=r"wrote the pile's thresholds"):
        gc.simulate(scene, backend=backend)


@attrs.frozen
class BadForceLoad(ExtremalLoading):
    """The extremal loading, then ``state.f[2] = value`` (and a NaN threshold, if asked) once ten
    grains have cracked."""

    name = "bad-force-load"
    value: float = -1.0
    bad_threshold_too: bool = False

    def load(self, state):  # type: ignore[no-untyped-def]
        trigger = super().load(state)
        if state.cracked.sum() >= 10:
            state.f[2] = self.value
            if self.bad_threshold_too:
                state.thresholds[0] = np.nan
        return trigger


@attrs.frozen
class BadWriteCrack(ThresholdCrackRule):
    """The paper's crack, then ``state.<array>[index] = value``."""

    name = "bad-write-crack"
    array: str = "f"
    index: int = 1
    value: float = -1.0

    def crack(self, state, grains, stream):  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        getattr(state, self.array)[self.index] = self.value


@pytest.mark.parametrize("backend", ["reference", "numba"])
@pytest.mark.parametrize("value", [-1.0, -5e-324, float("nan"), float("inf")])
def test_a_force_or_share_written_negative_or_not_finite_fails_alike(backend: str, value: float) -> None:
    """Before, both backends ran on: a negative force stopped as precision_limit (a misleading
    reason), NaN as no_load with a NaN force, infinity recorded infinite forces; a bad share ran on
    (-1: 20 avalanches, then no_load)."""
    base = {"width": 8, "height": 10, "alpha": 0.9, "beta": 0.3, "seed": 1, "max_avalanches": 40}
    shown = re.escape(repr(value))
    load = rf"loading protocol 'bad-force-load': load\(\) wrote the piston force f\[2\] = {shown}; column"
    with pytest.raises(ComponentError, match=load + " forces must be finite and >= 0"):
        gc.simulate(gc.Scene(**base, loading=BadForceLoad(value=value)), backend=backend)
    crack = rf"crack rule 'bad-write-crack': crack\(\) wrote the piston force f\[1\] = {shown}; "
    with pytest.raises(ComponentError, match=crack):
        gc.simulate(gc.Scene(**base, crack=BadWriteCrack(alpha=0.9, value=value)), backend=backend)
    with pytest.raises(ComponentError, match=rf"crack\(\) wrote share\[5\] = {shown}; shares must be finite"):
        gc.simulate(
            gc.Scene(**base, crack=BadWriteCrack(alpha=0.9, array="share", index=5, value=value)),
            backend=backend,
        )
    # A bad force and a bad threshold in one load(): both backends name the force. (A force of 0
    # is a force: test_both_backends_stop_alike_when_a_column_force_is_zero.)
    both = gc.Scene(**base, loading=BadForceLoad(value=value, bad_threshold_too=True))
    with pytest.raises(ComponentError, match=r"wrote the piston force f\[2\]"):
        gc.simulate(both, backend=backend)


@attrs.frozen
class Healing(ThresholdCrackRule):
    """``f -> alpha f`` only (no reroute: a cracked grain keeps its load); grains cracked in an
    earlier avalanche heal (``cracked = False``) with probability 0.1 at each sweep."""

    name = "healing"

    def crack(self, state, grains, stream):  # type: ignore[no-untyped-def]
        np.multiply.at(state.f, state.graph.column[grains], self.alpha)
        t = int(state.crack_time[grains[0]])
        old = np.flatnonzero(state.cracked & (state.crack_time < t))
        if old.size:
            state.cracked[old[stream.uniform(old.size) < 0.1]] = False


@attrs.frozen
class Domino(ThresholdCrackRule):
    """The paper's rule, then one other intact grain at threshold, drawn at random, marked cracked."""

    name = "domino"

    def crack(self, state, grains, stream):  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)
        at = np.flatnonzero(super().at_threshold(state))
        if at.size:
            state.cracked[int(at[int(stream.uniform() * at.size)])] = True


@pytest.mark.parametrize("lattice", ["rotated-square", "hard-walls"])
@pytest.mark.parametrize(
    ("rule", "schedule"),
    [(Healing, "parallel"), (Domino, "sequential"), (Domino, "random"), (Domino, "parallel")],
)
def test_a_crack_that_writes_cracked_flags_gives_the_reference_run(
    registry: Registry, lattice: str, rule: type, schedule: str
) -> None:
    """Before, a healed grain at threshold went untested on the compiled engine (55 cracks against
    97), and a waiting grain that crack() had marked cracked was cracked again (sequential)."""
    for seed in range(3):
        scene = gc.Scene(width=10, height=8, alpha=0.7, beta=0.5, seed=seed, max_avalanches=40,
                         lattice=lattice, crack=rule(alpha=0.7, schedule=schedule))  # fmt: skip
        _same(*_runs(scene, registry))


@attrs.frozen
class ZeroColumn(ExtremalLoading):
    """The extremal loading, after setting column 0's force to 0."""

    name = "zero-column"

    def load(self, state):  # type: ignore[no-untyped-def]
        state.f[0] = 0.0
        return super().load(state)


@attrs.frozen
class NeverLost(ThresholdCrackRule):
    """The paper's rule, saying no force is ever lost to float64's range."""

    name = "never-lost"

    def load_lost(self, state):  # type: ignore[no-untyped-def]
        return False


@pytest.mark.parametrize(
    ("crack", "reason"),
    [
        (ThresholdCrackRule(alpha=1.0), "no_load"),  # alpha 1: a zero force is the model's
        (ThresholdCrackRule(alpha=0.7), "precision_limit"),
        (NeverLost(alpha=0.7), "precision_limit"),  # a compiled crack: the kernels' test, with its alpha
    ],
)
def test_both_backends_stop_alike_when_a_column_force_is_zero(crack: ThresholdCrackRule, reason: str) -> None:
    """Before: alpha 1 stopped after 1 avalanche on one backend and 6 on the other."""
    scene = gc.Scene(width=8, height=6, alpha=crack.alpha, beta=0.5, seed=1, max_avalanches=40,
                     crack=crack, loading=ZeroColumn())  # fmt: skip
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        runs = [gc.simulate(scene, backend=b) for b in ("reference", "numba")]
    assert runs[0].stop_reason == runs[1].stop_reason == reason
    _same(*runs)
    # The warning says that a component's zero stops the run as a lost force does.
    said = [str(w.message) for w in seen if issubclass(w.category, PrecisionLimitWarning)]
    assert len(said) == (2 if reason == "precision_limit" else 0)
    assert all("a rule or protocol that sets one to 0 stops here too" in text for text in said)


@attrs.frozen
class HealingLoad(ExtremalLoading):
    """Before each avalanche one cracked grain, drawn at random, heals; then the extremal loading."""

    name = "healing-load"

    def load(self, state):  # type: ignore[no-untyped-def]
        cracked = np.flatnonzero(state.cracked)
        if cracked.size:
            state.cracked[int(cracked[int(state.stream.uniform() * cracked.size)])] = False
        return super().load(state)


@pytest.mark.parametrize("max_avalanches", [8, 70, None])
def test_a_run_of_more_avalanches_than_grains_records_them_all_alike(tmp_path, max_avalanches) -> None:  # type: ignore[no-untyped-def]
    """A healing rule outlives the trace's first allocation (one row per grain). Before, the
    reference backend raised IndexError and the compiled engine wrote past the end and hung."""

    class P:
        @gc.hookimpl
        def register_loading_protocols(self) -> list:
            return [HealingLoad]

    reg = Registry()  # with the entry points: hard-walls is granular-crack-geometry's
    reg.register(P(), name="healing")
    scene = gc.Scene(width=3, height=2, alpha=0.7, beta=0.5, seed=3, max_avalanches=max_avalanches,
                     lattice="hard-walls", loading="healing-load")  # fmt: skip
    runs = [gc.simulate(scene, backend=b, registry=reg) for b in ("reference", "numba")]
    _same(*runs)
    assert runs[0].n_avalanches > 6  # more than the grains
    # Its run file reads back: the reader's count checks assumed that every grain cracks once
    # (more cracks than grains were "damage").
    back = io.load(io.save(runs[1], tmp_path / "healing.h5"))
    np.testing.assert_array_equal(back.cracked_fraction, runs[1].cracked_fraction)
    np.testing.assert_array_equal(back.sizes, runs[1].sizes)
    if runs[0].stop_reason == "max_avalanches":
        assert runs[0].n_avalanches == max_avalanches
    # Checkpointed and resumed in chunks, across the trace's growth (checkpoint.py no longer
    # refuses a pile with fewer cracked grains than its avalanches cracked).
    for saved_after in (5, 7):  # before and after the trace's first allocation, 6 rows
        run = Checkpointed(scene, registry=reg)
        run.advance(saved_after)
        back = Checkpointed.restore(run.save(tmp_path / f"c{saved_after}.h5"), scene, registry=reg)
        while not back.done:
            back.advance(3)
        _same(back.result(), runs[1])
