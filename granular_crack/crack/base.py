"""The crack-rule interface: when a grain cracks and what changes when it does."""

from __future__ import annotations

import contextlib
from abc import ABC, abstractmethod
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from granular_crack.errors import ComponentError
from granular_crack.lattice.base import LatticeGraph
from granular_crack.parameters import Configurable
from granular_crack.scene import THRESHOLD_RANGE

if TYPE_CHECKING:
    from granular_crack.engine.state import PileState
    from granular_crack.engine.stream import VariateStream


class CrackRule(Configurable, ABC):
    """Base class of crack rules.

    Override :meth:`thresholds`, :meth:`at_threshold` and :meth:`crack`, in
    plain Python. The compiled engine keeps the stress field and calls
    :meth:`crack` once per sweep, on the grains that cracked in it; what
    ``crack`` writes into the state (``f``, shares, thresholds) is noted and
    updated incrementally. A rule's own :meth:`at_threshold` and
    :meth:`select` run before each sweep, on the whole field as it then is
    (NumPy over ``N`` grains per sweep); they only read the state.

    A rule declares, as class attributes, what the compiled engine runs for
    it without calling Python: ``compiled_at_threshold = True`` says that
    :meth:`at_threshold` is the paper's test ``scale * stress >= thresholds *
    (1 - self.tie_tol)`` on intact grains and :meth:`select` the update order
    ``self.schedule``, which the kernels then test only on the grains they
    recompute; ``compiled_crack = True``
    says that :meth:`crack` is the paper's ``f -> self.alpha f`` and load
    rerouting. A class that defines its own ``at_threshold`` or ``crack``
    without declaring the flag next to it has the flag False (set when the
    class is made, by :meth:`__init_subclass__`): its Python method runs.

    A scene builds the rule as ``cls(**scene.crack_params)`` plus the scene
    fields named in ``scene_parameters``.
    """

    name: ClassVar[str]
    interface: ClassVar[str] = "crack rule"
    params_field: ClassVar[str] = "crack_params"

    @abstractmethod
    def thresholds(self, graph: LatticeGraph, rng: np.random.Generator) -> NDArray[np.float64]:
        """Crack threshold of every grain.

        Parameters
        ----------
        graph : LatticeGraph
            The lattice.
        rng : numpy.random.Generator
            The run's generator, for random thresholds.

        Returns
        -------
        ndarray of float64, shape (N,)
            Thresholds, finite and > 0.
        """

    @abstractmethod
    def at_threshold(self, state: PileState) -> NDArray[np.bool_]:
        """The intact grains that crack in the next sweep.

        Called before every sweep; it only reads the state (``scale``
        included). The engine adds an avalanche's trigger on its first sweep.

        Parameters
        ----------
        state : PileState
            The pile.

        Returns
        -------
        ndarray of bool, shape (N,)
            The mask; it must mark intact grains only.
        """

    def select(self, state: PileState, grains: NDArray[np.int64], stream: VariateStream) -> NDArray[np.int64]:
        """The grains of ``grains`` that crack now.

        The update order (docs/model.md, "Update order"). Default: all of them,
        in one sweep; the others stay intact and are tested again after the sweep.

        Parameters
        ----------
        state : PileState
            The pile.
        grains : ndarray of int64, shape (k,)
            The intact grains at threshold, ascending; read-only (return
            a selection, do not change it).
        stream : VariateStream
            The run's variates, for a rule that draws.

        Returns
        -------
        ndarray of int64
            The grains that crack, at least one, each once; they crack in
            this order (the built-in rules return them ascending).
        """
        return grains

    @abstractmethod
    def crack(self, state: PileState, grains: NDArray[np.int64], stream: VariateStream) -> None:
        """Apply the consequences of cracking ``grains``.

        Parameters
        ----------
        state : PileState
            The pile.
        grains : ndarray of int64, shape (k,)
            The grains that crack, in :meth:`select`'s order (ascending for
            the built-in rules), already marked cracked.
        stream : VariateStream
            The run's variates, for a rule that draws.
        """

    #: ``at_threshold`` is the compiled threshold test with ``self.tie_tol``, and ``select``
    #: the update order ``self.schedule`` (parallel if the rule has none) the kernels pick by.
    compiled_at_threshold: ClassVar[bool] = False
    #: The compiled engine runs ``crack`` as :attr:`crack_hook`, not as Python.
    compiled_crack: ClassVar[bool] = False
    #: ``crack`` as a compiled hook (:mod:`granular_crack.hooks`): an ``@numba.njit`` function
    #: ``(grains, params, pile, log) -> None`` the kernels call after each sweep, with
    #: ``params = hook_parameters()``. Declaring one makes ``compiled_crack`` True.
    crack_hook: ClassVar[Any] = None

    def hook_parameters(self) -> tuple[float, ...]:
        """The numbers :attr:`crack_hook` reads as ``params``; default none.

        Returns
        -------
        tuple of float
            Passed to the hook as ``float64``.
        """
        return ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        # A class that writes its own method without declaring it compiled runs that method
        # (select, the update order, belongs to the threshold test: the kernels pick with it).
        for method, flag in (
            ("at_threshold", "compiled_at_threshold"),
            ("select", "compiled_at_threshold"),
        ):
            if method in vars(cls) and flag not in vars(cls):
                setattr(cls, flag, False)
        own = vars(cls)
        if "crack_hook" in own:
            if "compiled_crack" not in own:
                cls.compiled_crack = cls.crack_hook is not None
            if "crack" not in own and cls.crack_hook is not None:
                # The reference backend (and the conformance check) run the same hook from Python.
                cls.crack = _crack_through_hook  # type: ignore[method-assign]
        elif "crack" in own and "compiled_crack" not in own:
            cls.compiled_crack = False

    def load_lost(self, state: PileState) -> bool:
        """Whether float64's range, not the model, has left the pile without load.

        A rule that scales column forces down (the threshold rule's
        ``f -> alpha f`` with ``alpha > 0``) says whether some column's force
        fell out of range (renormalisation sets such a force to 0, see
        docs/model.md, "Numerical representation"); the run then stops with
        ``precision_limit``. Both backends ask it when the loading finds no
        load; before every avalanche a rule with a compiled crack gets the
        kernels' test instead, with its ``alpha``
        (:func:`~granular_crack.engine.state.forces_lost`).

        Parameters
        ----------
        state : PileState
            The pile.

        Returns
        -------
        bool
            True if a force was lost to float64's range. The default: False.
        """
        return False

    def kernel_parameters(self) -> tuple[float, float] | None:
        """The parameters of the compiled kernel, if it runs this whole rule (both flags).

        Returns
        -------
        tuple of (float, float) or None
            ``(alpha, tie_tol)``, else None.
        """
        if not (self.compiled_at_threshold and self.compiled_crack):
            return None
        return (float(getattr(self, "alpha")), float(getattr(self, "tie_tol")))  # noqa: B009


