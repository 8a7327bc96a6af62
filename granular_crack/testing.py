"""Tools for plugin authors: hypothesis strategies and a conformance check.

Run the conformance check on a scene that uses your component::

    from granular_crack import Scene
    from granular_crack.testing import check_scene

    def test_my_q_law_conforms():
        check_scene(Scene(width=12, height=12, alpha=0.9, beta=0.25, max_avalanches=40,
                          q_distribution="my-law", q_params={"a": 2.0}))

or over many scenes with hypothesis::

    from hypothesis import given
    from granular_crack.testing import check_scene, scenes

    @given(scenes(q_distribution="my-law"))
    def test_my_q_law_conforms_everywhere(scene):
        check_scene(scene)

:func:`check_scene` raises :class:`ConformanceError` (an ``AssertionError``)
naming the failed check, the component it blames (its scene field, name and
class: ``crack='mine' (MyRule object`` for a component object in the scene)
and the seed, and returns a :class:`ConformanceReport` of what it checked
and what it skipped (with why). The components may be registered names or
objects, plain Python or compiled hooks (:mod:`granular_crack.hooks`). The
checks:

- the transfer rule's (and its q distribution's) ``sample`` returns the
  asked shape, values in [0, 1], and the same values for the same
  generator state;
- the lattice's graph is deterministic, topologically ordered, with
  columns in range;
- the reference backend runs the scene with every ``crack()`` (a hook's
  included) and ``load()`` checked as it happens, and a failure blamed on
  the crack rule or the loading protocol whose event it was: every
  threshold in [1e-300, 1e300] (not NaN), piston forces and shares finite
  and not negative, every grain's shares summing to one, no negative
  stress ("thresholds in range", "no negative shares", "shares sum to one",
  "no negative stress"); ``load()`` returns an intact grain or -1, with a
  positive finite scale ("valid trigger"); ``at_threshold()`` returns a
  boolean mask of intact grains and ``select()`` some of the grains it was
  given, each once ("valid selection"); every change of ``f``,
  ``share``, ``thresholds`` or ``cracked`` is one the compiled engine sees,
  noted by a hook's helpers or written through the state's arrays ("writes
  seen");
- every level (row) carries the total piston force, before and after the
  run, where the lattice claims it (``Lattice.conserves_level_totals``);
- the run stops with one of the engine's stop reasons, and two runs with the
  same seed give identical piles after every event (the first event that
  differs is blamed) and identical results;
- where the compiled backend can run the components, it gives the same
  crack times, avalanche sizes and forces as the Python (reference) path;
  if not, the component whose compiled path (its hook) disagrees with its
  Python method is blamed.

Hypothesis is needed only for the strategies (``pip install hypothesis``).
"""

from __future__ import annotations

import hashlib
import warnings
from typing import TYPE_CHECKING, Any, NoReturn, cast

import attrs
import numpy as np

from granular_crack import hooks
from granular_crack.components import Components, build
from granular_crack.crack.base import SelectionError, _crack_through_hook
from granular_crack.engine import BackendFallbackWarning, compiled_support, initial_state, simulate
from granular_crack.engine import reference as _reference
from granular_crack.engine.state import RecordedState
from granular_crack.engine.trace import STOP_REASONS, Limits
from granular_crack.lattice.base import LatticeGraph
from granular_crack.loading.base import _load_through_hook, checked_trigger
from granular_crack.result import Result
from granular_crack.scene import THRESHOLD_RANGE, Scene

if TYPE_CHECKING:
    from hypothesis.strategies import SearchStrategy

    from granular_crack.registry import Registry

__all__ = [
    "ConformanceError",
    "ConformanceReport",
    "check_scene",
    "check_transfer_rule",
    "lattice_graphs",
    "layered_children",
    "level_totals",
    "make_distribution",
    "scenes",
    "seeds",
]

#: Relative tolerance of the conservation checks.
RTOL = 1e-9


class ConformanceError(AssertionError):
    """A component breaks a property every component must have."""


@attrs.frozen
class ConformanceReport:
    """What :func:`check_scene` checked and did not.

    Attributes
    ----------
    scene : Scene
        The scene checked.
    passed : tuple of str
        The checks passed.
    skipped : dict of str to str
        The checks skipped: check -> why.
    """

    scene: Scene
    passed: tuple[str, ...]
    skipped: dict[str, str]


