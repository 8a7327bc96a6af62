"""The crack-rule interface: when a grain cracks and what changes when it does."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from numpy.typing import NDArray

from granular_crack.lattice.base import LatticeGraph
from granular_crack.parameters import Configurable

if TYPE_CHECKING:
    from granular_crack.engine.state import PileState
    from granular_crack.engine.stream import VariateStream


class CrackRule(Configurable, ABC):
    """Base class of crack rules.

    Override :meth:`thresholds`, :meth:`at_threshold` and :meth:`crack`. These
    are the plain-Python path used by the ``reference`` backend; a rule that
    also fits the compiled threshold kernel says so by returning its
    parameters from :meth:`kernel_parameters`. The smallest useful change is
    often a subclass of :class:`~granular_crack.crack.ThresholdCrackRule`
    overriding only :meth:`thresholds` (per-grain thresholds): it keeps the
    compiled path. A rule without one runs on the reference backend (the
    default engine falls back to it with a warning).

    A scene builds the rule as ``cls(**scene.crack_params)`` plus the scene
    fields named in ``scene_parameters``.
    """

    name: ClassVar[str]
    interface: ClassVar[str] = "crack rule"
    params_field: ClassVar[str] = "crack_params"

    @abstractmethod
    def thresholds(self, graph: LatticeGraph, rng: np.random.Generator) -> NDArray[np.float64]:
        """Crack threshold of every grain, ``ndarray(float64, (N,))``, finite and > 0."""

    @abstractmethod
    def at_threshold(self, state: PileState) -> NDArray[np.bool_]:
        """Mask ``(N,)`` of the intact grains that crack in the next sweep."""

    def select(self, state: PileState, grains: NDArray[np.int64], stream: VariateStream) -> NDArray[np.int64]:
        """The grains of ``grains`` (ascending, the intact ones at threshold) that crack now.

        The update order (docs/model.md, "Update order"). Default: all of them,
        in one sweep; the others stay intact and are tested again after the sweep.
        """
        return grains

    @abstractmethod
    def crack(self, state: PileState, grains: NDArray[np.int64], stream: VariateStream) -> None:
        """Apply the consequences of cracking ``grains`` (ascending, already marked cracked)."""

    def kernel_parameters(self) -> tuple[float, float] | None:
        """``(alpha, tie_tol)`` if the compiled threshold kernel implements this rule, else None."""
        return None
