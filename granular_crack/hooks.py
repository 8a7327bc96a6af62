"""Compiled hooks: a crack rule's per-crack and a loading protocol's per-load logic as numba functions.

The compiled engine calls a component's hook from inside its kernel, through
the address of the hook's machine code (:func:`hook_address`), so a hook runs
at the speed of the built-in rules, which are themselves hooks:
:func:`threshold_crack_hook` (the paper's ``f -> alpha f`` and load
rerouting, docs/model.md, "Cracking") and :func:`extremal_load_hook` (the
extremal loading, docs/model.md, "Loading"). A component declares its hook
as a class attribute (``crack_hook`` on a crack rule, ``load_hook`` on a
loading protocol) and its numbers as ``hook_parameters()``; the engine reads
these declarations and nothing else.

A crack hook is an ``@numba.njit`` function ``hook(grains, params, pile, log)
-> None``: ``grains`` (``int64 (m,)``, ascending) are the grains cracked in
this sweep (already marked in ``pile.cracked``), ``params`` the rule's
``hook_parameters()`` as ``float64 (P,)``, ``pile`` a :class:`Pile` and
``log`` a :class:`Log`. A load hook is ``hook(scale, params, pile, log) ->
(scale, trigger)``: from the last avalanche's scale (1.0, the pile's starting scale, before the first),
the scale of the next avalanche and the grain that triggers it, or ``(0.0,
-1)`` when no finite force cracks another grain (the run stops, ``no_load``).

A hook writes ``f``, ``share`` and ``thresholds`` only through the helpers
:func:`set_f`, :func:`set_share`, :func:`set_threshold` (or notes its writes
with :func:`note_f`, :func:`note_share`, :func:`note_threshold`), so that
the kernel updates incrementally what changed; it never writes ``stress`` or
``cracked``. Transfer variates (the redraws of the reroute) are taken only by
:func:`threshold_crack`; a hook's own random numbers come from
:func:`uniform`, which draws from the same generator as the Python
components' ``stream.uniform()``. On the reference backend a hooked rule without a
Python ``crack()`` of its own runs the same hook, called from Python.
"""

from __future__ import annotations

import ctypes
from typing import Any, NamedTuple, cast

import numba
import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from granular_crack._kernels.compilation import stamp_user_cache, tolerate_cache_failures
from granular_crack._kernels.full import BLOCK_SHIFT, reroute, top_block
from granular_crack._kernels.hookcall import call_next_double
from granular_crack.errors import ComponentError

__all__ = [
    "CRACK_FORM",
    "LOAD_FORM",
    "Log",
    "Pile",
    "crack_signature",
    "declared_hook",
    "extremal_load_hook",
    "hook_address",
    "load_signature",
    "most_loaded",
    "new_log",
    "note_f",
    "note_share",
    "note_threshold",
    "set_f",
    "set_share",
    "set_threshold",
    "threshold_crack",
    "threshold_crack_hook",
    "uniform",
    "uniform_source",
]

#: Slots of ``Log.n``: entries noted so far in ``cols``, ``edges``, ``grains``; the next variate.
N_COLS, N_EDGES, N_GRAINS, POS = 0, 1, 2, 3


class Pile(NamedTuple):
    """The arrays a hook reads (and, through the helpers, writes); the kernel's own, no copies.

    Attributes
    ----------
    child_ptr, child_idx, parent_ptr, parent_idx, parent_edge, column : ndarray of int64
        The lattice (:class:`~granular_crack.lattice.base.LatticeGraph`).
    f : ndarray of float64, shape (L,)
        Piston force per column, reduced units.
    share : ndarray, shape (E,)
        Share of its parent's load per edge (float64; float32 with ``precision="float32"``).
    thresholds : ndarray of float64, shape (N,)
        Crack thresholds.
    cracked : ndarray of bool, shape (N,)
        Read only (a read-only view: a hook that writes it does not compile).
    stress : ndarray, shape (N,)
        Reduced stress (the true stress is ``scale * stress``); read only, likewise.
    variates : ndarray of float64, shape (B,)
        The transfer rule's variates (taken by :func:`threshold_crack`).
    block_max, super_max : ndarray of float64
        Largest intact ``stress / threshold`` of each block of 32 grains and of each
        superblock of 64 blocks (read by :func:`most_loaded`), when a load hook runs.
        Exact for every block where the protocol declares ``reads_block_max``
        (the default); where it does not (the extremal loading, which asks
        :func:`most_loaded`), a block may keep an upper bound of its max, except
        the lowest block holding the largest value, which is exact.
    uniforms : ndarray of int64, shape (2,)
        Where :func:`uniform` draws: the addresses of the run's uniform
        generator's state and of its ``next_double`` (:func:`uniform_source`);
        zeros where the pile has no generator.
    """

    child_ptr: NDArray[np.int64]
    child_idx: NDArray[np.int64]
    parent_ptr: NDArray[np.int64]
    parent_idx: NDArray[np.int64]
    parent_edge: NDArray[np.int64]
    column: NDArray[np.int64]
    f: NDArray[np.float64]
    share: NDArray[np.floating]
    thresholds: NDArray[np.float64]
    cracked: NDArray[np.bool_]
    stress: NDArray[np.floating]
    variates: NDArray[np.float64]
    block_max: NDArray[np.float64]
    super_max: NDArray[np.float64]
    uniforms: NDArray[np.int64]


