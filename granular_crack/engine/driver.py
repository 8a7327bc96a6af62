"""The chunked driver every run goes through: scene -> components -> state -> backend kernel -> result.

A plain run, a run with snapshots and a checkpointed run are the same
:class:`Run`, advanced in chunks of avalanches (a plain run in one chunk);
the checkpoint module only adds saving and restoring.
"""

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
from granular_crack.engine.state import PileState, column_mean
from granular_crack.engine.stream import VariateStream
from granular_crack.engine.trace import Limits, Trace
from granular_crack.errors import ComponentError
from granular_crack.lattice.base import Lattice, LatticeGraph
from granular_crack.registry import Registry
from granular_crack.result import Result, Snapshots
from granular_crack.scene import BACKENDS, THRESHOLD_RANGE, Scene

_BACKENDS = {"reference": reference.run, "numba": numba_backend.run}


class BackendFallbackWarning(UserWarning):
    """The compiled backend cannot run a scene's components; the reference backend runs it."""


class BackendFallbackError(ValueError):
    """``strict=True``, and the compiled backend cannot run a scene's components."""


class PrecisionLimitWarning(RuntimeWarning):
    """A run stopped with ``precision_limit``: float64 ran out of range before the model did."""


PRECISION_LIMIT = (
    "stopped with precision_limit at nu={nu:.4g}: a column force fell out of float64's range beside "
    "the others (alpha^k below about 1e-230 for a column cracked k times more than another); the "
    "avalanches so far are the model's, the ones after would not be; a larger alpha goes further "
    "(with 0 < alpha < 1 a zero column force can only be a lost one: a rule or protocol that sets "
    "one to 0 stops here too)"
)


def compiled_support(components: Components) -> str:
    """Why the compiled backend cannot run ``components``, or ``""`` if it can.

    The compiled engine keeps the field for every component: it runs a
    plain-Python ``at_threshold()`` and ``select()``, ``crack()`` or
    ``load()`` at its events. Lattices and transfer rules never need a
    compiled path: the kernels read the lattice's arrays and the variates
    come from the transfer rule's vectorised ``sample`` in blocks.

    Parameters
    ----------
    components : Components
        The run's components, built from its scene.

    Returns
    -------
    str
        The reason, or ``""``.
    """
    return numba_backend.supports(components.crack, components.loading)


def component_path(component: Any) -> str:
    """Which path a component (or component class) takes on the compiled backend, in a few words.

    Read from what it declares (``compiled_at_threshold``, ``compiled_crack``,
    ``compiled_load``); lattices, transfer rules and q laws always feed the
    compiled engine (arrays, variates drawn in blocks).

    Parameters
    ----------
    component : Any
        A component or component class.

    Returns
    -------
    str
        The path, for ``scene check``.
    """
    if hasattr(component, "compiled_at_threshold"):
        python = [
            method
            for method, compiled in (
                ("at_threshold()/select()", component.compiled_at_threshold),
                ("crack()", component.compiled_crack),
            )
            if not compiled
        ]
        return f"compiled engine, python {' and '.join(python)} per sweep" if python else "compiled"
    if hasattr(component, "compiled_load"):
        return "compiled" if component.compiled_load else "compiled engine, python load() per avalanche"
    return "compiled"


def paths(components: Components) -> dict[str, str]:
    """:func:`component_path` of each component of a run (``scene check`` prints them).

    Parameters
    ----------
    components : Components
        The run's components, built from its scene.

    Returns
    -------
    dict of str to str
        Interface -> path.
    """
    return {
        "lattice": component_path(components.lattice),
        "transfer": component_path(components.transfer),
        "crack": component_path(components.crack),
        "loading": component_path(components.loading),
    }


