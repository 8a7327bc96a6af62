"""The compiled backend: the run loop in a numba kernel, refilled with variates from Python.

Two kernels run the same avalanches bit for bit: ``incremental`` (the
default) recomputes after each sweep only the grains whose inputs changed
and keeps a max structure for the loading step; ``full`` recomputes and
scans the whole field every sweep (the straightforward baseline, kept for
benchmarks and as a second oracle).
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
from numba.core.dispatcher import Dispatcher
from numpy.typing import NDArray

from granular_crack import hooks
from granular_crack._kernels import aot, full, incremental
from granular_crack.crack.base import (
    CrackRule,
    checked_forces_and_shares,
    checked_grains,
    checked_mask,
    checked_scale_kept,
    checked_selection,
    checked_thresholds,
    selecting,
    wrote_the_pile,
)
from granular_crack.engine.state import PileState, Recorded, RecordedState
from granular_crack.engine.stream import VariateStream
from granular_crack.engine.trace import STOP_REASONS, Limits, Trace
from granular_crack.lattice.base import LatticeGraph
from granular_crack.lattice.rows import ROTATED_SQUARE
from granular_crack.loading.base import LoadingProtocol, checked_scale, checked_trigger

KERNELS = ("incremental", "full")
PRECISIONS = ("float64", "float32")
#: How the incremental kernel updates the field: ``auto`` picks the first that applies.
UPDATES = ("auto", "square", "band", "graph")
#: The updates in words (``scene check``, ``granular-crack plugins``).
UPDATE_WORDS = {"square": "square rows", "band": "band rows", "graph": "graph"}


def supports(crack: CrackRule, loading: LoadingProtocol) -> str:
    """Why the compiled engine cannot run these components, or ``""`` if it can.

    It runs every crack rule and loading protocol: a plain-Python
    ``at_threshold()`` and ``select()``, ``crack()`` or ``load()`` is called
    at its events while the kernel keeps the field. The fallback to the
    reference backend (:func:`granular_crack.engine.driver.choose_backend`)
    stays for a component this function refuses; none is refused today.

    Parameters
    ----------
    crack : CrackRule
        The crack rule.
    loading : LoadingProtocol
        The loading protocol.

    Returns
    -------
    str
        The reason, naming the component; ``""`` if the engine runs them.
    """
    return ""


def update_mode(crack: CrackRule, loading: LoadingProtocol) -> str:
    """How the compiled engine runs these components: ``"compiled"`` or ``"python-events"``.

    Parameters
    ----------
    crack : CrackRule
        The crack rule (its ``compiled_crack``).
    loading : LoadingProtocol
        The loading protocol (its ``compiled_load``).

    Returns
    -------
    str
        ``"compiled"`` if both declare a compiled path; else
        ``"python-events"``: a plain-Python ``crack()`` or ``load()`` runs at
        its events, the field is kept and updated in the kernel.
    """
    return "compiled" if crack.compiled_crack and loading.compiled_load else "python-events"


def initial_field(graph: LatticeGraph, f: NDArray[np.float64], share: NDArray[np.float64],
                  stress: NDArray[np.float64]) -> None:  # fmt: skip
    """Fill ``stress`` with the field of ``f`` and ``share`` (the start of a run).

    Parameters
    ----------
    graph : LatticeGraph
        The lattice.
    f : ndarray of float64, shape (L,)
        Piston force per column, reduced units.
    share : ndarray of float64 or float32, shape (E,)
        Share of its parent's load per edge.
    stress : ndarray of float64 or float32, shape (N,)
        Written in place: the reduced stress of every grain, in ``share``'s dtype.
    """
    args = (graph.parent_ptr, graph.parent_idx, graph.parent_edge, graph.column, f, share, stress)
    aot.pick("propagate", full.propagate, args)(*args)


def top_grains(graph: LatticeGraph) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The parentless grains of each column, CSR over columns.

    Parameters
    ----------
    graph : LatticeGraph
        The lattice (``L`` columns).

    Returns
    -------
    top_ptr : ndarray of int64, shape (L + 1,)
        The top grains of column ``c`` are ``top_idx[top_ptr[c]:top_ptr[c + 1]]``.
    top_idx : ndarray of int64, shape (number of parentless grains,)
        The parentless grains, by column.
    """
    top = np.flatnonzero(np.diff(graph.parent_ptr) == 0)
    cols = graph.column[top]
    order = np.argsort(cols, kind="stable")
    top_ptr = np.zeros(graph.n_columns + 1, dtype=np.int64)
    np.add.at(top_ptr, cols + 1, 1)
    return np.cumsum(top_ptr), np.ascontiguousarray(top[order], dtype=np.int64)