class Log(NamedTuple):
    """Which entries a hook wrote, for the kernel's incremental update.

    Attributes
    ----------
    cols, edges, grains : ndarray of int64, shapes (L,), (E,), (N,)
        The columns of ``f``, edges of ``share`` and grains of ``thresholds``
        written, each listed once (the first ``n[N_COLS]``, ``n[N_EDGES]``,
        ``n[N_GRAINS]`` entries).
    col_seen, edge_seen, grain_seen : ndarray of uint8
        Flags of what is already listed.
    n : ndarray of int64, shape (4,)
        The three counts and ``n[POS]``, the next unused variate of ``Pile.variates``.
    """

    cols: NDArray[np.int64]
    edges: NDArray[np.int64]
    grains: NDArray[np.int64]
    col_seen: NDArray[np.uint8]
    edge_seen: NDArray[np.uint8]
    grain_seen: NDArray[np.uint8]
    n: NDArray[np.int64]


# The methods namedtuple writes for each class have summaries without a final period (the
# API reference's numpydoc style wants one); they are this module's own functions, so say it here.
for _cls in (Pile, Log):
    vars(_cls)["_make"].__func__.__doc__ = f"Make a new {_cls.__name__} from a sequence or iterable."
    vars(_cls)["_replace"].__doc__ = f"Return a new {_cls.__name__} with the given fields replaced."


def new_log(n_columns: int, n_edges: int, n_grains: int) -> Log:
    """An empty :class:`Log` for a lattice of these sizes.

    Parameters
    ----------
    n_columns, n_edges, n_grains : int
        The lattice's columns ``L``, edges ``E`` and grains ``N``.

    Returns
    -------
    Log
        Nothing listed yet.
    """
    return Log(
        np.empty(n_columns, dtype=np.int64),
        np.empty(n_edges, dtype=np.int64),
        np.empty(n_grains, dtype=np.int64),
        np.zeros(n_columns, dtype=np.uint8),
        np.zeros(n_edges, dtype=np.uint8),
        np.zeros(n_grains, dtype=np.uint8),
        np.zeros(4, dtype=np.int64),
    )


@njit(cache=True, nogil=True, inline="always")
def _list_once(seen, listed, n, slot, i):  # type: ignore[no-untyped-def]
    """List ``i`` in ``listed`` (its count in ``n[slot]``) once, with ``seen[i]`` as the flag."""
    if not seen[i]:
        seen[i] = 1
        listed[n[slot]] = i
        n[slot] += 1


@njit(cache=True, nogil=True)
def note_f(log, k):  # type: ignore[no-untyped-def]
    """Note a write to ``f[k]`` (column ``k``).

    Parameters
    ----------
    log : Log
        Where the write is noted.
    k : int
        The column.
    """
    _list_once(log.col_seen, log.cols, log.n, N_COLS, k)


@njit(cache=True, nogil=True)
def note_share(log, e):  # type: ignore[no-untyped-def]
    """Note a write to ``share[e]`` (edge ``e``).

    Parameters
    ----------
    log : Log
        Where the write is noted.
    e : int
        The edge.
    """
    _list_once(log.edge_seen, log.edges, log.n, N_EDGES, e)


