"""The mutable state of a pile during a run, shared by every backend.

The stress is stored in *reduced units*: the true stress is
``scale * stress`` and the true piston force ``scale * f``. Loading changes
only ``scale`` (the field is linear in ``f``), so it needs no recomputation,
and every backend computes the same reduced field bit for bit.
"""

from __future__ import annotations

import attrs
import numpy as np
from numpy.typing import NDArray

from granular_crack.lattice.base import LatticeGraph

#: ``f`` is multiplied by this exact power of two when its largest entry falls
#: below :data:`RENORMALISE_BELOW`, so that repeated ``f -> alpha f`` cannot
#: underflow the whole piston; powers of two keep the arithmetic exact.
RENORMALISE_BY = 2.0**256
RENORMALISE_BELOW = 2.0**-256


@attrs.define(eq=False)
class PileState:
    """Arrays of one pile.

    Attributes:
        graph: the lattice.
        f: ``ndarray(float64, (L,))`` piston force per column, reduced units.
        share: ``ndarray(float64, (E,))`` share of its parent's load per edge.
        thresholds: ``ndarray(float64, (N,))`` crack thresholds (true units).
        cracked: ``ndarray(bool, (N,))``.
        crack_time: ``ndarray(int64, (N,))`` avalanche that cracked the grain, 0 if intact.
        stress: ``ndarray(float64, (N,))`` reduced stress ``w / scale``.
        scale: factor from reduced to true units, set by the loading protocol.
    """

    graph: LatticeGraph
    f: NDArray[np.float64]
    share: NDArray[np.float64]
    thresholds: NDArray[np.float64]
    cracked: NDArray[np.bool_]
    crack_time: NDArray[np.int64]
    stress: NDArray[np.float64]
    scale: float = 1.0

    def crack_map(self) -> NDArray[np.int64]:
        """``crack_time`` in the lattice's shape, or empty where the scene keeps no crack map."""
        return self.crack_time.reshape(self.graph.shape) if self.crack_time.size else self.crack_time