def rotated_square_width(graph: LatticeGraph) -> int:
    """``L`` if ``graph`` declares the rotated square lattice's stencil with ``L >= 3``, else 0.

    The declaration is trusted here because :class:`LatticeGraph` refuses, when it is built, a
    graph whose arrays do not follow its stencil.

    Parameters
    ----------
    graph : LatticeGraph
        The lattice, of shape ``(H, L)``.

    Returns
    -------
    int
        ``L`` (the row width, in cells) if the graph's stencil is
        :data:`ROTATED_SQUARE`, whatever lattice class built it, and
        ``L >= 3``: such a graph gets the square rows. Else 0.
    """
    if graph.stencil != ROTATED_SQUARE or graph.shape[1] < 3:
        return 0
    return int(graph.shape[1])


def lattice_update(graph: LatticeGraph) -> str:
    """The update that ``update="auto"`` picks for ``graph``, read from what it declares.

    Parameters
    ----------
    graph : LatticeGraph
        The lattice.

    Returns
    -------
    str
        ``"square"`` for the rotated square lattice's stencil with ``L >= 3``
        (:func:`rotated_square_width`; a run whose shares are not all
        ``(q, 1 - q)`` splits goes on as ``"band"``), ``"band"`` for any other
        declared stencil, ``"graph"`` for a graph that declares none.
        ``Result.update`` records what ran.
    """
    if rotated_square_width(graph):
        return "square"
    return "band" if graph.stencil is not None else "graph"


def band_reach(graph: LatticeGraph) -> NDArray[np.int64] | None:
    """How far the children of a row's cells reach, if ``graph`` declares a stencil; else None.

    Parameters
    ----------
    graph : LatticeGraph
        The lattice. A graph built with :meth:`LatticeGraph.from_rows`
        declares its :class:`~granular_crack.lattice.rows.RowStencil`:
        ``shape == (H, L)``, grain ``i * L + k`` is cell ``k`` of row ``i``,
        and every edge goes from a grain to one in the next row.

    Returns
    -------
    ndarray of int64, shape (4,), or None
        ``reach``: the children of cell ``k`` of a row of parity ``o`` lie
        within cells ``k - reach[2 o] .. k + reach[2 o + 1]`` (modulo ``L``)
        of the next row. The rotated square lattice gives ``[1, 0, 0, 1]``,
        hard side walls the same, three children ``[1, 1, 1, 1]``. None for
        a graph that declares no stencil (any DAG, even one whose arrays
        happen to be rows): nothing is guessed from arrays.
    """
    return None if graph.stencil is None else graph.stencil.reach()


def band_shares(
    graph: LatticeGraph, share: NDArray[np.floating]
) -> tuple[NDArray[np.floating], NDArray[np.int64]]:
    """``(in_share, edge_pos)`` for the band rows: each grain's parent shares by parent slot.

    Parameters
    ----------
    graph : LatticeGraph
        The lattice (``N`` grains, ``E`` edges); it must declare a stencil.
    share : ndarray of float64 or float32, shape (E,)
        Share of its parent's load per edge.

    Returns
    -------
    in_share : ndarray, shape (P N,), of ``share``'s dtype
        ``in_share[j * N + g]`` is the share that grain ``g`` gets from its
        ``j``-th parent (``P`` the stencil's most parents of a cell), so that
        the band kernel reads the shares of one slot across a row as one
        contiguous run.
    edge_pos : ndarray of int64, shape (E,)
        ``edge_pos[e]`` is where edge ``e``'s share sits in ``in_share``.
    """
    assert graph.stencil is not None
    n = graph.n_grains
    pm = int(graph.stencil.layout()[4])
    child = np.repeat(np.arange(n, dtype=np.int64), np.diff(graph.parent_ptr))
    slot = np.arange(graph.parent_idx.shape[0], dtype=np.int64) - graph.parent_ptr[child]
    edge_pos = np.zeros(graph.parent_edge.shape[0], dtype=np.int64)
    edge_pos[graph.parent_edge] = slot * n + child
    in_share = np.zeros(pm * n, dtype=share.dtype)
    in_share[edge_pos] = share
    return in_share, edge_pos


def _choose_update(
    update: str,
    graph: LatticeGraph,
    share: NDArray[np.floating],
    left_edge: NDArray[np.int64],
    one: np.floating,
) -> tuple[int, bool, NDArray[np.int64]]:
    """``(width, band, reach)`` for ``recompute_rows``; ``width = 0`` selects the graph kernel.

    For the band rows ``reach`` is the stencil's whole layout (:meth:`RowStencil.layout`).
    """
    if update in ("auto", "square"):
        square = rotated_square_width(graph)
        # The square rows read one q per parent: every split must be (q, 1.0 - q) bit for bit.
        if square and np.array_equal(share[left_edge + 1], one - share[left_edge]):
            # The stencil's whole layout (its first four entries are the square reach), so that
            # square rows that meet a split other than (q, 1 - q) can go on as band rows.
            assert graph.stencil is not None
            return square, False, graph.stencil.layout()
        if update == "square":
            raise ValueError(
                "update='square' needs the rotated square lattice (a graph declaring the stencil "
                "ROTATED_SQUARE, L >= 3) with every split (q, 1 - q); use update='auto'"
            )
    if update in ("auto", "band"):
        if graph.stencil is not None:
            return int(graph.shape[1]), True, graph.stencil.layout()
        if update == "band":
            raise ValueError(
                "update='band' needs a lattice of rows that declares its stencil (a graph built with "
                "LatticeGraph.from_rows); use update='auto'"
            )
    return 0, False, np.zeros(4, dtype=np.int64)