#: The scene fields of the components, in the order messages list them.
_KEYS = ("lattice", "transfer", "q_distribution", "crack", "loading")


def _who(scene: Scene, key: str, component: Any) -> str:
    """``crack='threshold' (ThresholdCrackRule`` for a registered name, ``crack='mine' (Mine object``."""
    value = getattr(scene, key)
    kind = type(component).__qualname__
    if isinstance(value, str):
        return f"{key}={value!r} ({kind}"
    return f"{key}={getattr(component, 'name', '?')!r} ({kind} object"


def _blamed(scene: Scene, key: str, component: Any, check: str, detail: str) -> ConformanceError:
    """The failure of ``check``, blamed on the component of scene field ``key``."""
    return ConformanceError(
        f"conformance check {check!r} failed for {_who(scene, key, component)}, seed={scene.seed}): {detail}"
    )


def _fail(scene: Scene, components: Components, check: str, detail: str) -> NoReturn:
    """Fail ``check`` without knowing which component is at fault: name them all."""
    parts = {key: getattr(components, key, None) for key in _KEYS}
    parts["q_distribution"] = getattr(components.transfer, "distribution", None)
    names = ", ".join(f"{_who(scene, key, c)})" for key, c in parts.items() if c is not None)
    raise ConformanceError(f"conformance check {check!r} failed for {names} (seed={scene.seed}): {detail}")


def level_totals(graph: LatticeGraph, stress: np.ndarray) -> np.ndarray:
    """The summed stress of each level (row) of ``graph``.

    Parameters
    ----------
    graph : LatticeGraph
        The lattice.
    stress : numpy.ndarray, shape (n_grains,)
        Stress per grain.

    Returns
    -------
    numpy.ndarray of float64, shape (levels,)
        One total per level.
    """
    return np.bincount(graph.level, weights=stress, minlength=int(graph.level.max()) + 1)


def _sample_problem(rule: Any, seed: int, n: int) -> str:
    """What is wrong with ``rule.sample`` alone (shape, range, determinism), or ``""``."""
    for size in (0, 1, n):
        a = np.asarray(rule.sample(np.random.default_rng(seed), size), dtype=np.float64)
        if a.shape != (size,):
            return f"sample(rng, {size}) has shape {a.shape}"
        if size and not ((a >= 0.0).all() and (a <= 1.0).all()):
            return "sample() returned values outside [0, 1]"
        b = np.asarray(rule.sample(np.random.default_rng(seed), size), dtype=np.float64)
        if not np.array_equal(a, b):
            return (
                "sample() gave different values for the same seed; "
                "draw every random number from the rng argument"
            )
    return ""


def _laws(rule: Any) -> list[tuple[str, Any]]:
    """``[("q_distribution", law), ("transfer", rule)]``: a rule's q distribution first, if it has one."""
    law = getattr(rule, "distribution", None)
    own = [("q_distribution", law)] if law is not None and callable(getattr(law, "sample", None)) else []
    return [*own, ("transfer", rule)]


def check_transfer_rule(rule: Any, seed: int = 0, n: int = 1000) -> None:
    """``rule.sample``: shape ``(n,)``, values in [0, 1], and determinism under a seed.

    A rule that draws from a q distribution (the q-model) has the
    distribution checked first, so that a failure names the q distribution
    at fault rather than the q-model that only passes its values on.

    Parameters
    ----------
    rule : TransferRule
        The rule under test.
    seed : int, optional
        Seed of the generator it samples with.
    n : int, optional
        How many values to draw.

    Raises
    ------
    ConformanceError
        A check fails.
    """
    for _, part in _laws(rule):
        problem = _sample_problem(part, seed, n)
        if problem:
            label = f"{getattr(part, 'interface', 'transfer rule')} {part.name!r}"
            raise ConformanceError(f"{label}: {problem}")


