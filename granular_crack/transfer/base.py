"""The stress-transfer interface: how a grain splits its load among its children.

A split of a grain with ``c`` children is ``c`` non-negative *shares* summing
to one. Splits are made from *variates* by stick-breaking, so a transfer rule
only has to say how its variates are distributed:

    rem = 1;  s_j = rem * v_j, rem -= s_j  (j < c - 1);  s_{c-1} = rem

For two children this is the paper's ``(q, 1 - q)`` with ``q = v_1``. The
engine draws variates in batches through :meth:`TransferRule.sample`, so a
rule written in plain NumPy is as fast as a compiled one.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from granular_crack.lattice.base import LatticeGraph
from granular_crack.parameters import Configurable

FloatArray = NDArray[np.float64]


def stick_breaking(variates: FloatArray, n_children: int) -> FloatArray:
    """Shares from ``c - 1`` variates in [0, 1] (the engine's one convention).

    Parameters
    ----------
    variates : ndarray of float64, shape (c - 1,)
        Variates in [0, 1].
    n_children : int
        ``c``, the grain's children.

    Returns
    -------
    ndarray of float64, shape (c,)
        Shares summing to 1.
    """
    shares = np.empty(n_children, dtype=np.float64)
    rem = 1.0
    for j in range(n_children - 1):
        shares[j] = rem * variates[j]
        rem = rem - shares[j]
    shares[n_children - 1] = rem
    return shares


class TransferRule(Configurable, ABC):
    """Base class of stress-transfer rules. Override :meth:`sample`.

    A scene builds the rule as ``cls(**scene.transfer_params)`` (set
    ``scene_parameters`` to take scene fields such as ``("beta",)``).
    """

    name: ClassVar[str]
    interface: ClassVar[str] = "transfer rule"
    params_field: ClassVar[str] = "transfer_params"

    @abstractmethod
    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """Draw ``n`` independent variates in [0, 1].

        Must consume ``rng`` deterministically (same state, same output).

        Parameters
        ----------
        rng : numpy.random.Generator
            The generator to draw from.
        n : int
            How many.

        Returns
        -------
        ndarray of float64, shape (n,)
            The variates.
        """

    def initial_shares(self, graph: LatticeGraph, rng: np.random.Generator) -> FloatArray:
        """Shares of every edge before any crack.

        Draws ``c - 1`` variates per grain with ``c`` children, grains in
        order, in one call to :meth:`sample`.

        Parameters
        ----------
        graph : LatticeGraph
            The lattice.
        rng : numpy.random.Generator
            The run's generator.

        Returns
        -------
        ndarray of float64, shape (E,)
            Share of its parent's load per edge.
        """
        n_children = graph.n_children()
        need = np.maximum(n_children - 1, 0)
        variates = self._checked(self.sample(rng, int(need.sum())), int(need.sum()))
        shares = np.empty(graph.n_edges, dtype=np.float64)
        if graph.n_edges and (n_children[n_children > 0] == 2).all():
            # The common case, vectorised; identical to stick_breaking for c == 2.
            shares[0::2] = variates
            shares[1::2] = 1.0 - variates
            return shares
        pos = 0
        for g in range(graph.n_grains):
            c = int(n_children[g])
            if c:
                a = int(graph.child_ptr[g])
                shares[a : a + c] = stick_breaking(variates[pos : pos + c - 1], c)
                pos += c - 1
        return shares

    def _checked(self, values: FloatArray, n: int) -> FloatArray:
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (n,):
            raise ValueError(
                f"transfer rule {self.name!r}: sample(rng, {n}) returned shape {values.shape}, "
                f"expected ({n},)"
            )
        if n and not (np.all(values >= 0.0) and np.all(values <= 1.0)):
            bad = values[~((values >= 0.0) & (values <= 1.0))][0]
            raise ValueError(
                f"transfer rule {self.name!r}: sample() returned {bad!r}; variates must lie in [0, 1]"
            )
        return values
