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
naming the failed property and returns a :class:`ConformanceReport` of what
it checked and what it skipped (with why). The properties:

- the transfer rule's ``sample`` returns the asked shape, values in [0, 1],
  and the same values for the same generator state;
- the lattice's graph is deterministic, topologically ordered, with
  columns in range;
- no stress and no share is ever negative, and every grain's shares sum to
  one, before the run and after it;
- every level (row) carries the total piston force, before and after the
  run, where the lattice claims it (``Lattice.conserves_level_totals``);
- the run stops with one of the engine's stop reasons, and two runs with the
  same seed give identical results;
- where the compiled backend can run the components, it gives the same
  crack times, avalanche sizes and forces as the Python (reference) path.

Hypothesis is needed only for the strategies (``pip install hypothesis``).
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np

from granular_crack.components import Components, build
from granular_crack.engine import BackendFallbackWarning, compiled_support, initial_state, simulate
from granular_crack.engine import reference as _reference
from granular_crack.engine.trace import STOP_REASONS, Limits
from granular_crack.lattice.base import LatticeGraph
from granular_crack.result import Result
from granular_crack.scene import Scene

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


def _fail(scene: Scene, check: str, detail: str) -> None:
    components = (
        f"lattice={scene.lattice!r}, transfer={scene.transfer!r}, q_distribution={scene.q_distribution!r}, "
    )
    components += f"crack={scene.crack!r}, loading={scene.loading!r}"
    raise ConformanceError(
        f"conformance check {check!r} failed for {components} (seed={scene.seed}): {detail}"
    )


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
    law = getattr(rule, "distribution", None)
    if law is not None and callable(getattr(law, "sample", None)):
        check_transfer_rule(law, seed, n)
    label = f"{getattr(rule, 'interface', 'transfer rule')} {rule.name!r}"
    for size in (0, 1, n):
        a = np.asarray(rule.sample(np.random.default_rng(seed), size), dtype=np.float64)
        if a.shape != (size,):
            raise ConformanceError(f"{label}: sample(rng, {size}) has shape {a.shape}")
        if size and not ((a >= 0.0).all() and (a <= 1.0).all()):
            raise ConformanceError(f"{label}: sample() returned values outside [0, 1]")
        b = np.asarray(rule.sample(np.random.default_rng(seed), size), dtype=np.float64)
        if not np.array_equal(a, b):
            raise ConformanceError(
                f"{label}: sample() gave different values for the same seed; "
                "draw every random number from the rng argument"
            )


def _check_graph(scene: Scene, components: Components) -> LatticeGraph:
    graph = components.lattice.graph()
    again = components.lattice.graph()
    for field in ("child_ptr", "child_idx", "parent_ptr", "parent_idx", "parent_edge", "column", "level"):
        if not np.array_equal(getattr(graph, field), getattr(again, field)):
            _fail(scene, "lattice deterministic", f"graph().{field} differs between two calls")
    n = graph.n_grains
    if int(np.prod(graph.shape)) != n:
        _fail(scene, "lattice shape", f"shape {graph.shape} does not hold {n} grains")
    parents = np.repeat(np.arange(n), graph.n_children())
    if graph.n_edges and not (graph.child_idx > parents).all():
        _fail(scene, "lattice topological order", "some child is numbered below its parent")
    if n and not ((graph.column >= 0).all() and (graph.column < graph.n_columns).all()):
        _fail(scene, "lattice columns", f"columns must lie in 0 .. {graph.n_columns - 1}")
    return graph


