"""The mutable state of a pile during a run, shared by every backend.

The stress is stored in *reduced units*: the true stress is
``scale * stress`` and the true piston force ``scale * f``. Loading changes
only ``scale`` (the field is linear in ``f``), so it needs no recomputation,
and every backend computes the same reduced field bit for bit.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np
from numpy.typing import NDArray

from granular_crack.lattice.base import LatticeGraph

if TYPE_CHECKING:
    from granular_crack.engine.stream import VariateStream

#: ``f`` is multiplied by this exact power of two when its largest entry falls
#: below :data:`RENORMALISE_BELOW`, so that repeated ``f -> alpha f`` cannot
#: underflow the whole piston; powers of two keep the arithmetic exact.
RENORMALISE_BY = 2.0**256
RENORMALISE_BELOW = 2.0**-256
#: An entry of ``f`` below the field's smallest normal number has lost its
#: precision (a column cracked so often, at a small ``alpha``, that its force
#: fell out of float64's range beside the others): it is set to 0, so the loss
#: is exact, the same on every backend, and visible (``precision_limit``).
LOST_BELOW = float(np.finfo(np.float64).tiny)  # 2**-1022


def column_mean(f: NDArray[np.float64]) -> float:
    """The mean piston force, summed column by column from the left as the kernels sum it.

    ``force = scale * column_mean(f)`` is what both backends record, bit for
    bit (``_kernels.full.column_mean``). NumPy's ``mean`` sums pairwise, in
    another order: the two backends' forces differed in the last bit on
    most avalanches of a pile 8 or more columns wide. ``cumsum`` adds in
    order.

    Parameters
    ----------
    f : ndarray of float64, shape (L,)
        Piston force per column, reduced units.

    Returns
    -------
    float
        Their mean, reduced units.
    """
    return float(np.cumsum(f)[-1]) / f.shape[0]


def forces_lost(f: NDArray[np.float64], alpha: float) -> bool:
    """Whether float64's range has taken a column force: the stop rule ``precision_limit``.

    With ``0 < alpha < 1`` no column force is 0 in exact arithmetic, so one
    below ``LOST_BELOW`` fell out of range and was dropped (:func:`renormalise`);
    with ``alpha`` 0 or 1 a zero force is the model's. The kernels' stop rule
    (``_kernels.full.stop_code``) makes this very test, so both backends stop alike.

    Parameters
    ----------
    f : ndarray of float64, shape (L,)
        The column forces.
    alpha : float
        The factor a crack multiplies its column's force by.

    Returns
    -------
    bool
        True if a force was lost.
    """
    return 0.0 < alpha < 1.0 and bool(np.any(f < LOST_BELOW))


def renormalise(f: NDArray[np.float64], below: float, by: float, lost_below: float) -> bool:
    """Keep the piston ``f`` in range after an avalanche, in place.

    Entries in ``(0, lost_below)`` become 0; then, while the largest entry is
    below ``below``, every entry is multiplied by ``by`` (an exact power of
    two). The plain version of ``_kernels.full.renormalise``: every backend
    does exactly this, so they stay identical bit for bit.

    Parameters
    ----------
    f : ndarray of float64, shape (L,)
        The column forces, in reduced units.
    below, by : float
        :data:`RENORMALISE_BELOW` and :data:`RENORMALISE_BY` (or a float32
        field's own).
    lost_below : float
        The field's smallest normal number (:data:`LOST_BELOW`).

    Returns
    -------
    bool
        True if ``f`` changed (the field must then be recomputed).
    """
    lost = (f > 0.0) & (f < lost_below)
    changed = bool(lost.any())
    f[lost] = 0.0
    peak = float(f.max()) if f.size else 0.0
    while 0.0 < peak < below:
        f *= by
        peak *= by
        changed = True
    return changed


def _assigned(state: Any, name: str, value: Any) -> Any:
    """What ``state.<name> = value`` stores: an array of the field's dtype and shape, or a ValueError.

    Both backends take a whole-array assignment alike: a copy of a value that
    NumPy broadcasts to the array's shape, as the array's dtype (a list or a
    scalar works; another shape, or values that are not numbers of that kind
    -- None, strings, floats for the cracked flags or crack times -- are
    refused, naming the field). A copy: the caller's array, written later,
    is not the pile's (on the compiled engine it never was).
    """
    current = getattr(state, name)
    kinds = {"b": "b", "i": "biu", "u": "biu", "f": "biuf"}[current.dtype.kind]
    try:
        given = np.asarray(value)
        if given.dtype.kind not in kinds:
            raise TypeError(given.dtype)
        return np.array(np.broadcast_to(given.astype(current.dtype), current.shape))
    except (ValueError, TypeError):
        raise ValueError(
            f"state.{name} = {'an array' if isinstance(value, np.ndarray) else 'a ' + type(value).__name__}"
            f" of shape {np.shape(value)}: it must be numbers of "
            f"shape {current.shape} (or one number for every entry), as {current.dtype}"
        ) from None


def _on_assign(state: Any, attribute: Any, value: Any) -> Any:
    return _assigned(state, attribute.name, value)


@attrs.define(eq=False)
class PileState:
    """Arrays of one pile.

    Attributes
    ----------
    graph : LatticeGraph
        The lattice.
    f : ndarray of float64, shape (L,)
        Piston force per column, reduced units.
    share : ndarray of float64, shape (E,)
        Share of its parent's load per edge.
    thresholds : ndarray of float64, shape (N,)
        Crack thresholds (true units).
    cracked : ndarray of bool, shape (N,)
        Which grains are cracked.
    crack_time : ndarray of int64, shape (N,)
        Avalanche that cracked the grain, 0 if intact.
    stress : ndarray of float64, shape (N,)
        Reduced stress ``w / scale``.
    scale : float
        Factor from reduced to true units, set by the loading protocol.
    stream : VariateStream or None
        The run's :class:`~granular_crack.engine.stream.VariateStream`;
        a loading protocol draws its random numbers from ``stream.uniform(n)``.
    """

    graph: LatticeGraph
    # A whole-array assignment after construction goes through _assigned (both backends alike).
    f: NDArray[np.float64] = attrs.field(on_setattr=_on_assign)
    share: NDArray[np.float64] = attrs.field(on_setattr=_on_assign)
    thresholds: NDArray[np.float64] = attrs.field(on_setattr=_on_assign)
    cracked: NDArray[np.bool_] = attrs.field(on_setattr=_on_assign)
    crack_time: NDArray[np.int64] = attrs.field(on_setattr=_on_assign)
    stress: NDArray[np.float64] = attrs.field(on_setattr=_on_assign)
    scale: float = 1.0
    stream: VariateStream | None = None

    def crack_map(self) -> NDArray[np.int64]:
        """``crack_time`` in the lattice's shape, or empty where the scene keeps no crack map.

        Returns
        -------
        ndarray of int64, shape ``graph.shape`` or (0,)
            The avalanche that cracked each grain, 0 if intact (a view of
            ``crack_time``, not a copy).
        """
        return self.crack_time.reshape(self.graph.shape) if self.crack_time.size else self.crack_time

    def most_loaded(self) -> tuple[float, int]:
        """The largest ``stress / threshold`` of an intact grain, and that grain (the lowest on a tie).

        What the extremal loading brings to threshold, for a loading protocol's
        ``load()``. Here NumPy over every grain (the reference backend's state);
        the compiled engine's state (:class:`RecordedState`) reads its max
        structure instead, with the same answer bit for bit.

        Returns
        -------
        peak : float
            That ratio (reduced stress per unit of threshold): ``1 / peak`` is the
            scale that brings the grain to threshold.
        grain : int
            The grain; ``(0.0, -1)`` where no intact grain carries load.
        """
        ratio = np.where(self.cracked, 0.0, self.stress / self.thresholds)
        if ratio.size == 0:
            return 0.0, -1
        grain = int(np.argmax(ratio))
        peak = float(ratio[grain])
        return (peak, grain) if peak > 0.0 else (0.0, -1)

    def crack_threshold(self, grains: NDArray[np.int64], alpha: float, stream: VariateStream) -> None:
        """Apply the paper's crack consequences to ``grains`` (see :func:`crack_threshold`).

        A method, so that the compiled engine's state (:class:`RecordedState`)
        runs it compiled while this one, the reference backend's, stays plain Python.

        Parameters
        ----------
        grains : ndarray of int64, shape (n,)
            The grains that crack.
        alpha : float
            The factor ``f -> alpha f`` of a cracked grain's column.
        stream : VariateStream
            The run's variates, for a rerouting split among several children.
        """
        crack_threshold(self, grains, alpha, stream)


def crack_threshold(state: PileState, grains: NDArray[np.int64], alpha: float, stream: VariateStream) -> None:
    """The paper's crack consequences, in plain Python: ``f -> alpha f`` and load rerouting.

    The oracle of the compiled twin that a :class:`RecordedState` runs
    (``_kernels.incremental.threshold_crack``); both consume the stream alike.

    Parameters
    ----------
    state : PileState
        The pile; its ``f`` and ``share`` are updated in place.
    grains : ndarray of int64, shape (n,)
        The grains that crack.
    alpha : float
        The factor ``f -> alpha f`` of a cracked grain's column.
    stream : VariateStream
        The run's variates, for a rerouting split among several children.
    """
    from granular_crack.crack.threshold import reroute

    g_ = state.graph
    for g in grains.tolist():
        state.f[g_.column[g]] *= alpha
        for j in range(g_.parent_ptr[g], g_.parent_ptr[g + 1]):
            reroute(state, int(g_.parent_idx[j]), int(g_.parent_edge[j]), g, stream)


class Recorded(np.ndarray):  # type: ignore[type-arg]
    """One of the engine's arrays, handed to a plain-Python rule, that notes which entries it writes.

    Writes through indexing (``a[i] = v``, ``a[idx] *= w``), in-place
    operators and ufuncs with ``out=`` (``a += v``, ``np.multiply(a, 2,
    out=a)``, ``np.add.at(a, idx, v)``), ``fill``/``put``/``sort`` and the
    NumPy functions that write into an argument (``np.copyto``, ``np.put``,
    ``np.place``, ``np.putmask``) are noted: by index where they name
    entries, as "every entry" otherwise. A write into an array derived from
    it (a slice ``v = a[2:5]; v[0] = 1``) counts as "every entry", and so do
    ``partition``, ``a.flat[i] = v`` (by index), ``np.put_along_axis`` and
    ``np.fill_diagonal``. Not seen: writes through ``np.asarray(a)`` or
    ``a.view(np.ndarray)``, which drop the recording, and writes by code
    outside NumPy's dispatch, which takes the array's memory directly (a
    generator's ``rng.shuffle(a)``, a compiled function of your own, a
    buffer); don't write through those.
    """

    _log: list[NDArray[np.int64]] | None
    _whole: list[bool] | None
    _root: NDArray[np.generic] | None
    # The plain array a recorded array wraps (wrap()), None for one derived from it: indexing
    # reads and writes through it, without making a plain view at every access.
    _engine: NDArray[np.generic] | None

    def __array_finalize__(self, obj: object) -> None:
        self._log = getattr(obj, "_log", None)
        self._whole = getattr(obj, "_whole", None)
        self._engine = None
        # A derived array (view or copy) keeps its root, to find out whether it shares memory with it.
        self._root = None
        if isinstance(obj, Recorded) and obj._log is not None:
            self._root = obj._root if obj._root is not None else obj.view(np.ndarray)

    @classmethod
    def wrap(cls, array: NDArray[np.generic]) -> Recorded:
        """``array`` as a recorded view, with an empty log.

        Parameters
        ----------
        array : ndarray
            The array to record writes to (not copied).

        Returns
        -------
        Recorded
            A view of ``array``.
        """
        out = array.view(cls)
        out._log, out._whole, out._root = [], [False], None
        out._engine = array
        return out

    def plain(self) -> NDArray[np.generic]:
        """The array as a plain ``ndarray`` view (writes to it are not logged).

        Returns
        -------
        ndarray
            A view of the same memory.
        """
        return self.view(np.ndarray)

    def take_log(self) -> tuple[NDArray[np.int64] | None, bool]:
        """The entries written since the last call, and clear the log.

        Returns
        -------
        indices : ndarray of int64, shape (n,), or None
            The indices written (possibly repeated), or None if none were noted
            or every entry may have been.
        whole : bool
            Whether every entry may have been written.
        """
        assert self._log is not None and self._whole is not None
        whole = self._whole[0]
        idx = None
        if self._log and not whole:
            idx = self._log[0] if len(self._log) == 1 else np.concatenate(self._log)
        self._log.clear()
        self._whole[0] = False
        return idx, whole

    def take_indices(self) -> NDArray[np.int64] | None:
        """The entries written since the last call, as one index array, and clear the log.

        What the engine hands the kernel after a plain-Python component's event.

        Returns
        -------
        ndarray of int64, shape (n,), or None
            The indices written (possibly repeated), every index where every
            entry may have been, or None where nothing was noted. Always a
            writable C-contiguous int64 array, the type the kernel's entry
            point was resolved for.
        """
        idx, whole = self.take_log()
        if whole:
            return np.arange(self.shape[0], dtype=np.int64)
        if idx is None:
            return None
        # What note() logs already is one (copies, flatnonzero, aranges); noted() takes what
        # compiled code gives, checked here once rather than at every note.
        if (
            type(idx) is not np.ndarray
            or idx.dtype != np.int64
            or not (idx.flags.c_contiguous and idx.flags.writeable)
        ):
            idx = np.array(idx, dtype=np.int64)  # a plain, writable, C-contiguous copy
        return idx

    def written(self) -> bool:
        """Whether an entry was noted written since the last :meth:`take_log`.

        Returns
        -------
        bool
            True where some entry, or every entry, may have been written.
        """
        return bool(self._log) or bool(self._whole and self._whole[0])

    def noted(self, idx: NDArray[np.int64]) -> None:
        """Note writes to the entries ``idx`` (made by compiled code, which the array cannot see).

        Parameters
        ----------
        idx : ndarray of int64, shape (n,)
            The indices written.
        """
        if self._log is not None:
            self._log.append(idx)

    def note(self, key: object = None) -> None:
        """Note a write to the entries ``key`` selects.

        Parameters
        ----------
        key : object, optional
            An index as ``a[key]`` takes it: an int, a slice, an integer or
            boolean array or list; None (default) or anything else: every entry.
        """
        log, whole = self._log, self._whole
        if log is None or whole is None:
            return
        if self._root is not None:  # a derived array: every entry of the root, if it shares memory
            if np.may_share_memory(self.view(np.ndarray), self._root):
                whole[0] = True
            return
        if whole[0]:
            return
        if type(key) is np.ndarray:  # first, the common case: an index array (``a[idx] *= w``)
            kind = key.dtype.kind
            if kind in "iu":
                self._log_indices(key, in_range=False)
                return
            n = self.shape[0]
            if kind == "b" and key.shape == (n,):
                log.append(np.flatnonzero(key))
            else:
                whole[0] = True
            return
        n = self.shape[0]
        if isinstance(key, int | np.integer):
            log.append(np.array([int(key) % n if n else 0], dtype=np.int64))
        elif isinstance(key, slice):
            log.append(np.arange(*key.indices(n), dtype=np.int64))
        elif isinstance(key, np.ndarray | list):  # a list, or a Recorded or other ndarray subclass
            self.note(np.asarray(key))  # a plain ndarray: the index-array case above
        else:
            whole[0] = True

    def _log_indices(self, key: NDArray[np.integer], in_range: bool) -> None:
        """Log the entries of the integer index array ``key`` (a root array's log, not whole).

        A copy, since the caller may reuse its array, with the indices wrapped into
        ``[0, n)`` in place: the kernel reads the log with no bounds check.
        ``in_range``: NumPy has just indexed with ``key`` (a write went
        through), so every index is in ``[-n, n)`` and only negative ones need
        wrapping. A few indices are looked at in Python first: on so few entries
        NumPy's integer remainder (1-3 us) or ``.min()`` (3 us) costs more than
        ``min()`` and ``max()`` of a list (under 1 us), on this project's machine.
        """
        assert self._log is not None
        k = key.astype(np.int64)
        if k.ndim != 1:
            k = k.reshape(-1)
        n = self.shape[0]
        if k.size > 32:
            np.remainder(k, max(n, 1), out=k)
        elif k.size:
            entries = k.tolist()
            if min(entries) < 0 or (not in_range and max(entries) >= n):
                np.remainder(k, max(n, 1), out=k)
        self._log.append(k)

    def __getitem__(self, key: Any) -> Any:
        engine = self._engine
        if engine is not None and type(key) is int:
            return engine[key]  # one entry (a rule's loop over grains): a scalar, nothing to record
        if engine is not None and type(key) is np.ndarray and key.dtype.kind in "biu":
            return engine[key]  # a rule's most common read (``cracked[idx]``): a plain copy, see below
        plain = engine if engine is not None else self.view(np.ndarray)
        result = plain[_plain(key)]
        # A scalar or a copy (fancy indexing) is not the engine's memory: a plain array, so that
        # a rule's arithmetic on it (``a[idx] *= w`` reads one) runs at NumPy's speed. A view
        # keeps recording: a write through it counts as every entry of its root. An index
        # array always gives a copy, known without asking NumPy.
        if (
            not isinstance(result, np.ndarray)
            or (type(key) is np.ndarray and key.dtype.kind in "biu")
            or not np.may_share_memory(result, plain)
        ):
            return result
        out = result.view(Recorded)
        out._log, out._whole = self._log, self._whole
        out._root = self._root if self._root is not None else plain
        return out

    def __setitem__(self, key: Any, value: Any) -> None:
        engine = self._engine
        if engine is not None and type(key) is np.ndarray and key.dtype.kind in "iu":
            # A rule's most common write (``a[idx] *= w``), on a root array, logged without the
            # rest of note()'s questions: the write itself has checked the indices' range.
            engine[key] = _plain(value)
            if self._log is not None and self._whole is not None and not self._whole[0]:
                self._log_indices(key, in_range=True)
            return
        plain = engine if engine is not None else self.view(np.ndarray)
        plain[_plain(key)] = _plain(value)
        self.note(key)

    def __array_ufunc__(self, ufunc: Any, method: str, *inputs: Any, **kwargs: Any) -> Any:
        args = [_plain(x) for x in inputs]
        out = kwargs.get("out")
        if out is not None:
            kwargs["out"] = tuple(_plain(o) for o in out)
        result = getattr(ufunc, method)(*args, **kwargs)
        if method == "at" and isinstance(inputs[0], Recorded):
            inputs[0].note(_plain(inputs[1]) if len(inputs) > 1 else None)
        if out is not None:
            for o in out:
                if isinstance(o, Recorded):
                    o.note(None)
            return out[0] if len(out) == 1 else out
        return result

    def __array_function__(self, func: Any, types: Any, args: Any, kwargs: Any) -> Any:
        result = func(*[_plain(a) for a in args], **{k: _plain(v) for k, v in kwargs.items()})
        if func in _WRITERS and args and isinstance(args[0], Recorded):
            ind = args[1] if len(args) > 1 else kwargs.get("ind")
            if func is np.put and ind is not None:
                mode = args[3] if len(args) > 3 else kwargs.get("mode", "raise")
                args[0].note(_put_indices(_plain(ind), mode, args[0].shape[0]))
            else:
                args[0].note(None)
        target = kwargs.get("out")
        if isinstance(target, Recorded):
            target.note(None)
        return result

    def fill(self, value: Any) -> None:
        """``ndarray.fill``, logged as a write of every entry.

        Parameters
        ----------
        value : scalar
            The value every entry gets.
        """
        self.view(np.ndarray).fill(value)
        self.note(None)

    def put(self, indices: Any, values: Any, mode: Any = "raise") -> None:
        """``ndarray.put``, logged as a write of ``indices``.

        Parameters
        ----------
        indices : array_like of int
            The flat indices written.
        values : array_like
            The values written.
        mode : {"raise", "wrap", "clip"}, optional
            How out-of-bounds indices are handled, as in ``ndarray.put``.
        """
        self.view(np.ndarray).put(_plain(indices), _plain(values), mode)
        self.note(_put_indices(_plain(indices), mode, self.shape[0]))

    def sort(self, *args: Any, **kwargs: Any) -> None:
        """``ndarray.sort``, logged as a write of every entry.

        Parameters
        ----------
        *args, **kwargs
            Passed on to ``ndarray.sort`` (``axis``, ``kind``, ``order``).
        """
        self.view(np.ndarray).sort(*args, **kwargs)
        self.note(None)

    def partition(self, *args: Any, **kwargs: Any) -> None:
        """``ndarray.partition``, logged as a write of every entry.

        Parameters
        ----------
        *args, **kwargs
            Passed on to ``ndarray.partition`` (``kth``, ``axis``, ``kind``, ``order``).
        """
        self.view(np.ndarray).partition(*args, **kwargs)
        self.note(None)

    @property  # type: ignore[override]
    def flat(self) -> _Flat:
        """``ndarray.flat``, whose writes (``a.flat[i] = v``, ``a.flat = v``) are noted.

        Returns
        -------
        _Flat
            Reads and writes as ``ndarray.flat`` does (every other attribute is the flatiter's).
        """
        return _Flat(self)

    @flat.setter
    def flat(self, value: Any) -> None:
        self.view(np.ndarray).flat = _plain(value)  # type: ignore[misc]  # NumPy assigns it
        self.note(None)


class _Flat:
    """A recorded array's ``flat``: ``ndarray.flat`` whose item assignments are noted.

    Not a ``numpy.flatiter`` itself (``isinstance`` says no); everything else is the flatiter's.
    """

    def __init__(self, owner: Recorded) -> None:
        self._owner = owner
        self._flat = owner.view(np.ndarray).flat

    def __getattr__(self, name: str) -> Any:  # base, index, coords, copy()...
        return getattr(self._flat, name)

    def __next__(self) -> Any:
        return next(self._flat)

    def __getitem__(self, key: Any) -> Any:
        return self._flat[_plain(key)]

    def __setitem__(self, key: Any, value: Any) -> None:
        self._flat[_plain(key)] = _plain(value)
        # A flat index is the entry's on the engine's 1-D arrays; of a derived array, any entry.
        self._owner.note(_plain(key) if self._owner.ndim == 1 else None)

    def __iter__(self) -> Iterator[Any]:
        return iter(self._flat)

    def __len__(self) -> int:
        return len(self._flat)

    def __array__(self, dtype: Any = None, copy: Any = None) -> NDArray[Any]:
        return np.asarray(self._flat.copy(), dtype=dtype)


# NumPy functions that write into their first argument (np.put's entries are logged by index).
_WRITERS = {np.copyto, np.put, np.place, np.putmask, np.put_along_axis, np.fill_diagonal}


def _put_indices(indices: Any, mode: Any, n: int) -> NDArray[np.int64]:
    """The entries ``put(indices, ..., mode)`` wrote on ``n`` entries (it has run: they are valid)."""
    k = np.asarray(indices).astype(np.int64).reshape(-1)
    if mode == "clip":  # out-of-range indices went to the first or last entry
        return np.clip(k, 0, max(n - 1, 0))
    return k % max(n, 1)  # "wrap", and negative indices under "raise"


def _plain(x: Any) -> Any:
    return x.view(np.ndarray) if isinstance(x, Recorded) else x


#: The arrays of a :class:`RecordedState` whose writes the engine follows.
RECORDED = ("f", "share", "thresholds", "cracked", "stress")
_RATIO = ("stress", "thresholds", "cracked")  # what the max structure is a function of
_ASSIGNED_INTO = (*RECORDED, "crack_time")  # a whole-array assignment copies into the engine's


class RecordedState(PileState):
    """The pile as a plain-Python rule or protocol sees it inside the compiled engine.

    Its arrays are the engine's own (no copy), as :class:`Recorded` arrays
    that note the entries written, so that the engine updates only what a
    rule changed. Assigning a whole array (``state.f = g``) copies into the
    engine's array.

    Parameters
    ----------
    state : PileState
        The engine's pile, whose arrays this one shares (no copy).
    stream : VariateStream
        The run's variates, as the state's ``stream``.
    """

    def __init__(self, state: PileState, stream: VariateStream) -> None:
        super().__init__(
            graph=state.graph,
            f=Recorded.wrap(state.f),
            share=Recorded.wrap(state.share),
            thresholds=Recorded.wrap(state.thresholds),
            cracked=Recorded.wrap(state.cracked),
            crack_time=state.crack_time,
            stress=Recorded.wrap(state.stress),
            scale=state.scale,
            stream=stream,
        )
        # What crack_threshold hands the compiled twin, once: the lattice, and the plain arrays the
        # Recorded ones wrap, which compiled code writes (the writes noted).
        g = state.graph
        self._crack_arrays = (
            g.child_ptr, g.child_idx, g.parent_ptr, g.parent_idx, g.parent_edge, g.column,
            state.f, state.share, state.cracked,
        )  # fmt: skip

    #: The kernel's arrays with its max structure, current while a ``load()`` runs (the engine
    #: sets it around the call, :meth:`reading_max_structure`); None otherwise.
    _pile: Any = None

    @contextlib.contextmanager
    def reading_max_structure(self, pile: Any) -> Iterator[None]:
        """Let :meth:`most_loaded` read the kernel's max structure inside the ``with`` block.

        Parameters
        ----------
        pile : granular_crack.hooks.Pile
            The kernel's arrays; its ``block_max`` and ``super_max`` must be current
            for this state's ``stress``, ``thresholds`` and ``cracked`` (the
            engine's, as before a loading step), and its ``stress`` this state's.

        Yields
        ------
        None
            Inside the block, :meth:`most_loaded` may read ``pile``; after it, never.
        """
        self._pile = pile
        try:
            yield
        finally:
            self._pile = None

    def most_loaded(self) -> tuple[float, int]:
        """:meth:`PileState.most_loaded`, from the kernel's max structure where it is current.

        That is inside a ``load()`` (:meth:`reading_max_structure`) until the
        protocol writes ``stress``, ``thresholds`` or ``cracked``: then, as in a
        ``crack()``, the answer comes from NumPy over every grain. Both give the
        same numbers; the max structure reads about ``N / 2000`` entries.

        Returns
        -------
        tuple of (float, int)
            ``(peak, grain)``; ``(0.0, -1)`` where no intact grain carries load.
        """
        pile = self._pile
        if pile is None or any(_rec(getattr(self, name)).written() for name in _RATIO):
            return super().most_loaded()
        from granular_crack.hooks import most_loaded

        peak, grain = most_loaded(pile)  # (0.0, -1) where no intact grain carries load
        return (float(peak), int(grain)) if grain >= 0 else (0.0, -1)

    def __setattr__(self, name: str, value: Any) -> None:
        # Into the engine's own array (crack_time too, which the engine keeps but does not follow):
        # rebinding the view's attribute would leave the engine's unchanged.
        if name in _ASSIGNED_INTO and hasattr(self, name):
            mine = getattr(self, name)
            if value is not mine:
                mine[...] = _assigned(self, name, value)
            return
        super().__setattr__(name, value)

    def crack_threshold(self, grains: NDArray[np.int64], alpha: float, stream: VariateStream) -> None:
        """:func:`crack_threshold` in the compiled kernel, the writes noted.

        Parameters
        ----------
        grains : ndarray of int64, shape (n,)
            The grains that crack.
        alpha : float
            The factor ``f -> alpha f`` of a cracked grain's column.
        stream : VariateStream
            The run's variates, for a rerouting split among several children.
        """
        # Once per sweep of a plain-Python crack rule that calls super().crack(): one compiled
        # call, on the engine's arrays themselves (the plain ones this state wraps).
        grains = np.ascontiguousarray(grains, dtype=np.int64)
        while True:
            pos, n_edges, cols, edges = _threshold_crack_logged()(
                grains, float(alpha), *self._crack_arrays, stream.buffer, stream.pos
            )
            if pos >= 0:
                break
            stream.ensure(n_edges)  # too few variates left: n_edges is how many it may take
        stream.pos = pos
        _rec(self.f).noted(cols)
        _rec(self.share).noted(edges[:n_edges])


@functools.cache
def _threshold_crack_logged() -> Any:
    # Imported on first use: the kernels import the engine (hooks -> kernels -> engine).
    from granular_crack._kernels.incremental import threshold_crack_logged

    return threshold_crack_logged


def _rec(array: NDArray[Any]) -> Recorded:
    assert isinstance(array, Recorded)
    return array