def _check_graph(scene: Scene, components: Components) -> LatticeGraph:
    lattice = components.lattice

    def fail(check: str, detail: str) -> None:
        raise _blamed(scene, "lattice", lattice, check, detail)

    graph = lattice.graph()
    again = lattice.graph()
    for field in ("child_ptr", "child_idx", "parent_ptr", "parent_idx", "parent_edge", "column", "level"):
        if not np.array_equal(getattr(graph, field), getattr(again, field)):
            fail("lattice deterministic", f"graph().{field} differs between two calls")
    n = graph.n_grains
    if int(np.prod(graph.shape)) != n:
        fail("lattice shape", f"shape {graph.shape} does not hold {n} grains")
    parents = np.repeat(np.arange(n), graph.n_children())
    if graph.n_edges and not (graph.child_idx > parents).all():
        fail("lattice topological order", "some child is numbered below its parent")
    if n and not ((graph.column >= 0).all() and (graph.column < graph.n_columns).all()):
        fail("lattice columns", f"columns must lie in 0 .. {graph.n_columns - 1}")
    return graph


def _pile_problem(plan: _reference.LevelPlan, state: Any) -> tuple[str, str]:
    """``(check, detail)`` of the first invariant the pile breaks, or ``("", "")``.

    Every threshold in :data:`~granular_crack.scene.THRESHOLD_RANGE`, piston
    forces and shares finite and not negative, each grain's shares summing
    to one, and so no negative stress (docs/model.md, "Stress transfer").
    """
    graph = plan.graph
    thresholds = np.asarray(state.thresholds)
    low, high = THRESHOLD_RANGE
    bad = np.flatnonzero(~((thresholds >= low) & (thresholds <= high)))
    if bad.size:
        return "thresholds in range", (
            f"grain {bad[0]} has threshold {float(thresholds[bad[0]])!r}; every threshold must be in "
            f"[{low:g}, {high:g}]"
        )
    f, share = np.asarray(state.f), np.asarray(state.share)
    bad = np.flatnonzero(~((f >= 0.0) & np.isfinite(f)))
    if bad.size:
        return "no negative stress", f"column {bad[0]} has piston force {float(f[bad[0]])!r}"
    bad = np.flatnonzero(~(share >= 0.0))
    if bad.size:
        return "no negative shares", f"edge {bad[0]} has share {float(share[bad[0]])!r}"
    parents = graph.child_ptr[:-1][graph.n_children() > 0]
    sums = np.add.reduceat(share, parents) if graph.n_edges else np.zeros(0)
    bad = np.flatnonzero(abs(sums - 1.0) > 1e-12)
    if bad.size:
        grain = int(np.flatnonzero(graph.n_children() > 0)[bad[0]])
        return "shares sum to one", f"grain {grain}'s shares sum to {float(sums[bad[0]])!r}"
    stress = plan.propagate(f, share)
    bad = np.flatnonzero(~(stress >= 0.0))
    if bad.size:
        return "no negative stress", f"grain {bad[0]} has stress {float(stress[bad[0]])!r}"
    return "", ""


def _check_totals(
    scene: Scene, components: Components, plan: _reference.LevelPlan, state: Any, when: str
) -> None:
    if not components.lattice.conserves_level_totals:
        return
    totals = level_totals(plan.graph, plan.propagate(state.f, state.share))
    top = totals[0]
    if not np.allclose(totals, top, rtol=RTOL, atol=RTOL * abs(top)):
        worst = int(np.argmax(abs(totals - top)))
        raise _blamed(
            scene, "lattice", components.lattice, "level totals conserved",
            f"{when}: level {worst} carries {totals[worst]!r}, the top level {top!r} "
            f"(set conserves_level_totals = False on a lattice that does not conserve load)",
        )  # fmt: skip


#: The event method of the crack rule and of the loading protocol.
_EVENT = {"crack": "crack", "loading": "load"}

#: The arrays of the pile whose writes the compiled engine must see.
_FOLLOWED = ("f", "share", "thresholds", "cracked")


def _changed(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    differ = before != after
    if before.dtype.kind == "f":
        differ &= ~(np.isnan(before) & np.isnan(after))
    return np.flatnonzero(differ)


class _Component:
    """A component whose event method (``crack`` or ``load``) is watched; the rest is the component's."""

    def __init__(self, component: Any, event: str, method: Any) -> None:
        self._component = component
        setattr(self, event, method)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._component, name)