def choose_backend(
    scene: Scene, components: Components, backend: str | None = None, strict: bool = False
) -> tuple[str, Callable[..., Trace], dict[str, Any]]:
    """The backend that runs ``scene``, its run function and the scene's options for it.

    If ``"numba"`` cannot run a component (:func:`compiled_support` names
    why; it runs every component this package knows of), the choice falls back to ``"reference"`` with a
    :class:`BackendFallbackWarning`, or, with ``strict``, raises
    :class:`BackendFallbackError`. Every way of running a scene (a plain
    run, a checkpointed one) goes through here, so all run it alike.

    Parameters
    ----------
    scene : Scene
        What to run.
    components : Components
        The run's components, built from its scene.
    backend : str or None, optional
        Overrides ``scene.backend``.
    strict : bool, optional
        Make a fallback an error.

    Returns
    -------
    tuple of (str, callable, dict of str to Any)
        The backend's name, its run function and its options.
    """
    backend = scene.backend if backend is None else backend
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is not allowed: backend must be one of {', '.join(BACKENDS)}")
    if backend == "numba":
        why = compiled_support(components)
        if why and strict:
            raise BackendFallbackError(
                f"strict=True: backend='numba' cannot run this scene ({why}); run it with backend='reference'"
            )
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


def lattice_graph(lattice: Lattice) -> LatticeGraph:
    """``lattice.graph()``, checked to be a :class:`~granular_crack.lattice.LatticeGraph`.

    Parameters
    ----------
    lattice : Lattice
        The scene's lattice.

    Returns
    -------
    LatticeGraph
        Its graph.

    Raises
    ------
    ComponentError
        ``graph()`` returned something else.
    """
    graph = lattice.graph()
    if not isinstance(graph, LatticeGraph):
        shown = repr(graph) if len(repr(graph)) <= 60 else f"a {type(graph).__name__}"
        raise ComponentError(
            f"lattice {getattr(lattice, 'name', type(lattice).__name__)!r}: graph() returned {shown}; it "
            "must return a granular_crack.lattice.LatticeGraph"
        )
    return graph


