"""The simulation engine: scene -> components -> state -> backend kernel -> result.

Every run goes through one chunked driver, :class:`~granular_crack.engine.driver.Run`.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from granular_crack.components import build
from granular_crack.engine import reference
from granular_crack.engine.driver import (
    BackendFallbackError,
    BackendFallbackWarning,
    PrecisionLimitWarning,
    Run,
    choose_backend,
    compiled_support,
    component_path,
    initial_state,
    not_chunkable,
    paths,
)
from granular_crack.engine.progress import Progress, ProgressBar, ProgressCallback, watch
from granular_crack.engine.state import PileState
from granular_crack.lattice import LatticeGraph
from granular_crack.registry import Registry
from granular_crack.result import Result
from granular_crack.scene import Scene

__all__ = [
    "BackendFallbackError",
    "BackendFallbackWarning",
    "PileState",
    "PrecisionLimitWarning",
    "Progress",
    "ProgressBar",
    "ProgressCallback",
    "Run",
    "choose_backend",
    "compiled_support",
    "component_path",
    "graph_stress",
    "initial_state",
    "paths",
    "simulate",
    "stress_field",
]


def simulate(
    scene: Scene,
    backend: str | None = None,
    progress: ProgressCallback | bool | None = None,
    *,
    registry: Registry | None = None,
    strict: bool = False,
) -> Result:
    """Run ``scene`` avalanche by avalanche until its stop rule fires.

    Parameters
    ----------
    scene : Scene
        What to run.
    backend : {"numba", "reference"} or None, default None
        Overrides ``scene.backend``. Both give the same crack times and sizes for the same scene. If
        ``"numba"`` cannot run a component (it runs every component
        written against this package's interfaces, plain-Python methods at
        their events), the run falls back to ``"reference"`` with a
        :class:`BackendFallbackWarning`, and ``Result.backend`` says
        ``"reference"``.
    progress : callable or bool or None, default None
        Called with a :class:`~granular_crack.engine.progress.Progress`
        at the start, a few times a second from a watcher thread while the
        run goes on, and once at the end (``done=True``). It only reads
        the pile: the result is the same with or without it. ``True``
        draws a :class:`~granular_crack.engine.progress.ProgressBar`
        (tqdm.auto: a widget in Jupyter, text elsewhere).
    registry : Registry or None, default None
        Where component names are looked up (None: the
        process-wide :func:`granular_crack.registry.get_registry`).
    strict : bool, default False
        Make a fallback to the reference backend an error
        (:class:`BackendFallbackError`) instead of a warning.

    Returns
    -------
    Result
        The run: its per-avalanche columns, crack map and stop reason.

    Raises
    ------
    ValueError
        ``scene.snapshot_every`` set on a scene that is not an exact run, or
        a component that rejects its parameters (the message names them).
    BackendFallbackError
        ``strict`` and the compiled backend cannot run a component.
    """
    start = time.perf_counter()
    if scene.snapshot_every is not None:
        why = not_chunkable(scene)
        if why:
            raise ValueError(f"snapshot_every={scene.snapshot_every!r} needs an exact run: {why}")
    run = Run(scene, backend, registry=registry, strict=strict)
    with watch(
        run.trace.sizes,
        run.state.cracked,
        progress,
        max_avalanches=scene.max_avalanches,
        max_cracked_fraction=scene.max_cracked_fraction,
    ) as finish:
        while not run.done:
            run.advance_to_snapshot()  # without snapshots: the whole run in one chunk
        finish(run.t, float(run.trace.cracked_fraction[run.t - 1]) if run.t else 0.0)
    run.elapsed = time.perf_counter() - start  # set-up and compilation included
    return run.result()


def stress_field(scene: Scene, *, registry: Registry | None = None) -> NDArray[np.float64]:
    """Stress under ``f_k = 1`` before any crack, ``ndarray(float64, lattice shape)``.

    The same initial shares as ``simulate(scene)`` uses.

    Parameters
    ----------
    scene : Scene
        The lattice and the transfer rule (and seed) whose field it is.
    registry : Registry or None, default None
        Where component names are looked up (None: the process-wide one).

    Returns
    -------
    ndarray of float64, lattice shape
        The stress of every grain, in units of the piston force per column.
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

    Parameters
    ----------
    graph : LatticeGraph
        The lattice (``Lattice.graph()`` or ``PileState.graph``).
    f : ndarray of float64, shape (L,)
        Force on each column's top grain (units of the threshold).
    share : ndarray of float64, shape (E,)
        Share of its parent's load per edge.

    Returns
    -------
    ndarray of float64, shape (N,)
        The stress of every grain (units of the threshold).
    """
    return reference.stress_field(graph, f, share)