class _Watch:
    """The reference backend's run with every ``crack()`` and ``load()`` checked as it happens.

    Each event runs on a :class:`~granular_crack.engine.state.RecordedState`
    of the pile, as on the compiled engine: the writes the engine would not
    see (not noted) are found by comparing the pile before and after. After
    each event the pile's invariants (:func:`_pile_problem`) are checked, and
    a digest of the pile is kept, so that two runs can be compared event by
    event. A failure is blamed on the component whose event it was.
    """

    def __init__(self, scene: Scene, components: Components, plan: _reference.LevelPlan) -> None:
        self.scene, self.components, self.plan = scene, components, plan
        self.t = self.sweep = 0
        self.digests: list[tuple[str, str, str]] = []  # (scene key, when, digest) per event

    def run(self, state: Any, stream: Any) -> Any:
        crack = _Component(self.components.crack, "crack", self.crack)
        loading = _Component(self.components.loading, "load", self.load)
        limits = Limits(self.scene.max_avalanches, self.scene.max_cracked_fraction)
        self.keep("", "before the run", state)
        try:
            return _reference.run(state, stream, cast(Any, crack), cast(Any, loading), limits)
        except SelectionError as err:  # the backends' own check of at_threshold() and select()
            raise self.blame("crack", "valid selection", f"in avalanche {self.t}: {err}") from None

    def keep(self, key: str, when: str, state: Any, trigger: int = -1) -> None:
        """Keep a digest of the pile (and of the trigger) after an event."""
        h = hashlib.sha256(f"{float(state.scale)!r} {trigger}".encode())
        for name in _FOLLOWED:
            h.update(np.ascontiguousarray(getattr(state, name)).tobytes())
        self.digests.append((key, when, h.hexdigest()))

    def crack(self, state: Any, grains: np.ndarray, stream: Any) -> None:
        self.sweep += 1
        when = f"in avalanche {self.t}, sweep {self.sweep}"
        self.event(state, "crack", when, lambda view: self.components.crack.crack(view, grains, stream))
        self.keep("crack", when, state)

    def load(self, state: Any) -> int:
        self.t, self.sweep = self.t + 1, 0
        when = f"before avalanche {self.t}"
        loading = self.components.loading
        try:  # the backends' own check of the trigger
            trigger = checked_trigger(
                loading, self.event(state, "loading", when, loading.load), state.cracked
            )
        except ValueError as err:
            raise self.blame("loading", "valid trigger", f"{when}: {err}") from None
        if trigger >= 0 and not (state.scale > 0.0 and np.isfinite(state.scale)):
            problem = f"load() set scale {state.scale!r}; it must be positive and finite"
            raise self.blame("loading", "valid trigger", f"{when}: {problem}")
        self.keep("loading", when, state, trigger)
        return trigger

    def blame(self, key: str, check: str, detail: str) -> ConformanceError:
        return _blamed(self.scene, key, getattr(self.components, key), check, detail)

    def event(self, state: Any, key: str, when: str, call: Any) -> Any:
        event = _EVENT[key]
        component = getattr(self.components, key)
        view = RecordedState(state, state.stream)
        before = {name: getattr(state, name).copy() for name in _FOLLOWED}
        try:
            out = call(view)
        except ValueError as err:
            if key != "loading":
                raise
            # The engine's own check of what a load hook returned (hooks.run_load_hook).
            raise self.blame(key, "valid trigger", f"{when}: {err}") from err
        state.scale = view.scale
        check, detail = _pile_problem(self.plan, state)
        if check:
            raise self.blame(key, check, f"after {event}() {when}: {detail}")
        hooked = getattr(type(component), event) in (_crack_through_hook, _load_through_hook)
        for name in _FOLLOWED:
            noted, whole = getattr(view, name).take_log()
            missing = np.setdiff1d(
                _changed(before[name], getattr(state, name)), [] if noted is None else noted
            )
            if not whole and missing.size:
                i = missing[0]
                if not hooked:
                    how = (
                        f"write through state.{name} with NumPy, not np.asarray(state.{name}), a plain "
                        "view of it, or code that takes its memory directly (rng.shuffle, a compiled "
                        "function)"
                    )
                elif name == "cracked":
                    how = "a hook never writes cracked"
                else:
                    one = name.removesuffix("s")
                    how = f"write through hooks.set_{one} or note the write with hooks.note_{one}"
                raise self.blame(
                    key, "writes seen",
                    f"{event}() {when} changed {name}[{i}] from {before[name][i].item()!r} to "
                    f"{getattr(state, name)[i].item()!r} without noting it, so the compiled engine would "
                    f"not see the change ({how})",
                )  # fmt: skip
        return out