def _crack_through_hook(
    self: CrackRule, state: PileState, grains: NDArray[np.int64], stream: VariateStream
) -> None:
    """``crack()`` of a rule that declares only a :attr:`CrackRule.crack_hook`: the hook, from Python."""
    from granular_crack.hooks import run_crack_hook

    run_crack_hook(self, state, grains, stream)


class SelectionError(ComponentError):
    """What a crack rule's ``at_threshold()`` or ``select()`` returned breaks their contract.

    Raised alike by both backends (:func:`checked_mask`, :func:`checked_grains`,
    :func:`checked_selection`); the conformance check reports it as "valid selection".
    """


def wrote_the_pile(rule: CrackRule, name: str) -> ComponentError:
    """The error for an ``at_threshold()`` or ``select()`` that wrote the pile's array ``name``.

    Parameters
    ----------
    rule : CrackRule
        The rule (named in the message).
    name : str
        The array written: ``"f"``, ``"share"``, ``"thresholds"``, ``"cracked"`` or ``"stress"``.

    Returns
    -------
    ComponentError
        To raise.
    """
    return ComponentError(
        f"crack rule {rule.name!r}: at_threshold() or select() wrote the pile's {name}; "
        "the threshold test only reads the pile (write in crack())"
    )


@contextlib.contextmanager
def selecting(rule: CrackRule) -> Iterator[None]:
    """Run a rule's ``select()`` inside: a write to the read-only ``grains`` it got is a ComponentError.

    Both backends hand ``select()`` the grains at threshold as a read-only
    array (:func:`checked_grains`); NumPy's bare ``ValueError`` named no
    component.

    Parameters
    ----------
    rule : CrackRule
        The rule (named in the message).

    Yields
    ------
    None
    """
    try:
        yield
    except ValueError as error:
        if "read-only" not in str(error):
            raise
        # NumPy does not say which array: most often the grains, but the traceback shows the line.
        raise ComponentError(
            f"crack rule {rule.name!r}: select() wrote a read-only array ({error}); the grains it is "
            "given are read-only: return a selection instead of changing them"
        ) from error


