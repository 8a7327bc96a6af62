"""The simulation engine: scene -> components -> state -> backend kernel -> result."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from granular_crack.components import Components, build
from granular_crack.engine import numba_backend, reference
from granular_crack.engine.memory import check_memory
from granular_crack.engine.progress import Progress, ProgressBar, ProgressCallback, watch
from granular_crack.engine.state import PileState
from granular_crack.engine.stream import VariateStream
from granular_crack.engine.trace import Limits, Trace
from granular_crack.lattice import LatticeGraph
from granular_crack.registry import Registry
from granular_crack.result import Result
from granular_crack.scene import BACKENDS, THRESHOLD_RANGE, Scene

__all__ = [
    "BackendFallbackWarning",
    "PileState",
    "Progress",
    "ProgressBar",
    "ProgressCallback",
    "compiled_support",
    "graph_stress",
    "simulate",
    "stress_field",
]

_BACKENDS = {"reference": reference.run, "numba": numba_backend.run}


class BackendFallbackWarning(UserWarning):
    """The compiled backend cannot run a scene's components; the reference backend runs it."""


def compiled_support(components: Components) -> str:
    """Why the compiled backend cannot run ``components``, or ``""`` if it can.

    The compiled kernels implement the threshold crack rule (any per-grain
    thresholds; the rule says so through ``kernel_parameters()``) and the
    loading protocols whose ``compiled`` is True. Lattices and transfer rules
    never need a compiled path: the kernels read the lattice's arrays and the
    variates come from the transfer rule's vectorised ``sample`` in blocks.
    """
    crack, loading = components.crack, components.loading
    if crack.kernel_parameters() is None:
        return f"crack rule {crack.name!r} has no compiled path (kernel_parameters() returns None)"
    if not loading.compiled:
        return f"loading protocol {loading.name!r} has no compiled path (compiled is False)"
    return ""


def choose_backend(
    scene: Scene, components: Components, backend: str | None = None
) -> tuple[str, Callable[..., Trace], dict[str, Any]]:
    """The backend that runs ``scene``, its run function and the scene's options for it.

    ``backend`` overrides ``scene.backend``. If ``"numba"`` cannot run a
    component (a crack rule or loading protocol without a compiled path),
    the choice falls back to ``"reference"`` with a
    :class:`BackendFallbackWarning`. Every way of running a scene (a plain
    run, a checkpointed one) goes through here, so all run it alike.
    """
    backend = scene.backend if backend is None else backend
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is not allowed: backend must be one of {', '.join(BACKENDS)}")
    if backend == "numba":
        why = compiled_support(components)
        if why:
            # A component written in plain Python still runs with the default
            # engine; Result.backend records what actually ran.
            warnings.warn(
                f"backend='numba' cannot run this scene ({why}); running it on backend='reference'",
                BackendFallbackWarning,
                stacklevel=3,
            )
            backend = "reference"
    if backend == "reference":
        # Refuse rather than silently run another model than the scene asks for.
        numba_only = {
            "tolerance": (scene.tolerance, 0.0),
            "precision": (scene.precision, "float64"),
            "force_step": (scene.force_step, 0.0),
        }
        for name, (value, exact) in numba_only.items():
            if value != exact:
                raise ValueError(
                    f"{name}={value!r} is implemented by the numba backend only, and this scene runs "
                    f"on backend='reference'; use {name}={exact!r} there"
                )
    options: dict[str, Any] = {}
    if backend == "numba":
        options = {
            "check_every": scene.check_every,
            "tolerance": scene.tolerance,
            "recompute_every": scene.recompute_every,
            "precision": scene.precision,
            "force_step": scene.force_step,
        }
    return backend, _BACKENDS[backend], options


def initial_state(scene: Scene, components: Components) -> tuple[PileState, VariateStream]:
    """The pile before any crack, and the variate stream that continues its random numbers.

    Random numbers come from ``numpy.random.default_rng(scene.seed)`` in a
    fixed order: initial shares, then thresholds, then the variate stream.
    """
    check_memory(scene)
    rng = np.random.default_rng(scene.seed)
    graph = components.lattice.graph()
    share = components.transfer.initial_shares(graph, rng)
    thresholds = np.ascontiguousarray(components.crack.thresholds(graph, rng), dtype=np.float64)
    low, high = THRESHOLD_RANGE  # beyond it float64 loads overflow or underflow
    if thresholds.shape != (graph.n_grains,) or not ((thresholds >= low) & (thresholds <= high)).all():
        raise ValueError(
            f"crack rule {components.crack.name!r}: thresholds must be in [{low:g}, {high:g}] "
            f"and of shape ({graph.n_grains},)"
        )
    state = PileState(
        graph=graph,
        f=np.ones(graph.n_columns, dtype=np.float64),
        share=share,
        thresholds=thresholds,
        cracked=np.zeros(graph.n_grains, dtype=np.bool_),
        crack_time=np.zeros(graph.n_grains if scene.crack_map else 0, dtype=np.int64),
        stress=np.zeros(graph.n_grains, dtype=np.float64),
    )
    return state, VariateStream(components.transfer, rng)