def _same(a: Result, b: Result) -> str:
    if a.stop_reason != b.stop_reason:
        return f"stop reasons {a.stop_reason!r} and {b.stop_reason!r}"
    if not np.array_equal(a.sizes, b.sizes):
        return f"avalanche sizes differ ({a.sizes[:8]} ... and {b.sizes[:8]} ...)"
    if not np.array_equal(a.crack_time, b.crack_time):
        return "crack times differ"
    for name in ("trigger", "sweeps"):
        if not np.array_equal(getattr(a, name), getattr(b, name)):
            return f"{name} differ"
    # The backends record the same forces bit for bit for one component; a component's own two
    # paths (a Python crack() and its hook) may round differently, as NumPy and a loop do: 1e-12
    # is the promise, and two paths that differ by more are caught (1e-9 let 5e-11 pass).
    for name in ("force", "force_after", "cracked_fraction"):
        if not np.allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=0.0):
            return f"{name.replace('_', ' ')} differ"
    return ""


def _watched_run(scene: Scene, components: Components, plan: _reference.LevelPlan) -> tuple[_Watch, Any, Any]:
    state, stream = initial_state(scene, components)
    watch = _Watch(scene, components, plan)
    return watch, watch.run(state, stream), state


def check_scene(scene: Scene, *, registry: Registry | None = None) -> ConformanceReport:
    """Run the conformance checks on the components of ``scene`` (keep it small: ~20 x 20).

    The components may be registered names or component objects
    (``Scene(crack=MyRule(alpha=0.9))``), in plain Python or with compiled
    hooks (:mod:`granular_crack.hooks`). A failure names the check, the
    component it blames (its scene field, name and class) and the seed.

    Parameters
    ----------
    scene : Scene
        A scene using the component under test; give it a stop rule
        (``max_avalanches`` or ``max_cracked_fraction``) to keep it short.
    registry : Registry or None, default None
        Where the components are looked up (None: the process-wide one).

    Returns
    -------
    ConformanceReport
        The checks passed and those skipped, with why.

    Raises
    ------
    ConformanceError
        A check fails; the message names the component blamed.
    """
    passed: list[str] = []
    skipped: dict[str, str] = {}
    components = build(scene, registry)
    for key, part in _laws(components.transfer):
        problem = _sample_problem(part, scene.seed, 1000)
        if problem:
            raise _blamed(scene, key, part, "transfer sample", problem)
    passed.append("transfer sample")
    graph = _check_graph(scene, components)
    passed.append("lattice graph")
    plan = _reference.LevelPlan(graph)

    state, _ = initial_state(scene, components)
    check, detail = _pile_problem(plan, state)
    if check:  # before the run the thresholds are the crack rule's, the shares the transfer rule's
        key = "crack" if check == "thresholds in range" else "transfer"
        raise _blamed(scene, key, getattr(components, key), check, f"before the run: {detail}")
    _check_totals(scene, components, plan, state, "before the run")

    watch, trace, state = _watched_run(scene, components, plan)
    if trace.stop_reason not in STOP_REASONS:
        _fail(
            scene, components, "stop rule", f"stop reason {trace.stop_reason!r} is not one of {STOP_REASONS}"
        )
    _check_totals(scene, components, plan, state, "after the run")
    passed += [
        "thresholds in range",
        "no negative shares",
        "no negative stress",
        "shares sum to one",
        "valid trigger",
        "valid selection",
        "writes seen",
    ]
    if components.lattice.conserves_level_totals:
        passed.append("level totals conserved")
    else:
        skipped["level totals conserved"] = f"lattice {components.lattice.name!r} does not claim conservation"

    check = "deterministic under a seed"
    again, _, _ = _watched_run(scene, components, plan)
    for (key, when, a), (_, _, b) in zip(watch.digests, again.digests, strict=False):
        if a != b:
            if not key:  # the initial pile: shares from the transfer rule, thresholds from the crack rule
                _fail(scene, components, check, f"two runs with seed {scene.seed} start from different piles")
            raise _blamed(
                scene, key, getattr(components, key), check,
                f"two runs with seed {scene.seed} differ after {_EVENT[key]}() {when}; "
                "draw random numbers only from the stream the engine gives, and keep no state between runs",
            )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BackendFallbackWarning)
        first = simulate(scene, backend="reference", registry=registry)
        second = simulate(scene, backend="reference", registry=registry)
    diff = _same(first, second)
    if diff:
        _fail(scene, components, check, f"two runs with seed {scene.seed}: {diff}")
    passed.append(check)

    why = compiled_support(components)
    if why:
        skipped["python and compiled paths agree"] = why
    else:
        compiled = simulate(scene, backend="numba", registry=registry)
        diff = _same(first, compiled)
        if diff:
            _blame(scene, components, first, diff)
        passed.append("python and compiled paths agree")
    return ConformanceReport(scene=scene, passed=tuple(passed), skipped=skipped)