def _check_field(scene: Scene, components: Components, when: str, graph: LatticeGraph, state: Any) -> None:
    share = state.share
    if (share < 0.0).any():
        _fail(scene, "no negative shares", f"{when}: share {share.min()!r} < 0")
    n_children = graph.n_children()
    sums = np.add.reduceat(share, graph.child_ptr[:-1][n_children > 0]) if graph.n_edges else np.zeros(0)
    if sums.size and not np.allclose(sums, 1.0, rtol=0.0, atol=1e-12):
        _fail(
            scene, "shares sum to one", f"{when}: a grain's shares sum to {sums[np.argmax(abs(sums - 1))]!r}"
        )
    stress = _reference.stress_field(graph, state.f, share)
    if (stress < 0.0).any():
        _fail(scene, "no negative stress", f"{when}: stress {stress.min()!r} < 0")
    if components.lattice.conserves_level_totals:
        totals = level_totals(graph, stress)
        top = totals[0]
        if not np.allclose(totals, top, rtol=RTOL, atol=RTOL * abs(top)):
            worst = int(np.argmax(abs(totals - top)))
            _fail(
                scene,
                "level totals conserved",
                f"{when}: level {worst} carries {totals[worst]!r}, the top level {top!r} "
                f"(set conserves_level_totals = False on a lattice that does not conserve load)",
            )


def _same(a: Result, b: Result) -> str:
    if a.stop_reason != b.stop_reason:
        return f"stop reasons {a.stop_reason!r} and {b.stop_reason!r}"
    if not np.array_equal(a.sizes, b.sizes):
        return f"avalanche sizes differ ({a.sizes[:8]} ... and {b.sizes[:8]} ...)"
    if not np.array_equal(a.crack_time, b.crack_time):
        return "crack times differ"
    if not np.allclose(a.force, b.force, rtol=1e-9, atol=0.0):
        return "forces differ"
    return ""


def check_scene(scene: Scene, *, registry: Registry | None = None) -> ConformanceReport:
    """Run the conformance checks on the components ``scene`` names (keep it small: ~20 x 20).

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
        A check fails; the message names the components.
    """
    passed: list[str] = []
    skipped: dict[str, str] = {}
    components = build(scene, registry)
    check_transfer_rule(components.transfer, seed=scene.seed)
    passed.append("transfer sample")
    graph = _check_graph(scene, components)
    passed.append("lattice graph")

    state, stream = initial_state(scene, components)
    _check_field(scene, components, "before the run", graph, state)
    limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
    trace = _reference.run(state, stream, components.crack, components.loading, limits)
    if trace.stop_reason not in STOP_REASONS:
        _fail(scene, "stop rule", f"stop reason {trace.stop_reason!r} is not one of {STOP_REASONS}")
    if (trace.sizes < 1).any():
        _fail(scene, "avalanche sizes", "an avalanche cracked no grain")
    _check_field(scene, components, "after the run", graph, state)
    passed += ["no negative stress", "shares sum to one"]
    if components.lattice.conserves_level_totals:
        passed.append("level totals conserved")
    else:
        skipped["level totals conserved"] = f"lattice {scene.lattice!r} does not claim conservation"

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BackendFallbackWarning)
        first = simulate(scene, backend="reference", registry=registry)
        second = simulate(scene, backend="reference", registry=registry)
    diff = _same(first, second)
    if diff:
        _fail(scene, "deterministic under a seed", f"two runs with seed {scene.seed}: {diff}")
    passed.append("deterministic under a seed")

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
    """Fail "python and compiled paths agree", naming the component whose declaration is wrong.

    The compiled engine runs a component's Python method instead of its
    declared compiled path, one at a time: the component whose Python
    method brings the run back to the reference one declares a compiled
    path that does not do what its Python method does.
    """
    check = "python and compiled paths agree"
    for key, event, component, flag in (
        ("crack", "crack", components.crack, "compiled_crack"),
        ("loading", "load", components.loading, "compiled_load"),
    ):
        if getattr(component, flag) and not _same(reference, _compiled_run(scene, components, (event,))):
            raise ConformanceError(
                f"conformance check {check!r} failed for {key}={getattr(scene, key)!r} "
                f"({type(component).__qualname__}, seed={scene.seed}): it declares {flag} = True, but "
                f"its Python {event}() does something else ({diff} between the reference and numba "
                f"backends; with its Python {event}() on the compiled engine the runs agree)"
            )
    _fail(scene, check, f"reference and numba backends: {diff}")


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