def run(
    state: PileState,
    stream: VariateStream,
    crack: CrackRule,
    loading: LoadingProtocol,
    limits: Limits,
    *,
    start: int = 0,
    trace: Trace | None = None,
    check_every: int | None = None,
    tolerance: float = 0.0,
    recompute_every: int | None = None,
    precision: str = "float64",
    force_step: float = 0.0,
    kernel: str = "incremental",
    counters: dict[str, int] | None = None,
    update: str = "auto",
    info: dict[str, str] | None = None,
    python: tuple[str, ...] = (),
) -> Trace:
    """Run avalanches in the compiled kernel until a stop rule fires.

    Parameters
    ----------
    state : PileState
        The pile (its field, shares, cracks); updated in place.
    stream : VariateStream
        The run's variates (transfer rule draws and loading draws).
    crack : CrackRule
        The crack rule, run compiled where it declares a compiled path.
    loading : LoadingProtocol
        The loading protocol, likewise.
    limits : Limits
        The stop rules (the scene's ``max_avalanches`` and ``max_cracked_fraction``).
    start : int, optional
        Avalanches already done (a resumed run); numbering goes on
        from ``start + 1`` and their rows are in ``trace``.
    trace : Trace or None, optional
        The trace to continue (default: a fresh one).
    check_every : int or None, optional
        With the incremental kernel, recompute the whole field
        every this many sweeps and raise ``RuntimeError`` on any
        difference from the incrementally kept one (a debug option).
    tolerance : float, optional
        Approximate setting (incremental kernel): drop changes of
        the true stress up to ``tolerance * max(thresholds)``; 0 is exact.
    recompute_every : int or None, optional
        Approximate setting: recompute the whole field at
        the end of the first avalanche after every that many sweeps,
        which bounds the drift ``tolerance`` lets accumulate.
    precision : str, optional
        ``"float64"`` (default, exact) or ``"float32"``: the field
        and the shares are stored, and each grain summed over its
        parents in parent-list order, in single precision (with two
        parents the same as summing in double and rounding once); the state keeps
        float64 copies. A float32 run is its own, self-consistent model:
        ``check_every`` compares with a float32 full recomputation.
    force_step : float, optional
        0 (default): the exact extremal loading. A positive
        value: finite force steps of relative size ``force_step`` (the
        first avalanche is extremal; later ones start when the piston,
        raised in steps of ``1 + force_step``, first puts a grain at
        threshold), which merges avalanches. A resumed run (``start``)
        starts its steps afresh, and one with ``tolerance > 0`` starts
        from the exact field: neither resumes bit for bit.
    kernel : str, optional
        ``"incremental"`` (default) or ``"full"``.
    counters : dict of str to int or None, optional
        If given, receives ``recomputed`` (grains recomputed,
        initial field excluded) and ``sweeps``.
    update : str, optional
        How the incremental kernel finds and recomputes the changed
        grains (all give the same run): ``"square"``, rows of the rotated
        square lattice, vectorised; ``"band"``, rows of any lattice whose
        grains are numbered row by row with every parent in the row above,
        declared by its stencil (:func:`band_reach`), read from the graph; ``"graph"``, dirty flags
        on any DAG; ``"auto"`` (default) the first of these that applies.
    info : dict of str to str or None, optional
        If given, receives ``update``: the update mode that ran
        (``"square"``, ``"band"``, ``"graph"``, ``"full"``), with
        ``", python at_threshold()/select()"``, ``", python crack()"``, ``", python load()"``
        for plain-Python events.
    python : tuple of str, optional
        Run these components' Python methods at their events even
        where they declare a compiled path: ``"at_threshold"`` (with
        ``select``), ``"crack"``, ``"load"`` (the conformance check uses it
        to find which declaration is wrong).

    Returns
    -------
    Trace
        The per-avalanche trace of avalanches ``1 .. t`` (a resumed run's
        ``trace`` rows first), with the stop reason.
    """
    why = supports(crack, loading)
    if why:
        raise ValueError(f"backend='numba' cannot run this scene: {why}; use backend='reference'")
    if kernel not in KERNELS:
        raise ValueError(f"kernel={kernel!r} is not allowed: kernel must be one of {', '.join(KERNELS)}")
    if update not in UPDATES:
        raise ValueError(f"update={update!r} is not allowed: update must be one of {', '.join(UPDATES)}")
    if check_every is not None and (not isinstance(check_every, int) or check_every < 1):
        raise ValueError(f"check_every={check_every!r} is not allowed: check_every must be an integer >= 1")
    if not (isinstance(tolerance, int | float) and 0.0 <= tolerance < 1.0):
        raise ValueError(f"tolerance={tolerance!r} is not allowed: tolerance must be a number in [0, 1)")
    if recompute_every is not None and (not isinstance(recompute_every, int) or recompute_every < 1):
        raise ValueError(
            f"recompute_every={recompute_every!r} is not allowed: recompute_every must be an integer >= 1"
        )
    if precision not in PRECISIONS:
        raise ValueError(
            f"precision={precision!r} is not allowed: precision must be one of {', '.join(PRECISIONS)}"
        )
    if not (isinstance(force_step, int | float) and 0.0 <= force_step <= 1.0):
        raise ValueError(f"force_step={force_step!r} is not allowed: force_step must be a number in [0, 1]")
    if force_step > 0.0 and kernel == "full":
        raise ValueError("kernel='full' runs the extremal loading only: use force_step=0")
    if precision != "float64" and kernel == "full":
        raise ValueError("kernel='full' is the float64 baseline: use precision='float64'")
    if tolerance > 0.0 and check_every:
        raise ValueError(
            f"check_every={check_every!r} with tolerance={tolerance!r}: the check compares with an exact "
            "recomputation, so it needs tolerance=0"
        )
    # The built-in rule's and loading's hooks (the full kernel and the ahead-of-time module call
    # them inline; they never write a split the square rows cannot read).
    builtin_crack = hooks.declared_hook(crack, "crack_hook") is hooks.threshold_crack_hook
    builtin_load = hooks.declared_hook(loading, "load_hook") is hooks.extremal_load_hook
    if kernel == "full":
        # The full kernel is the baseline of the paper's model: these two hooks, written inline.
        paper = builtin_crack and builtin_load
        if not (crack.compiled_crack and loading.compiled_load and paper) or python:
            raise ValueError(
                "kernel='full' runs the paper's threshold rule and extremal loading only: use "
                "kernel='incremental'"
            )
        if info is not None:
            info["update"] = "full"
        return _run_full(state, stream, crack, limits, counters, start, trace)
    py_test = not crack.compiled_at_threshold or "at_threshold" in python
    py_crack = not crack.compiled_crack or "crack" in python
    py_load = not loading.compiled_load or "load" in python
    if py_test or py_crack or py_load:
        what = f"crack rule {crack.name!r}" if py_test or py_crack else f"loading protocol {loading.name!r}"
        for name, value, exact in (
            ("precision", precision, "float64"),
            ("tolerance", tolerance, 0.0),
            ("force_step", force_step, 0.0),
            ("recompute_every", recompute_every, None),
        ):
            if value != exact:
                raise ValueError(
                    f"{name}={value!r} needs compiled components, and {what} is plain Python; "
                    f"use {name}={exact!r}"
                )
    alpha, tie_tol, trace, max_av, max_frac = _kernel_inputs(state, crack, limits, trace)
    g = state.graph
    n = g.n_grains
    dtype = np.float32 if precision == "float32" else np.float64
    has = np.diff(g.child_ptr) > 0
    left_edge = g.child_ptr[:-1][has]
    share = state.share
    stress = state.stress
    if dtype is np.float32:
        share = state.share.astype(np.float32)
        left = left_edge[np.diff(g.child_ptr)[has] == 2]
        # Two-way splits that are (q, 1 - q) in float64 stay so in float32, as the row kernel
        # needs. Only those: a split a component wrote otherwise, kept in the state a resumed or
        # chunked run starts from, is the model's (rewriting it gave another run than the whole).
        split = left[state.share[left + 1] == 1.0 - state.share[left]]
        share[split + 1] = np.float32(1.0) - share[split]
        stress = np.empty(n, dtype=np.float32)
    one = dtype(1.0)
    renormalise = (
        (incremental.RENORMALISE_BELOW_32, incremental.RENORMALISE_BY_32)
        if dtype is np.float32
        else (full.RENORMALISE_BELOW, full.RENORMALISE_BY)
    )
    initial_field(g, state.f, share, stress)
    top_ptr, top_idx = top_grains(g)
    # Uniform power-of-two thresholds: the kernel drops the shortcut once a component writes one.
    inv = incremental.uniform_inverse(state.thresholds)
    # A plain-Python component may write splits that are not (q, 1 - q), which the square rows
    # cannot read: the rows then go on as band rows (incremental.apply_changes), whose shares
    # (in_share) are kept from the start for that.
    width, band, reach = _choose_update(update, g, share, left_edge, one)
    # Square rows: q[p], the share of p's load to its left child; the right one
    # gets 1.0 - q[p], which _choose_update checked is the stored share bit for bit.
    q = np.zeros(n if width and not band else 0, dtype=dtype)
    if width and not band:
        q[has] = share[left_edge]
    # Band and graph kernels: each parent's share in parent-list order (one indirection less).
    # Square rows with a plain-Python component keep the band rows' shares too, for a switch to
    # band rows should it write a split that is not (q, 1 - q) (see incremental.apply_changes).
    # So do the component's own hooks (not the built-in rule's and loading's): one may write any
    # split with hooks.set_share, which the square rows alone would read as (q, 1 - q).
    own_hooks = (not py_crack and not builtin_crack) or (not py_load and not builtin_load)
    graph_kernels = not width or band or py_crack or py_load or py_test or own_hooks
    # The band rows keep them by parent slot (band_shares), the graph kernel in parent-list order.
    if width and graph_kernels:
        in_share, edge_pos = band_shares(g, share)
    else:
        in_share = share[g.parent_edge] if graph_kernels else np.zeros(0, dtype=dtype)
        edge_pos = np.zeros(g.parent_edge.shape[0] if graph_kernels else 0, dtype=np.int64)
        if graph_kernels:
            edge_pos[g.parent_edge] = np.arange(g.parent_edge.shape[0])
    # A plain-Python select() picks the grains itself: the kernel cracks all it is handed.
    schedule, key = (full.PARALLEL, np.uint64(0)) if py_test else _schedule(crack, stream)
    work = incremental.work(
        stress, state.thresholds, state.cracked, inv, bool(check_every), width, schedule != full.PARALLEL
    )
    state_i, state_f = incremental.counters(start, int(state.cracked.sum()), float(state.scale))
    events = py_crack or py_load or py_test
    edge_parent = np.repeat(np.arange(n, dtype=np.int64), np.diff(g.child_ptr))
    view = RecordedState(state, stream) if events else None
    changes = _Changes(view)
    # A plain-Python load() sees the scale the last avalanche left (the state's, on a resumed run).
    last_scale = float(state.scale)
    thr_ref = float(state.thresholds.max()) if n else 1.0
    # The kernel compiled for this path alone, unless plain-Python events or the check need it all.
    path = "graph" if not width else "band" if band else "square"
    # Own hooks on square rows: the kernel that can switch to band rows (incremental.RUNS["switch"]).
    runs = "switch" if own_hooks and path == "square" else path
    kernel_run = incremental.run if events or check_every else incremental.RUNS[runs]
    # A plain run on square rows with the built-in hooks may run the kernel compiled ahead of time
    # (_kernels/aot.py), which calls those hooks itself: their addresses are not needed then.
    ahead = (
        kernel_run is incremental.RUNS["square"]
        and builtin_crack
        and builtin_load
        and aot.usable() is not None
    )
    stream.ensure(1)
    log = hooks.new_log(g.n_columns, g.parent_idx.shape[0], n)
    pile = _pile(g, state, share, stress, stream, work)
    crack_hook, crack_params = _hook(crack, "crack", py_crack, pile, log, address=not ahead)
    load_hook, load_params = _hook(loading, "load", py_load, pile, log, address=not ahead)
    # The kernel's inputs, one bundle built once: the arrays are the run's own and the kernel
    # mutates them in place. Only a refill that reallocates the variates, and the changes a
    # plain-Python component wrote, replace parts of it;
    # a plain-Python component costs one kernel call per event, so the call itself stays cheap.
    settings = incremental.Settings(
        alpha, tie_tol, max_av, max_frac, int(check_every or 0), float(tolerance),
        int(recompute_every or 0), thr_ref, float(force_step), width, inv, one, *renormalise,
        band, reach, schedule, key, py_load, py_crack, py_test,
        bool(loading.reads_block_max) and not py_load,
    )  # fmt: skip
    inputs = incremental.Inputs(
        incremental.Lattice(
            g.child_ptr, g.child_idx, g.parent_ptr, g.parent_idx, g.parent_edge, g.column, top_ptr, top_idx
        ),
        incremental.Field(state.f, share, stress, state.thresholds, state.cracked, state.crack_time),
        settings,
        incremental.Progress(stream.buffer, state_i, state_f),
        _record(trace),
        work,
        incremental.Shares(q, in_share, edge_pos, edge_parent),
        changes.arrays,
        incremental.Hooks(crack_hook, crack_params, load_hook, load_params, pile, log),
    )
    if ahead:
        compiled = aot.pick("run_square", None, (inputs,))
        if compiled is not None:
            kernel_run = compiled
        else:  # not the types it was compiled for: just in time, with the hooks' addresses
            crack_hook, _ = _hook(crack, "crack", py_crack, pile, log)
            load_hook, _ = _hook(loading, "load", py_load, pile, log)
            inputs = inputs._replace(hooks=inputs.hooks._replace(crack_hook=crack_hook, load_hook=load_hook))
    call = kernel_run  # the dispatcher for the first call, then its compiled entry point
    while True:
        state_i[incremental.I_POS] = stream.pos
        if stream.buffer is not inputs.progress.variates:
            inputs = inputs._replace(
                progress=inputs.progress._replace(variates=stream.buffer),
                hooks=inputs.hooks._replace(pile=_pile(g, state, share, stress, stream, work)),
            )
        if inputs.changes is not changes.arrays:
            inputs = inputs._replace(changes=changes.arrays)
        code = call(inputs)
        if call is kernel_run and isinstance(kernel_run, Dispatcher):
            call = _entry_point(kernel_run, (inputs,))
        stream.pos = int(state_i[incremental.I_POS])
        changes.clear()
        if code == incremental.NEED_VARIATES:
            stream.ensure(int(state_i[incremental.I_NEED]))
            continue
        if code == incremental.NEED_TRACE:
            trace.grow(trace.force.shape[0] + 1)
            inputs = inputs._replace(record=_record(trace))
            continue
        if code == incremental.NEED_LOAD:
            assert view is not None
            view.scale = last_scale
            # The max structure is current now (the kernel rescans it before a loading step), so
            # view.most_loaded() reads it; the pile's stress is the view's (plain-Python
            # components run in float64 only, checked above).
            with view.reading_max_structure(inputs.hooks.pile):
                trigger = checked_trigger(loading, loading.load(view), state.cracked)
            last_scale = checked_scale(loading, view.scale) if trigger >= 0 else float(view.scale)
            state_f[0] = last_scale
            state_i[incremental.I_TRIGGER] = int(trigger)
            changes.collect(state_i)
            continue
        if code == incremental.NEED_CRACK:
            assert view is not None
            lo, hi = int(state_i[incremental.I_LO]), int(state_i[incremental.I_HI])
            view.scale = scale = float(state_f[0])
            crack.crack(view, work.candidates[lo:hi].copy(), stream)
            checked_scale_kept(crack, "crack", scale, view.scale)
            changes.collect(state_i)
            continue
        if code == incremental.NEED_TEST:
            assert view is not None
            view.scale = float(state_f[0])
            _python_test(crack, view, state, stream, state_i, work.candidates, changes)
            continue
        if code in (incremental.CHECK_STRESS, incremental.CHECK_BLOCK):
            _check_failed(code, state_i, state_f)
        if code == incremental.BAD_WRITE:  # the kernel checked the entries written
            by_load = state_i[incremental.I_PHASE] in (incremental.PH_LOAD, incremental.PH_PY_LOAD)
            what = (
                f"loading protocol {loading.name!r}: load()"
                if by_load
                else f"crack rule {crack.name!r}: crack()"
            )
            # These name the lowest bad column, then grain, as the reference backend does.
            checked_forces_and_shares(what, state.f, share)  # the kernel's shares (float32 ones too)
            checked_thresholds(what, state.thresholds, None)
            # Both use the kernel's ranges: reaching here would record a stop reason of -9.
            raise RuntimeError(f"the kernel found a value {what} wrote out of range, and the driver none")
        if code == incremental.BAD_LOAD:
            raise hooks.bad_load(
                f"loading protocol {loading.name!r}", float(state_f[1]), int(state_i[incremental.I_BAD]), n
            )
        break
    state.scale = float(state_f[0]) if state_f[0] > 0.0 else state.scale
    if info is not None:
        mode = "graph" if not width else "band" if band or state_i[incremental.I_BAND] else "square"
        info["update"] = (
            mode
            + (", python at_threshold()/select()" if py_test else "")
            + (", python crack()" if py_crack else "")
            + (", python load()" if py_load else "")
        )
    if dtype is np.float32:  # the state keeps float64 copies (exact widening)
        state.share[:] = share
        state.stress[:] = stress
    if counters is not None:
        counters["recomputed"] = int(state_i[incremental.I_RECOMPUTED])
        counters["sweeps"] = int(state_i[incremental.I_ALL_SWEEPS])
        counters["blocks_rescanned"] = int(state_i[incremental.I_RESCANNED])
        counters["blocks_searched"] = int(state_i[incremental.I_SCANNED])
    return trace.finish(int(state_i[incremental.I_T]), STOP_REASONS[code])