def _compiled_run(scene: Scene, components: Components, python: tuple[str, ...]) -> Result:
    """The compiled engine's run of ``scene``, these components' Python methods forced."""
    from granular_crack.engine import numba_backend

    state, stream = initial_state(scene, components)
    limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
    trace = numba_backend.run(state, stream, components.crack, components.loading, limits, python=python)
    return Result.from_trace(scene, "numba", trace, state.crack_map(), 0.0)


def _blame(scene: Scene, components: Components, reference: Result, diff: str) -> None:
    """Fail "python and compiled paths agree", naming the component whose compiled path is wrong.

    The compiled engine runs a component's Python method instead of its
    declared compiled path (its hook), one at a time: the component whose
    Python method brings the run back to the reference one has a compiled
    path that does not do what its Python method does.
    """
    check = "python and compiled paths agree"
    for key, event, component, flag in (
        ("crack", "at_threshold", components.crack, "compiled_at_threshold"),
        ("crack", "crack", components.crack, "compiled_crack"),
        ("loading", "load", components.loading, "compiled_load"),
    ):
        if getattr(component, flag) and not _same(reference, _compiled_run(scene, components, (event,))):
            if event == "at_threshold":  # the declared test is the kernels' own, not a hook
                what = (
                    f"the compiled engine runs the paper's threshold test and its schedule ({flag} = "
                    "True), but its Python at_threshold() or select() does something else"
                )
            else:  # a compiled flag without a hook fails in the engine before this (numba_backend._hook)
                hook = getattr(hooks.declared_hook(component, f"{event}_hook"), "__name__", "?")
                what = (
                    f"the compiled engine runs its {event}_hook {hook!r} ({flag} = True), but its Python "
                    f"{event}() does something else"
                )
            raise _blamed(
                scene, key, component, check,
                f"{what} ({diff} between the reference and numba backends; with its Python {event}() "
                "on the compiled engine the runs agree)",
            )  # fmt: skip
    _fail(scene, components, check, f"reference and numba backends: {diff}")


# -- hypothesis strategies ----------------------------------------------------------------------


def seeds() -> SearchStrategy[int]:
    """Seeds of a run, ``0 .. 2**32 - 1``.

    Returns
    -------
    SearchStrategy of int
        A hypothesis strategy.
    """
    from hypothesis import strategies as st

    return st.integers(min_value=0, max_value=2**32 - 1)


def scenes(
    *,
    max_width: int = 10,
    max_height: int = 10,
    max_avalanches: int = 40,
    **fixed: Any,
) -> SearchStrategy[Scene]:
    """Small scenes with a stop rule; keyword arguments fix any :class:`Scene` field.

    For example ``scenes(q_distribution="beta", q_params={"a": 2.0})``.

    Parameters
    ----------
    max_width, max_height : int, optional
        Largest lattice width and height (grains).
    max_avalanches : int, optional
        Largest stop rule ``max_avalanches``.
    **fixed : Any
        Scene fields to fix; each value may itself be a strategy (``beta=st.just(0.0)``).
        A component object fixes the scene fields it takes too (``alpha`` of
        ``crack=ThresholdCrackRule(alpha=0.8)``).

    Returns
    -------
    SearchStrategy of Scene
        A hypothesis strategy.
    """
    from hypothesis import strategies as st

    unit = st.floats(min_value=0.0, max_value=1.0, allow_nan=False)
    fields: dict[str, Any] = {
        "width": st.integers(3, max_width),
        "height": st.integers(1, max_height),
        "alpha": unit,
        "beta": unit,
        "seed": seeds(),
        "max_avalanches": st.integers(1, max_avalanches),
    }
    for key, value in fixed.items():
        fields[key] = value if isinstance(value, st.SearchStrategy) else st.just(value)
        # A component object keeps its own parameters: the scene fields it takes are its values
        # (a scene that contradicts it is refused, components.build).
        for name in getattr(type(value), "scene_parameters", ()):
            if name in fields and name not in fixed and hasattr(value, name):
                fields[name] = st.just(getattr(value, name))
    return st.fixed_dictionaries(fields).map(lambda kw: Scene(**kw))