@njit(cache=True, nogil=True)
def note_threshold(log, g):  # type: ignore[no-untyped-def]
    """Note a write to ``thresholds[g]`` (grain ``g``).

    Parameters
    ----------
    log : Log
        Where the write is noted.
    g : int
        The grain.
    """
    _list_once(log.grain_seen, log.grains, log.n, N_GRAINS, g)


@njit(cache=True, nogil=True)
def set_f(pile, log, k, value):  # type: ignore[no-untyped-def]
    """``pile.f[k] = value``, noted.

    Parameters
    ----------
    pile : Pile
        The kernel's arrays.
    log : Log
        Where the write is noted.
    k : int
        The column.
    value : float
        Its new piston force (reduced units).
    """
    pile.f[k] = value
    note_f(log, k)


@njit(cache=True, nogil=True)
def set_share(pile, log, e, value):  # type: ignore[no-untyped-def]
    """``pile.share[e] = value``, noted (a parent's shares must still sum to 1).

    Parameters
    ----------
    pile : Pile
        The kernel's arrays.
    log : Log
        Where the write is noted.
    e : int
        The edge.
    value : float
        Its new share, in [0, 1].
    """
    pile.share[e] = value
    note_share(log, e)


@njit(cache=True, nogil=True)
def set_threshold(pile, log, g, value):  # type: ignore[no-untyped-def]
    """``pile.thresholds[g] = value``, noted (keep it in [1e-300, 1e300], as every threshold).

    Parameters
    ----------
    pile : Pile
        The kernel's arrays.
    log : Log
        Where the write is noted.
    g : int
        The grain.
    value : float
        Its new threshold.
    """
    pile.thresholds[g] = value
    note_threshold(log, g)


def uniform_source(rng: np.random.Generator | None) -> NDArray[np.int64]:
    """What :func:`uniform` draws from: ``rng``'s bit generator, as ``Pile.uniforms``.

    The hook calls NumPy's own ``next_double`` on the generator's own state,
    so its draws and ``rng.random()`` called from Python are one sequence
    (``rng.random()`` is ``next_double`` too), and a checkpoint that keeps
    ``rng``'s state keeps the hook's. ``rng`` must outlive every use of the
    pile (the run's stream holds it).

    Parameters
    ----------
    rng : numpy.random.Generator or None
        The generator (the run's ``stream.uniform_rng``); None for none.

    Returns
    -------
    ndarray of int64, shape (2,)
        ``(state address, next_double address)``; zeros for None.
    """
    if rng is None:
        return np.zeros(2, dtype=np.int64)
    interface = cast(Any, rng.bit_generator).ctypes  # NumPy builds it once per bit generator
    double = ctypes.cast(interface.next_double, ctypes.c_void_p).value
    return np.array([interface.state_address, double], dtype=np.int64)


@njit(cache=True, nogil=True)
def uniform(pile):  # type: ignore[no-untyped-def]
    """One uniform variate on [0, 1), from the run's one random stream.

    The same generator as ``stream.uniform()`` in a Python ``crack()`` or
    ``load()``: a rule drawing here takes the numbers its plain-Python twin
    takes with ``stream.uniform()``, in the same order, on both backends and
    after a resumed checkpoint. The transfer variates are not touched.

    Parameters
    ----------
    pile : Pile
        The kernel's arrays (``pile.uniforms`` says where to draw).

    Returns
    -------
    float
        The variate.

    Raises
    ------
    ValueError
        The pile has no generator (one built by hand without :func:`uniform_source`).
    """
    if pile.uniforms[0] == 0 or pile.uniforms[1] == 0:
        raise ValueError("hooks.uniform: this pile has no generator (Pile.uniforms is zero)")
    return call_next_double(pile.uniforms[1], pile.uniforms[0])


@njit(cache=True, nogil=True)
def threshold_crack(grains, alpha, pile, log):  # type: ignore[no-untyped-def]
    """The paper's crack consequences for ``grains``: ``f -> alpha f`` of each one's column, then reroute.

    The compiled twin of ``engine.state.crack_threshold`` (the same order of
    operations and of variates; docs/model.md, "Cracking"), noted in ``log``.

    Parameters
    ----------
    grains : ndarray of int64, shape (k,)
        The grains that crack in this sweep.
    alpha : float
        The factor on a cracked grain's column force, in [0, 1].
    pile : Pile
        The kernel's arrays.
    log : Log
        Where the writes are noted.
    """
    pos = log.n[POS]
    for c in range(grains.shape[0]):
        g = grains[c]
        k = pile.column[g]
        pile.f[k] *= alpha
        note_f(log, k)
        for j in range(pile.parent_ptr[g], pile.parent_ptr[g + 1]):
            p = pile.parent_idx[j]
            pos = reroute(
                p, pile.parent_edge[j], g, pile.child_ptr, pile.child_idx, pile.share, pile.cracked,
                pile.variates, pos,
            )  # fmt: skip
            for e in range(pile.child_ptr[p], pile.child_ptr[p + 1]):
                note_share(log, e)
    log.n[POS] = pos