def checked_thresholds(what: str, thresholds: NDArray[np.float64], grains: NDArray[np.int64] | None) -> None:
    """Raise a :class:`~granular_crack.errors.ComponentError` where a written threshold is out of range.

    Both backends check what a plain-Python ``crack()`` or ``load()`` wrote,
    as the engine checks the thresholds a run starts with
    (``scene.THRESHOLD_RANGE``: beyond it float64 loads overflow or underflow;
    a NaN made the backends give different runs).

    Parameters
    ----------
    what : str
        The method, with its component ("crack rule 'x': crack()").
    thresholds : ndarray of float64, shape (N,)
        The pile's thresholds.
    grains : ndarray of int64, shape (k,), or None
        The grains written (the compiled engine knows them); None: every grain.

    Raises
    ------
    ComponentError
        A threshold outside ``THRESHOLD_RANGE`` or NaN.
    """
    low, high = THRESHOLD_RANGE
    values = thresholds if grains is None else thresholds[grains]
    ok = (values >= low) & (values <= high)
    if not ok.all():
        k = int(np.flatnonzero(~ok)[0])
        g = k if grains is None else int(grains[k])
        raise ComponentError(
            f"{what} wrote threshold {float(values[k])!r} at grain {g}; thresholds must be in "
            f"[{low:g}, {high:g}]"
        )


def checked_forces_and_shares(what: str, f: NDArray[np.float64], share: NDArray[np.floating]) -> None:
    """Raise a :class:`~granular_crack.errors.ComponentError` where a force or share is not finite and >= 0.

    Both backends check the piston forces and the shares after a
    plain-Python ``crack()`` or ``load()`` and after a compiled hook (the
    compiled engine the entries written, this every entry: those not
    written were checked before). Before, a negative force stopped a run as
    ``precision_limit``, NaN as ``no_load`` with NaN forces, an infinite one
    recorded infinite forces, and a negative or NaN share ran on with a
    field that meant nothing. (That each parent's shares sum to one is the
    conformance kit's check: a model may lose load on purpose.)

    Parameters
    ----------
    what : str
        The method, with its component ("loading protocol 'x': load()").
    f : ndarray of float64, shape (L,)
        The piston force per column, reduced units.
    share : ndarray of float64 or float32, shape (E,)
        Share of its parent's load per edge.

    Raises
    ------
    ComponentError
        A force, then a share, that is not finite and ``>= 0``; the lowest such entry is named.
    """
    for name, values, rule in (("the piston force f", f, "column forces"), ("share", share, "shares")):
        ok = (values >= 0.0) & (values <= np.finfo(np.float64).max)
        if not ok.all():
            k = int(np.flatnonzero(~ok)[0])
            raise ComponentError(
                f"{what} wrote {name}[{k}] = {float(values[k])!r}; {rule} must be finite and >= 0"
            )


def checked_scale_kept(rule: CrackRule, method: str, before: float, after: Any) -> None:
    """Raise a :class:`~granular_crack.errors.ComponentError` where a rule's ``method`` changed the scale.

    The scale is the loading protocol's (``load()`` sets it before an
    avalanche); the two backends would read a changed one at different
    times, so both refuse it, alike.

    Parameters
    ----------
    rule : CrackRule
        The rule (named in the message).
    method : str
        ``"at_threshold"``, ``"select"`` or ``"crack"``.
    before, after : float, object
        ``state.scale`` before and after the call.

    Raises
    ------
    ComponentError
        ``after`` is not ``before``.
    """
    if after is not before and not (isinstance(after, float) and after == before):
        raise ComponentError(
            f"crack rule {rule.name!r}: {method}() set state.scale from {before!r} to {after!r}; a crack "
            "rule only reads the scale (the loading protocol's load() sets it)"
        )


def checked_mask(rule: CrackRule, at: Any, n: int) -> NDArray[np.bool_]:
    """``at_threshold()``'s return value as a boolean mask, or a :class:`SelectionError` saying why not.

    Every backend checks it the same way.

    Parameters
    ----------
    rule : CrackRule
        The rule whose ``at_threshold()`` returned ``at`` (named in the message).
    at : object
        What ``at_threshold()`` returned.
    n : int
        The number of grains ``N``.

    Returns
    -------
    ndarray of bool, shape (N,)
        The mask, ``at`` itself where it is an array (not copied: only read).

    Raises
    ------
    SelectionError
        Not a boolean array of shape ``(N,)``.
    """
    mask = np.asarray(at)
    if mask.dtype != np.bool_ or mask.shape != (n,):
        raise SelectionError(
            f"crack rule {rule.name!r}: at_threshold() returned {_described(at, mask)}; it must return "
            f"a boolean mask of shape ({n},)"
        )
    return mask