def layered_children(
    max_levels: int = 5, max_width: int = 5
) -> SearchStrategy[tuple[list[list[int]], list[int], int]]:
    """Random layered DAGs as ``(children, column, n_columns)`` for :meth:`LatticeGraph.from_children`.

    Grains are numbered level by level; every grain below the top has at least
    one parent in the level above and edges join consecutive levels only, so
    every level carries the whole piston force. Top grains have columns
    ``0 .. n_columns - 1``; deeper grains a random column.

    Parameters
    ----------
    max_levels : int, optional
        Largest number of levels.
    max_width : int, optional
        Largest number of grains in a level.

    Returns
    -------
    SearchStrategy of tuple of (list of list of int, list of int, int)
        A hypothesis strategy.
    """
    from hypothesis import strategies as st

    @st.composite
    def build_dag(draw: Any) -> tuple[list[list[int]], list[int], int]:
        widths = draw(st.lists(st.integers(1, max_width), min_size=1, max_size=max_levels))
        starts = np.concatenate([[0], np.cumsum(widths)]).tolist()
        n = starts[-1]
        children: list[list[int]] = [[] for _ in range(n)]
        for lvl in range(len(widths) - 1):
            upper = range(starts[lvl], starts[lvl + 1])
            lower = range(starts[lvl + 1], starts[lvl + 2])
            for c in lower:  # every lower grain gets a parent
                children[draw(st.sampled_from(upper))].append(c)
            for p in upper:  # and every upper grain some children
                extra = draw(st.lists(st.sampled_from(lower), max_size=3))
                if not children[p] and not extra:
                    extra = [draw(st.sampled_from(lower))]
                children[p] = sorted(set(children[p]) | set(extra))
        n_columns = widths[0]
        column = list(range(n_columns)) + [draw(st.integers(0, n_columns - 1)) for _ in range(n - n_columns)]
        return children, column, n_columns

    return build_dag()


def lattice_graphs(max_levels: int = 5, max_width: int = 5) -> SearchStrategy[LatticeGraph]:
    """Random layered :class:`LatticeGraph` objects (see :func:`layered_children`).

    Parameters
    ----------
    max_levels : int, optional
        Largest number of levels.
    max_width : int, optional
        Largest number of grains in a level.

    Returns
    -------
    SearchStrategy of LatticeGraph
        A hypothesis strategy.
    """
    return layered_children(max_levels, max_width).map(
        lambda t: LatticeGraph.from_children(t[0], column=t[1], n_columns=t[2])
    )


# -- fake distributions -------------------------------------------------------------------------


def make_distribution(
    root: Any,
    name: str,
    version: str = "0.1.0",
    entry_points: dict[str, str] | None = None,
    files: dict[str, str] | None = None,
) -> Any:
    """Write an installed-looking distribution into folder ``root`` (no pip needed).

    Creates ``root/<name>-<version>.dist-info`` with ``METADATA`` and an
    ``entry_points.txt`` for the group ``granular_crack``, and the source
    ``files`` (relative path -> text). Put ``root`` on ``sys.path`` and
    ``importlib.metadata`` finds it, as it finds a pip-installed one; tests
    of entry-point loading use it with pytest's ``monkeypatch.syspath_prepend``.

    Parameters
    ----------
    root : str or path-like
        The folder to write into (created if missing).
    name : str
        The distribution's name.
    version : str, default "0.1.0"
        Its version.
    entry_points : dict of str to str or None, default None
        Entry point name -> ``"module:object"``, in the group ``granular_crack``.
    files : dict of str to str or None, default None
        Source files to write under ``root``, relative path -> text.

    Returns
    -------
    importlib.metadata.Distribution
        The distribution written.
    """
    import importlib.metadata
    from pathlib import Path

    from granular_crack.hookspecs import ENTRY_POINT_GROUP

    root = Path(root)
    for rel, text in (files or {}).items():
        target = root / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text)
    info = root / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = [f"[{ENTRY_POINT_GROUP}]"] + [f"{k} = {v}" for k, v in (entry_points or {}).items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    return importlib.metadata.PathDistribution(info)