@njit(cache=True, nogil=True)
def most_loaded(pile):  # type: ignore[no-untyped-def]
    """The largest intact ``stress / threshold`` and its grain (the lowest on a tie).

    Read from the kernel's max structure, current when a load hook runs.

    Parameters
    ----------
    pile : Pile
        The kernel's arrays.

    Returns
    -------
    tuple of (float, int)
        ``(peak, grain)``; ``(0.0, -1)`` if no intact grain carries load.
    """
    peak, b = top_block(pile.block_max, pile.super_max)
    if b < 0:
        return 0.0, -1
    n = pile.stress.shape[0]
    for g in range(b << BLOCK_SHIFT, min((b + 1) << BLOCK_SHIFT, n)):
        if not pile.cracked[g] and pile.stress[g] / pile.thresholds[g] == peak:
            return peak, g
    return peak, -1


@njit(cache=True, nogil=True)
def threshold_crack_hook(grains, params, pile, log):  # type: ignore[no-untyped-def]
    """The threshold rule's crack hook: :func:`threshold_crack` with ``alpha = params[0]``.

    Parameters
    ----------
    grains : ndarray of int64, shape (k,)
        The grains that crack in this sweep.
    params : ndarray of float64, shape (1,)
        ``(alpha,)``, the rule's ``hook_parameters()``.
    pile : Pile
        The kernel's arrays.
    log : Log
        Where the writes are noted.
    """
    threshold_crack(grains, params[0], pile, log)


@njit(cache=True, nogil=True)
def extremal_load_hook(scale, params, pile, log):  # type: ignore[no-untyped-def]
    """The extremal loading's hook: the most loaded intact grain goes exactly to threshold.

    Parameters
    ----------
    scale : float
        The current load scale (unused: the new one follows from the pile).
    params : ndarray of float64, shape (0,)
        The protocol's ``hook_parameters()`` (none).
    pile : Pile
        The kernel's arrays.
    log : Log
        Where writes are noted (it writes none).

    Returns
    -------
    tuple of (float, int)
        ``(scale, trigger)``: the new load scale and the grain brought to threshold;
        ``(0.0, -1)`` when no intact grain carries load.
    """
    peak, trigger = most_loaded(pile)
    if trigger < 0 or not peak > 0.0:
        return 0.0, -1
    new = 1.0 / peak
    if not np.isfinite(new):
        return 0.0, -1
    return new, trigger


def crack_signature(pile: Pile, log: Log) -> Any:
    """The numba signature a crack hook is compiled for, given the kernel's ``pile`` and ``log``.

    Parameters
    ----------
    pile : Pile
        The kernel's arrays (their types are read).
    log : Log
        The kernel's log.

    Returns
    -------
    numba.core.typing.templates.Signature
        ``(grains, params, pile, log) -> none``.
    """
    grains = types.Array(types.int64, 1, "C")
    params = types.Array(types.float64, 1, "C")
    return types.none(grains, params, numba.typeof(pile), numba.typeof(log))


def load_signature(pile: Pile, log: Log) -> Any:
    """The numba signature a load hook is compiled for, given the kernel's ``pile`` and ``log``.

    Parameters
    ----------
    pile : Pile
        The kernel's arrays (their types are read).
    log : Log
        The kernel's log.

    Returns
    -------
    numba.core.typing.templates.Signature
        ``(scale, params, pile, log) -> (float64, int64)``.
    """
    params = types.Array(types.float64, 1, "C")
    return types.Tuple((types.float64, types.int64))(
        types.float64, params, numba.typeof(pile), numba.typeof(log)
    )


#: The hooks' forms, as errors name them.
CRACK_FORM = "(grains, params, pile, log) -> None"
LOAD_FORM = "(scale, params, pile, log) -> (scale, trigger)"