def _entry_point(dispatcher: Any, args: tuple[Any, ...]) -> Any:
    """The compiled function ``dispatcher`` runs for ``args``, callable without numba's dispatch.

    A plain-Python component calls the kernel once per event, with the same
    argument types every time: the dispatcher's type resolution of the
    kernel's arguments (76 positional ones when it was measured; one bundle of
    them now) cost about half of each call (10-35 us against 10 us through the
    entry point, on this project's machine). Falls back to the dispatcher
    itself where numba has no overload for exactly these types.
    """
    signature = tuple(dispatcher.typeof_pyval(a) for a in args)
    compiled = dispatcher.overloads.get(signature)
    return dispatcher if compiled is None else compiled.entry_point


def _record(trace: Trace) -> incremental.Record:
    """The trace's columns as the kernel writes them (the very arrays)."""
    return incremental.Record(
        trace.force, trace.force_after, trace.sizes, trace.sweeps, trace.cracked_fraction, trace.trigger
    )


_NONE = np.zeros(0, dtype=np.int64)
_NO_CHANGES = incremental.Changes(_NONE, _NONE, _NONE, _NONE)
_NO_PARAMS = np.zeros(0, dtype=np.float64)


def _pile(
    g: LatticeGraph, state: PileState, share: NDArray[np.floating], stress: NDArray[np.floating],
    stream: VariateStream, work: incremental.Work,
) -> hooks.Pile:  # fmt: skip
    """The kernel's arrays as the :class:`~granular_crack.hooks.Pile` its hooks get (no copies)."""
    return hooks.Pile(
        g.child_ptr, g.child_idx, g.parent_ptr, g.parent_idx, g.parent_edge, g.column,
        state.f, share, state.thresholds, hooks.read_only(state.cracked), hooks.read_only(stress),
        stream.buffer, work.bmax, work.smax,
        hooks.uniform_source(stream.uniform_rng),
    )  # fmt: skip