def simulate(
    scene: Scene,
    backend: str | None = None,
    progress: ProgressCallback | bool | None = None,
    *,
    registry: Registry | None = None,
) -> Result:
    """Run ``scene`` avalanche by avalanche until its stop rule fires.

    Args:
        scene: what to run.
        backend: overrides ``scene.backend`` (``"numba"`` or ``"reference"``).
            Both give the same crack times and sizes for the same scene. If
            ``"numba"`` cannot run a component (a crack rule or loading
            protocol without a compiled path), the run falls back to
            ``"reference"`` with a :class:`BackendFallbackWarning`, and
            ``Result.backend`` says ``"reference"``.
        progress: called with a :class:`~granular_crack.engine.progress.Progress`
            at the start, a few times a second from a watcher thread while the
            run goes on, and once at the end (``done=True``). It only reads
            the pile: the result is the same with or without it. ``True``
            draws a :class:`~granular_crack.engine.progress.ProgressBar`
            (tqdm.auto: a widget in Jupyter, text elsewhere).
        registry: where component names are looked up (default: the
            process-wide :func:`granular_crack.registry.get_registry`).
    """
    if scene.snapshot_every is not None:
        return _simulate_with_snapshots(scene, backend, progress, registry)
    start = time.perf_counter()
    components = build(scene, registry)
    backend, run, options = choose_backend(scene, components, backend)
    state, stream = initial_state(scene, components)
    limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
    # The trace is made here so that the progress watcher can read its sizes as they fill in.
    trace = Trace.empty(limits.capacity(state.graph.n_grains))
    with watch(
        trace.sizes,
        state.cracked,
        progress,
        max_avalanches=scene.max_avalanches,
        max_cracked_fraction=scene.max_cracked_fraction,
    ) as finish:
        trace = run(state, stream, components.crack, components.loading, limits, trace=trace, **options)
        finish(trace.force.shape[0], float(trace.cracked_fraction[-1]) if trace.force.shape[0] else 0.0)
    return Result.from_trace(scene, backend, trace, state.crack_map(), time.perf_counter() - start)


def _simulate_with_snapshots(
    scene: Scene, backend: str | None, progress: ProgressCallback | bool | None, registry: Registry | None
) -> Result:
    """``simulate`` in chunks of ``scene.snapshot_every`` avalanches, a snapshot after each."""
    from granular_crack.engine.checkpoint import Checkpointed, not_chunkable

    why = not_chunkable(scene)
    if why:
        raise ValueError(f"snapshot_every={scene.snapshot_every!r} needs an exact run: {why}")
    every = int(scene.snapshot_every)  # type: ignore[arg-type]
    run = Checkpointed(scene, backend, registry=registry)
    with watch(
        run.trace.sizes,
        run.state.cracked,
        progress,
        max_avalanches=scene.max_avalanches,
        max_cracked_fraction=scene.max_cracked_fraction,
    ) as finish:
        while not run.done:
            run.advance_to_snapshot(every)
        finish(run.t, float(run.trace.cracked_fraction[run.t - 1]) if run.t else 0.0)
    return run.result()


def stress_field(scene: Scene, *, registry: Registry | None = None) -> NDArray[np.float64]:
    """Stress under ``f_k = 1`` before any crack, ``ndarray(float64, lattice shape)``.

    The same initial shares as ``simulate(scene)`` uses.
    """
    components = build(scene, registry)
    state, _ = initial_state(scene, components)
    return reference.stress_field(state.graph, state.f, state.share).reshape(state.graph.shape)


def graph_stress(
    graph: LatticeGraph, f: NDArray[np.float64], share: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The stress of every grain, ``ndarray(float64, (N,))``, for any piston force and shares.

    The propagation of ``docs/model.md`` ("Stress transfer"), level by
    level: a grain of the top level carries its column's ``f``, and each
    grain passes ``share[e]`` of its load down edge ``e`` (cracks are in the
    shares: a crack reroutes them). For loading protocols and analyses that
    need the field of another force, e.g. the stress per unit force added
    to every column. Plain NumPy, the reference backend's propagation.

    Args:
        graph: the lattice (``Lattice.graph()`` or ``PileState.graph``).
        f: ``(L,)`` force on each column's top grain (units of the threshold).
        share: ``(E,)`` share of its parent's load per edge.
    """
    return reference.stress_field(graph, f, share)
