"""The loading-protocol interface: how the piston drives the pile between avalanches."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from granular_crack.errors import ComponentError
from granular_crack.parameters import Configurable

if TYPE_CHECKING:
    from granular_crack.engine.state import PileState


class LoadingProtocol(Configurable, ABC):
    """Base class of loading protocols. Override :meth:`load`.

    The compiled engine keeps the stress field and calls :meth:`load` once
    before every avalanche; what it writes into the state (``scale``,
    ``f``, ...) is noted and updated incrementally. A protocol the kernels
    run themselves declares ``compiled_load = True`` (the extremal loading);
    a class that defines its own ``load`` without declaring it next to it
    has ``compiled_load`` False (:meth:`__init_subclass__`). A scene builds
    the protocol as ``cls(**scene.loading_params)``.
    """

    name: ClassVar[str]
    interface: ClassVar[str] = "loading protocol"
    params_field: ClassVar[str] = "loading_params"

    @abstractmethod
    def load(self, state: PileState) -> int:
        """Drive the pile up to the start of the next avalanche.

        Changes ``state.scale`` (and, for protocols that do, ``state.f``).

        Parameters
        ----------
        state : PileState
            The pile.

        Returns
        -------
        int
            The grain that triggers the avalanche, or ``-1`` when no finite force can
            crack another grain (the run then stops, ``no_load``).
        """

    #: The compiled engine runs ``load`` as :attr:`load_hook`, not as Python.
    compiled_load: ClassVar[bool] = False
    #: ``load`` as a compiled hook (:mod:`granular_crack.hooks`): an ``@numba.njit`` function
    #: ``(scale, params, pile, log) -> (scale, trigger)`` the kernels call before each avalanche,
    #: with ``params = hook_parameters()``. Declaring one makes ``compiled_load`` True.
    load_hook: ClassVar[Any] = None
    #: Whether :attr:`load_hook` reads ``pile.block_max`` / ``pile.super_max`` itself. Then the
    #: kernel makes every block's max exact before each loading step. ``False`` (a hook that asks
    #: only :func:`~granular_crack.hooks.most_loaded`) lets the blocks that cannot hold the
    #: largest ratio keep an upper bound, which is cheaper where a rule has written thresholds.
    reads_block_max: ClassVar[bool] = True

    def hook_parameters(self) -> tuple[float, ...]:
        """The numbers :attr:`load_hook` reads as ``params``; default none.

        Returns
        -------
        tuple of float
            Passed to the hook as ``float64``.
        """
        return ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        own = vars(cls)
        if "load_hook" in own:
            if "compiled_load" not in own:
                cls.compiled_load = cls.load_hook is not None
            if "reads_block_max" not in own:  # a hook of its own: not the parent's declaration
                cls.reads_block_max = True
            if "load" not in own and cls.load_hook is not None:
                cls.load = _load_through_hook  # type: ignore[method-assign]
        elif "load" in own and "compiled_load" not in own:
            cls.compiled_load = False

    @property
    def compiled(self) -> bool:
        """True if the compiled kernels run this protocol themselves (``compiled_load``)."""
        return self.compiled_load


def checked_scale(protocol: LoadingProtocol, scale: Any) -> float:
    """The ``state.scale`` a ``load()`` left, as a float, or a ``ComponentError`` saying what is wrong.

    Every backend checks it the same way, after a ``load()`` that named a
    trigger, as the kernels check a compiled load hook's scale
    (:func:`granular_crack.hooks.bad_load`): a scale of 0 divided by zero in
    the compiled engine, and NaN, negative or infinite scales recorded
    meaningless forces on both backends.

    Parameters
    ----------
    protocol : LoadingProtocol
        The protocol whose ``load()`` set ``scale`` (named in the message).
    scale : object
        ``state.scale`` after ``load()``.

    Returns
    -------
    float
        The scale: a positive finite real number.

    Raises
    ------
    ComponentError
        Not a real number, or not positive and finite.
    """
    number = isinstance(scale, int | float | np.integer | np.floating)
    real = number and not isinstance(scale, bool | np.bool_)
    if not real or not (np.isfinite(scale) and scale > 0):
        raise ComponentError(
            f"loading protocol {protocol.name!r}: load() set state.scale = {scale!r}; with a trigger it "
            "must set a positive finite number (the force factor that brings the trigger to threshold)"
        )
    return float(scale)


def _load_through_hook(self: LoadingProtocol, state: PileState) -> int:
    """``load()`` of a protocol declaring only a :attr:`LoadingProtocol.load_hook`: the hook, from Python."""
    from granular_crack.hooks import run_load_hook

    return run_load_hook(self, state)


def checked_trigger(protocol: LoadingProtocol, trigger: Any, cracked: Any) -> int:
    """``load()``'s return value as a grain number, or a ``ComponentError`` saying what is wrong with it.

    Every backend checks it the same way, so that a protocol that returns a
    cracked grain fails on both (the compiled engine cannot start an
    avalanche there).

    Parameters
    ----------
    protocol : LoadingProtocol
        The protocol whose ``load()`` returned ``trigger`` (named in the message).
    trigger : object
        What ``load()`` returned.
    cracked : ndarray of bool, shape (N,)
        The pile's cracked grains.

    Returns
    -------
    int
        The trigger: an intact grain in ``0 .. N-1``, or -1 (no load).

    Raises
    ------
    ComponentError
        Not an integer in ``-1 .. N-1``, or a cracked grain.
    """
    n = len(cracked)
    if not isinstance(trigger, int | np.integer) or isinstance(trigger, bool) or not -1 <= int(trigger) < n:
        raise ComponentError(
            f"loading protocol {protocol.name!r}: load() returned {trigger!r}; it must return a "
            f"grain number in 0 .. {n - 1}, or -1"
        )
    if trigger >= 0 and cracked[int(trigger)]:
        raise ComponentError(
            f"loading protocol {protocol.name!r}: load() returned grain {int(trigger)}, which is "
            "cracked; the trigger must be an intact grain"
        )
    return int(trigger)