def _hook(
    component: CrackRule | LoadingProtocol, event: str, python: bool, pile: hooks.Pile, log: hooks.Log,
    address: bool = True,
) -> tuple[int, NDArray[np.float64]]:  # fmt: skip
    """``(address, params)`` of a component's compiled hook for ``event`` (``"crack"`` or ``"load"``).

    ``(0, no params)`` where its Python method runs instead (the kernel then never calls the hook);
    address 0 without ``address`` (a kernel compiled ahead of time calls the built-in hooks itself).
    """
    if python:
        return 0, _NO_PARAMS
    interface = "crack rule" if event == "crack" else "loading protocol"
    attribute = f"{event}_hook"
    what = f"{interface} {component.name!r}: {attribute}"
    hook = hooks.declared_hook(component, attribute)
    if hook is None:
        raise TypeError(
            f"{interface} {component.name!r} declares compiled_{event} = True but has no {attribute}: "
            f"declare {attribute} (see granular_crack.hooks), or compiled_{event} = False to run "
            f"its Python {event}()"
        )
    params = hooks.params_of(component, f"{interface} {component.name!r}")
    if not address:
        return 0, params
    signature = hooks.crack_signature(pile, log) if event == "crack" else hooks.load_signature(pile, log)
    return hooks.hook_address(hook, signature, what), params