def declared_hook(component: Any, attribute: str) -> Any:
    """The hook a component declares as ``attribute``, read from its class (no method binding).

    Parameters
    ----------
    component : Any
        A crack rule or loading protocol.
    attribute : str
        ``"crack_hook"`` or ``"load_hook"``.

    Returns
    -------
    Any
        The hook, or None if it declares none.
    """
    return getattr(type(component), attribute, None)


def hook_address(hook: Any, signature: Any, what: str) -> int:
    """The address of ``hook``'s machine code compiled for ``signature`` (the kernel calls it there).

    The hook compiles on its first use in a process (or loads from numba's
    cache, with ``cache=True``); the dispatcher keeps the code alive.

    Parameters
    ----------
    hook : Any
        A ``numba.njit`` function.
    signature : Any
        From :func:`crack_signature` or :func:`load_signature`.
    what : str
        Names the component and attribute in errors ("crack rule 'x': crack_hook").

    Returns
    -------
    int
        The address.

    Raises
    ------
    TypeError
        ``hook`` is not a ``numba.njit`` function, or does not compile for
        ``signature`` (its arguments, and a return value numba can cast to its return type).
    """
    from numba.core.registry import CPUDispatcher

    form = CRACK_FORM if signature.return_type == types.none else LOAD_FORM
    if not isinstance(hook, CPUDispatcher):
        raise TypeError(f"{what} must be a numba.njit function {form}; got {hook!r}, which is not jitted")
    name = getattr(hook, "__name__", repr(hook))
    tolerate_cache_failures({"hook": hook})  # a user's cache=True hook on a full disk, too
    stamp_user_cache(hook)  # a user's cache=True hook recompiles when the helpers it inlines change
    try:
        result = hook.get_compile_result(signature)
    except Exception as err:  # numba's typing errors are long: keep their first lines
        first = " ".join(line.strip() for line in str(err).strip().splitlines()[:4])
        raise TypeError(f"{what} ({name!r}) does not compile as a hook {form}: {first}") from err
    compiled = cast(Any, result)
    return int(compiled.library.get_pointer_to_function(compiled.fndesc.llvm_func_name))


_EMPTY = np.zeros(0, dtype=np.float64)