def initial_state(scene: Scene, components: Components) -> tuple[PileState, VariateStream]:
    """The pile before any crack, and the variate stream that continues its random numbers.

    Random numbers come from ``numpy.random.default_rng(scene.seed)`` in a
    fixed order: initial shares, then thresholds, then the variate stream.

    Parameters
    ----------
    scene : Scene
        What to run (its seed and precision are read).
    components : Components
        The run's components, built from its scene.

    Returns
    -------
    tuple of (PileState, VariateStream)
        The state and the stream.
    """
    check_memory(scene)
    rng = np.random.default_rng(scene.seed)
    graph = lattice_graph(components.lattice)
    share = components.transfer.initial_shares(graph, rng)
    thresholds = np.ascontiguousarray(components.crack.thresholds(graph, rng), dtype=np.float64)
    low, high = THRESHOLD_RANGE  # beyond it float64 loads overflow or underflow
    what = f"crack rule {components.crack.name!r} ({type(components.crack).__qualname__}): thresholds()"
    if thresholds.shape != (graph.n_grains,):
        raise ComponentError(
            f"{what} returned an array of shape {thresholds.shape}; it must return one threshold per "
            f"grain, shape ({graph.n_grains},)"
        )
    bad = np.flatnonzero(~((thresholds >= low) & (thresholds <= high)))  # NaN is out of range too
    if bad.size:
        raise ComponentError(
            f"{what} returned {float(thresholds[bad[0]])!r} for grain {int(bad[0])}; thresholds must be "
            f"in [{low:g}, {high:g}]"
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
    stream = VariateStream(components.transfer, rng)
    state.stream = stream
    return state, stream


def not_chunkable(scene: Scene) -> str:
    """Why a run of ``scene`` in chunks would differ from one in a single call, or ``""``.

    Every kernel call starts from an exactly recomputed field and an extremal
    loading step, which an approximate (``tolerance``) or force-stepped run
    never does mid-run.

    Parameters
    ----------
    scene : Scene
        The scene.

    Returns
    -------
    str
        The reason, or ``""``.
    """
    for name, value in (("tolerance", scene.tolerance), ("force_step", scene.force_step)):
        if value > 0:
            return f"{name}={value!r} (it must be 0)"
    return ""


class Run:
    """A run of ``scene`` that advances in chunks of avalanches.

    Parameters
    ----------
    scene : Scene
        What to run.
    backend : str or None, optional
        Overrides ``scene.backend``; chosen by :func:`choose_backend`
        (a component the compiled engine refused would fall back to ``"reference"``; none is now).
    registry : Registry or None, optional
        Where component names are looked up (default: the process-wide one).
    strict : bool, optional
        Make such a fallback an error (:class:`BackendFallbackError`).
    """

    def __init__(
        self,
        scene: Scene,
        backend: str | None = None,
        *,
        registry: Registry | None = None,
        strict: bool = False,
    ) -> None:
        self.scene = scene
        self.components: Components = build(scene, registry)
        self.backend, self._run, self._options = choose_backend(scene, self.components, backend, strict)
        self.state, self.stream = initial_state(scene, self.components)
        self.limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
        self.trace = Trace.empty(self.limits.capacity(self.state.graph.n_grains))
        self.t = 0
        self.stop_reason = ""
        self.elapsed = 0.0
        self.snapshots: list[tuple[int, NDArray[np.float64]]] = []
        self.info: dict[str, str] = {}

    @property
    def done(self) -> bool:
        """True once the run's stop rule has fired."""
        return bool(self.stop_reason)

    def advance_to_snapshot(self, avalanches: int | None = None) -> None:
        """:meth:`advance`, stopping at the scene's next snapshot.

        A snapshot is taken after every ``scene.snapshot_every`` avalanches and
        after the last one, however the run is cut into chunks (and saved and
        resumed between them).

        Parameters
        ----------
        avalanches : int or None, optional
            At most this many more avalanches (None: no limit).
        """
        every = self.scene.snapshot_every
        if every is not None:
            left = every - self.t % every
            avalanches = left if avalanches is None else min(avalanches, left)
        self.advance(avalanches)
        due = every is not None and self.t > 0 and (self.t % every == 0 or self.done)
        if due and not (self.snapshots and self.snapshots[-1][0] == self.t):
            self.snapshot()

    def snapshot(self) -> None:
        """Keep the true stress field now (after avalanche ``t``) for ``Result.snapshots``."""
        mean_f = column_mean(self.state.f)
        # The true scale after the last avalanche, robust to a renormalised f.
        scale = float(self.trace.force_after[self.t - 1]) / mean_f if self.t and mean_f > 0 else 0.0
        stress = scale * self.state.stress.astype(np.float64)
        self.snapshots.append((self.t, stress.reshape(self.state.graph.shape)))

    def advance(self, avalanches: int | None = None) -> None:
        """Run more avalanches.

        Parameters
        ----------
        avalanches : int or None, optional
            At most this many (None: to the stop rule).
        """
        start = time.perf_counter()
        until = self.scene.max_avalanches
        if avalanches is not None:
            until = self.t + avalanches if until is None else min(until, self.t + avalanches)
        chunk = Limits(until, self.scene.max_cracked_fraction)
        out = self._run(
            self.state, self.stream, self.components.crack, self.components.loading, chunk,
            start=self.t, trace=self.trace, info=self.info, **self._options,
        )  # fmt: skip
        self.t = out.force.shape[0]
        reached_chunk_end = out.stop_reason == "max_avalanches" and (
            self.scene.max_avalanches is None or self.t < self.scene.max_avalanches
        )
        self.stop_reason = "" if reached_chunk_end else out.stop_reason
        if self.stop_reason == "no_load" and self.components.crack.load_lost(self.state):
            self.stop_reason = "precision_limit"  # a plain-Python rule's forces, seen at the end
        if self.stop_reason == "precision_limit":
            nu = float(self.trace.cracked_fraction[self.t - 1]) if self.t else 0.0
            warnings.warn(PRECISION_LIMIT.format(nu=nu), PrecisionLimitWarning, stacklevel=2)
        self.elapsed += time.perf_counter() - start

    def result(self) -> Result:
        """The finished run as a :class:`~granular_crack.result.Result`.

        Returns
        -------
        Result
            The run so far, with its scene and provenance.
        """
        trace = self.trace.finish(self.t, self.stop_reason)
        crack_time = self.state.crack_map()
        snapshots = None
        if self.snapshots:
            snapshots = Snapshots(
                avalanche=np.array([t for t, _ in self.snapshots], dtype=np.int64),
                stress=np.stack([w for _, w in self.snapshots]),
            )
        return Result.from_trace(
            self.scene, self.backend, trace, crack_time, self.elapsed, snapshots, self.info.get("update", "")
        )