def _python_test(
    crack: CrackRule, view: RecordedState, state: PileState, stream: VariateStream,
    state_i: NDArray[np.int64], candidates: NDArray[np.int64], changes: _Changes,
) -> None:  # fmt: skip
    """A plain-Python threshold test before a sweep: the grains that crack into ``candidates``.

    As the reference backend does it: ``at_threshold()`` on the field as it
    now is (exact: plain-Python components run with ``tolerance=0``), the
    trigger added on an avalanche's first sweep, then ``select()``; their
    count goes to ``state_i[I_M]`` (0 ends the avalanche).
    """
    scale = view.scale
    at = checked_mask(crack, crack.at_threshold(view), state.graph.n_grains)
    _refuse_writes(crack, changes)  # each call's writes before what comes after it, as the reference
    checked_scale_kept(crack, "at_threshold", scale, view.scale)
    # The trigger cracks whatever its stress, on the avalanche's first sweep.
    first = state_i[incremental.I_SWEEPS] == 0
    grains = checked_grains(crack, at, state.cracked, int(state_i[incremental.I_TRIGGER]) if first else -1)
    if grains.size:
        with selecting(crack):
            chosen = crack.select(view, grains, stream)
        _refuse_writes(crack, changes)
        grains = checked_selection(crack, chosen, grains)
        checked_scale_kept(crack, "select", scale, view.scale)
    candidates[: grains.size] = grains
    state_i[incremental.I_M] = grains.size


