"""The crack-rule interface: when a grain cracks and what changes when it does."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from granular_crack.lattice.base import LatticeGraph
from granular_crack.parameters import Configurable

if TYPE_CHECKING:
    from granular_crack.engine.state import PileState
    from granular_crack.engine.stream import VariateStream


class CrackRule(Configurable, ABC):
    """Base class of crack rules.

    Override :meth:`thresholds`, :meth:`at_threshold` and :meth:`crack`, in
    plain Python. The compiled engine keeps the stress field and calls
    :meth:`crack` once per sweep, on the grains that cracked in it; what
    ``crack`` writes into the state (``f``, shares, thresholds) is noted and
    updated incrementally.

    A rule declares, as class attributes, what the compiled engine runs for
    it without calling Python: ``compiled_at_threshold = True`` says that
    :meth:`at_threshold` is the paper's test ``scale * stress >= thresholds *
    (1 - self.tie_tol)`` on intact grains (the engine needs it: a rule with
    another test runs on the reference backend); ``compiled_crack = True``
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

        Parameters
        ----------
        state : PileState
            The pile.

        Returns
        -------
        ndarray of bool, shape (N,)
            The mask.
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
            The intact grains at threshold, ascending.
        stream : VariateStream
            The run's variates, for a rule that draws.

        Returns
        -------
        ndarray of int64
            The grains that crack, ascending.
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
            The grains that crack, ascending, already marked cracked.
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
        ``precision_limit``. A compiled rule is asked before every avalanche,
        a rule with a plain-Python ``crack()`` when the loading finds no load.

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