def params_of(component: Any, what: str) -> NDArray[np.float64]:
    """``component.hook_parameters()`` as the array a hook reads.

    Parameters
    ----------
    component : Any
        A crack rule or loading protocol.
    what : str
        Names it in errors.

    Returns
    -------
    ndarray of float64, shape (P,)
        The parameters.
    """
    try:
        return np.ascontiguousarray(component.hook_parameters(), dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{what}: hook_parameters() must return a tuple of numbers ({err})") from err


def _plain(array: NDArray[Any]) -> NDArray[Any]:
    return array.view(np.ndarray) if type(array) is not np.ndarray else array


def read_only(array: NDArray[Any]) -> NDArray[Any]:
    """A read-only view of ``array`` (plain ndarray, no copy): a :class:`Pile`'s ``cracked`` and ``stress``.

    numba types it as a read-only array, so a hook that writes one does not
    compile ("Cannot modify readonly array"): the kernel would not see the
    write (a grain healed in a hook kept its block's maximum stale), and
    the reference backend would.

    Parameters
    ----------
    array : ndarray
        The array.

    Returns
    -------
    ndarray
        The view.
    """
    view = _plain(array).view()
    view.flags.writeable = False
    return view


def state_pile(state: Any, variates: NDArray[np.float64], blocks: bool, stream: Any = None) -> Pile:
    """A :class:`Pile` of a ``PileState``'s arrays (no copies), for a hook called from Python.

    Parameters
    ----------
    state : PileState
        The reference backend's state.
    variates : ndarray of float64, shape (B,)
        The transfer rule's variates for the hook.
    blocks : bool
        Compute the max structure (a load hook reads it), else leave it empty.
    stream : VariateStream or None, optional
        Whose uniform generator :func:`uniform` draws from; default ``state.stream``
        (none if the state has no stream).

    Returns
    -------
    Pile
        Views of the state's arrays.
    """
    from granular_crack._kernels import incremental

    g = state.graph
    stress, thresholds, cracked = _plain(state.stress), _plain(state.thresholds), _plain(state.cracked)
    bmax, smax = _EMPTY, _EMPTY
    stream = getattr(state, "stream", None) if stream is None else stream
    if blocks:
        bmax, smax, _ = incremental.blocks(stress, thresholds, cracked, 0.0)
    return Pile(
        g.child_ptr, g.child_idx, g.parent_ptr, g.parent_idx, g.parent_edge, g.column,
        _plain(state.f), _plain(state.share), thresholds, read_only(cracked), read_only(stress), variates,
        bmax, smax,
        uniform_source(None if stream is None else stream.uniform_rng),
    )  # fmt: skip


def _note(state: Any, log: Log) -> None:
    """Tell the ``Recorded`` arrays of a ``RecordedState`` what a hook called from Python wrote."""
    for name, idx in (
        ("f", log.cols[: log.n[N_COLS]]),
        ("share", log.edges[: log.n[N_EDGES]]),
        ("thresholds", log.grains[: log.n[N_GRAINS]]),
    ):
        noted = getattr(getattr(state, name), "noted", None)
        if noted is not None and idx.size:
            noted(idx.copy())


def run_crack_hook(rule: Any, state: Any, grains: NDArray[np.int64], stream: Any) -> None:
    """Run the rule's ``crack_hook`` on ``grains`` from Python (the reference backend's ``crack()``).

    Parameters
    ----------
    rule : CrackRule
        A rule declaring a ``crack_hook``.
    state : PileState
        The reference backend's state, changed in place.
    grains : ndarray of int64, shape (k,)
        The grains that crack in this sweep.
    stream : VariateStream
        Where the hook's variates are taken from.
    """
    from granular_crack._kernels.incremental import threshold_crack_need

    g = state.graph
    grains = np.ascontiguousarray(grains, dtype=np.int64)
    need, _ = threshold_crack_need(grains, g.parent_ptr, g.parent_idx, g.child_ptr)
    stream.ensure(need)
    pile = state_pile(state, stream.buffer, blocks=False, stream=stream)
    log = new_log(g.n_columns, g.parent_idx.shape[0], g.n_grains)
    hook = declared_hook(rule, "crack_hook")
    hook_address(hook, crack_signature(pile, log), f"crack rule {rule.name!r}: crack_hook")
    log.n[POS] = stream.pos
    hook(grains, params_of(rule, f"crack rule {rule.name!r}"), pile, log)
    stream.pos = int(log.n[POS])
    _note(state, log)


def bad_load(what: str, scale: float, trigger: int, n: int) -> ComponentError:
    """The error for a load hook that returned a bad ``(scale, trigger)``, on either backend.

    Parameters
    ----------
    what : str
        Names the protocol ("loading protocol 'x'").
    scale, trigger : float, int
        What the hook returned.
    n : int
        The number of grains.

    Returns
    -------
    ComponentError
        To raise.
    """
    return ComponentError(
        f"{what}: load_hook returned scale {scale!r} and trigger {trigger}; it must return a positive "
        f"finite scale and an intact grain in 0 .. {n - 1}, or trigger -1"
    )


def run_load_hook(protocol: Any, state: Any) -> int:
    """Run the protocol's ``load_hook`` from Python (the reference backend's ``load()``).

    Sets ``state.scale`` to the scale the hook returns, when it returns a trigger.

    Parameters
    ----------
    protocol : LoadingProtocol
        A protocol declaring a ``load_hook``.
    state : PileState
        The reference backend's state.

    Returns
    -------
    int
        The trigger grain, or -1 for none.
    """
    g = state.graph
    pile = state_pile(state, _EMPTY, blocks=True)
    log = new_log(g.n_columns, g.parent_idx.shape[0], g.n_grains)
    what = f"loading protocol {protocol.name!r}"
    hook = declared_hook(protocol, "load_hook")
    hook_address(hook, load_signature(pile, log), f"{what}: load_hook")
    scale, trigger = hook(float(state.scale), params_of(protocol, what), pile, log)
    _note(state, log)
    trigger = int(trigger)
    if trigger < -1:  # -1 is "no load"; below it, as the kernel does
        raise bad_load(what, float(scale), trigger, g.n_grains)
    if trigger >= 0:
        if trigger >= g.n_grains or state.cracked[trigger] or not (scale > 0.0 and np.isfinite(scale)):
            raise bad_load(what, float(scale), trigger, g.n_grains)
        state.scale = float(scale)
    return trigger


# A first run on a full disk compiles the kernels in memory instead of failing (compilation.py).
tolerate_cache_failures(globals())