def _refuse_writes(crack: CrackRule, changes: _Changes) -> None:
    """Raise if the threshold test's call just made wrote the pile (the reference backend's order)."""
    written = changes.written()
    if written:
        raise wrote_the_pile(crack, written)


class _Changes:
    """The entries a plain-Python component wrote, as the kernel's change arrays."""

    def __init__(self, view: RecordedState | None) -> None:
        self.arrays = _NO_CHANGES
        # The view's Recorded arrays, fixed for the run (assigning one copies into it).
        self.recorded: tuple[Recorded, ...] = (
            () if view is None else tuple(cast(Recorded, getattr(view, name)) for name in _CHANGE_ARRAYS)
        )
        self.stress = None if view is None else cast(Recorded, view.stress)

    def clear(self) -> None:
        self.arrays = _NO_CHANGES

    def written(self) -> str:
        """The first of the pile's arrays a component wrote since the last collect, or ``""``."""
        assert self.stress is not None
        for name, array in (*zip(_CHANGE_ARRAYS, self.recorded, strict=True), ("stress", self.stress)):
            if array.written():
                return name
        return ""

    def collect(self, state_i: NDArray[np.int64]) -> None:
        # Once per event of a plain-Python component, right after its Python, whose caches the
        # kernel has just emptied: the few statements here are what an event costs. Duplicates
        # are harmless: the kernel's marks are idempotent.
        cols, edges, grains, cracked = [array.take_indices() for array in self.recorded]
        if cols is not None or edges is not None or grains is not None or cracked is not None:
            self.arrays = incremental.Changes(
                _NONE if cols is None else cols,
                _NONE if edges is None else edges,
                _NONE if grains is None else grains,
                _NONE if cracked is None else cracked,
            )
            if cracked is not None and cracked.size:
                state_i[incremental.I_CH_CRACKED] = 1
        assert self.stress is not None
        if self.stress.written():  # the field is then recomputed whole: which entries, no matter
            self.stress.take_log()
            state_i[incremental.I_CH_STRESS] = 1