def _described(value: Any, array: NDArray[Any]) -> str:
    """What a method returned, for an error: an array's dtype and shape, anything else its type."""
    if isinstance(value, np.ndarray):
        return f"an array of dtype {array.dtype} and shape {array.shape}"
    return f"{value!r} ({type(value).__name__})" if len(repr(value)) <= 60 else f"a {type(value).__name__}"


def checked_grains(
    rule: CrackRule, mask: NDArray[np.bool_], cracked: NDArray[np.bool_], trigger: int = -1
) -> NDArray[np.int64]:
    """The grains a checked ``at_threshold()`` mask marks, with the trigger; raise if one is cracked.

    Parameters
    ----------
    rule : CrackRule
        The rule whose ``at_threshold()`` gave ``mask`` (named in the message).
    mask : ndarray of bool, shape (N,)
        From :func:`checked_mask`; only read.
    cracked : ndarray of bool, shape (N,)
        The pile's cracked grains.
    trigger : int, optional
        On an avalanche's first sweep, its trigger, which cracks whatever the
        test says (docs/model.md); -1 (default) on the later sweeps.

    Returns
    -------
    ndarray of int64, shape (k,)
        The marked grains and the trigger, ascending, read-only: ``select()``
        gets this array and may not change it.

    Raises
    ------
    SelectionError
        A marked grain is cracked.
    """
    grains = np.flatnonzero(mask)
    # On the k marked grains, not all N: the compiled engine calls this before every sweep.
    bad = grains[cracked[grains]]
    if bad.size:
        raise SelectionError(
            f"crack rule {rule.name!r}: at_threshold() marked grain {int(bad[0])}, which is "
            "cracked; it must mark intact grains only"
        )
    if trigger >= 0 and not mask[trigger]:  # added here, not written into the rule's array
        grains = np.insert(grains, np.searchsorted(grains, trigger), trigger)
    grains.flags.writeable = False  # what select() returns is checked against it
    return grains


def checked_selection(rule: CrackRule, chosen: Any, grains: NDArray[np.int64]) -> NDArray[np.int64]:
    """``select()``'s return value as grain numbers, or a :class:`SelectionError` saying what is wrong.

    Every backend checks it the same way: the grains that crack must be some
    of those at threshold, each once, at least one (else the sweep would never end).

    Parameters
    ----------
    rule : CrackRule
        The rule whose ``select()`` returned ``chosen`` (named in the message).
    chosen : object
        What ``select()`` returned.
    grains : ndarray of int64, shape (k,)
        The intact grains at threshold it chose from, ascending, ``k >= 1``,
        read-only (:func:`checked_grains`).

    Returns
    -------
    ndarray of int64, shape (m,)
        The grains that crack, in ``select()``'s order, ``1 <= m <= k``;
        a writable array.

    Raises
    ------
    SelectionError
        Not integers, none, repeated, or not among ``grains``.
    """
    if chosen is grains:  # the default select(): all of them (read-only, so unchanged)
        return grains.copy()  # writable, as crack() gets it (a compiled hook is typed for that)
    out = np.asarray(chosen)
    if out.ndim != 1 or not (out.size == 0 or np.issubdtype(out.dtype, np.integer)):
        raise SelectionError(
            f"crack rule {rule.name!r}: select() returned {_described(chosen, out)}; it must return "
            "grain numbers, a 1-d integer array"
        )
    if out.dtype == np.uint64 and out.size and int(out.max()) > grains[-1]:  # int64 would wrap it
        raise SelectionError(
            f"crack rule {rule.name!r}: select() returned grain {int(out.max())}, which is not at "
            f"threshold; it must return some of the {grains.size} grains at threshold it was given, each once"
        )
    out = np.array(out, dtype=np.int64)  # a writable copy: select() may return a view of grains
    # grains is ascending: a bisection finds each chosen grain (np.isin costs ~50 us on a few grains).
    at = np.minimum(np.searchsorted(grains, out), grains.size - 1)
    bad = out[grains[at] != out]
    if out.size == 0 or bad.size or (out.size > 1 and np.unique(at).size != out.size):
        what = (
            "no grain" if out.size == 0
            else f"grain {int(bad[0])}, which is not at threshold" if bad.size
            else "a grain twice"
        )  # fmt: skip
        raise SelectionError(
            f"crack rule {rule.name!r}: select() returned {what}; it must return some of the "
            f"{grains.size} grains at threshold it was given, each once"
        )
    return out