#: The arrays whose writes the kernel takes as changes, in incremental.Changes' order.
_CHANGE_ARRAYS = ("f", "share", "thresholds", "cracked")


def _check_failed(code: int, state_i: NDArray[np.int64], state_f: NDArray[np.float64]) -> None:
    t = int(state_i[incremental.I_T])
    sweeps = int(state_i[incremental.I_ALL_SWEEPS])
    bad = int(state_i[incremental.I_BAD])
    kept, fresh = float(state_f[1]), float(state_f[2])
    where = f"in avalanche {t}, after sweep {sweeps} of the run"
    if code == incremental.CHECK_STRESS:
        raise RuntimeError(
            f"incremental stress field differs from a full recomputation {where}: grain {bad} "
            f"has stress {kept!r} (kept) against {fresh!r} (recomputed)"
        )
    raise RuntimeError(
        f"incremental max structure differs from the field {where}: block {bad} (grains "
        f"{bad << incremental.BLOCK_SHIFT}..) keeps max ratio {kept!r} against {fresh!r} (rescanned)"
    )


def _schedule(crack: CrackRule, stream: VariateStream) -> tuple[int, np.uint64]:
    """``(schedule, key)`` of the kernels: the update order's index and the random choices' key."""
    from granular_crack.crack.threshold import SCHEDULES, choice_key

    schedule = SCHEDULES.index(getattr(crack, "schedule", "parallel"))
    key = choice_key(stream.rng) if SCHEDULES[schedule] == "random" else 0
    return schedule, np.uint64(key)


def _kernel_inputs(
    state: PileState, crack: CrackRule, limits: Limits, trace: Trace | None
) -> tuple[float, float, Trace, int, float]:
    """What both kernels take besides the pile: ``(alpha, tie_tol, trace, max_avalanches, max_fraction)``."""
    # The kernels read the rule's tie_tol (compiled_at_threshold) and alpha (compiled_crack).
    tie_tol = float(getattr(crack, "tie_tol", 0.0))
    alpha = float(getattr(crack, "alpha", 1.0)) if crack.compiled_crack else 1.0
    n = state.graph.n_grains
    trace = Trace.empty(limits.capacity(n)) if trace is None else trace
    max_av, max_frac = limits.kernel_args(n)
    return alpha, tie_tol, trace, max_av, max_frac


def _run_full(
    state: PileState, stream: VariateStream, crack: CrackRule, limits: Limits,
    counters: dict[str, int] | None, start: int, trace: Trace | None,
) -> Trace:  # fmt: skip
    alpha, tie_tol, trace, max_av, max_frac = _kernel_inputs(state, crack, limits, trace)
    g = state.graph
    n = g.n_grains
    initial_field(g, state.f, state.share, state.stress)
    state_i = np.zeros(full.N_STATE_I, dtype=np.int64)
    state_i[full.I_T] = start
    state_i[full.I_CRACKED] = int(state.cracked.sum())
    state_f = np.zeros(1, dtype=np.float64)
    candidates = np.empty(n, dtype=np.int64)
    stream.ensure(1)
    while True:
        state_i[full.I_POS] = stream.pos
        code = full.run(
            g.child_ptr, g.child_idx, g.parent_ptr, g.parent_idx, g.parent_edge, g.column,
            state.f, state.share, state.stress, state.thresholds, state.cracked, state.crack_time,
            alpha, tie_tol, max_av, max_frac,
            stream.buffer, state_i, state_f,
            trace.force, trace.force_after, trace.sizes, trace.sweeps, trace.cracked_fraction,
            trace.trigger, candidates, *_schedule(crack, stream),
        )  # fmt: skip
        stream.pos = int(state_i[full.I_POS])
        if code != full.NEED_VARIATES:
            break
        stream.ensure(int(state_i[full.I_NEED]))
    state.scale = float(state_f[0])
    if counters is not None:
        t = int(state_i[full.I_T])
        sweeps = int(trace.sweeps[start:t].sum())
        counters["recomputed"] = sweeps * n
        counters["sweeps"] = sweeps
    return trace.finish(int(state_i[full.I_T]), STOP_REASONS[code])
