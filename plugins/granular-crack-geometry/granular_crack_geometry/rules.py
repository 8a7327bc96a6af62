"""A crack rule with random thresholds and a uniform additive loading protocol."""

from __future__ import annotations

from typing import TYPE_CHECKING

import attrs
import numpy as np
from numpy.typing import NDArray

from granular_crack.crack import ThresholdCrackRule
from granular_crack.engine import graph_stress
from granular_crack.lattice import LatticeGraph
from granular_crack.loading import LoadingProtocol
from granular_crack.validation import in_interval

if TYPE_CHECKING:
    from granular_crack.engine import PileState


@attrs.frozen
class RandomThresholdCrackRule(ThresholdCrackRule):
    """The paper's threshold rule with a random threshold per grain.

    Thresholds are independent, uniform on ``threshold * (1 - spread, 1 + spread)``,
    drawn once per run from the run's generator. Only :meth:`thresholds`
    differs from the paper's rule, so the compiled kernels run it.

    Parameters
    ----------
    alpha, threshold, tie_tol : float
        As for :class:`~granular_crack.crack.ThresholdCrackRule` (the mean
        threshold is ``threshold``).
    spread : float, default 0.1
        Relative half-width of the threshold law, in [0, 1)
        (``crack_params={"spread": 0.2}``); 0 is the paper's rule.
    schedule : str, default "parallel"
        As for :class:`~granular_crack.crack.ThresholdCrackRule`.
    """

    name = "random-threshold"

    spread: float = attrs.field(default=0.1, validator=in_interval("spread", 0.0, 1.0, high_open=True))

    def thresholds(self, graph: LatticeGraph, rng: np.random.Generator) -> NDArray[np.float64]:
        """Thresholds uniform on ``threshold * (1 - spread, 1 + spread)``.

        Parameters
        ----------
        graph : LatticeGraph
            The lattice.
        rng : numpy.random.Generator
            The run's generator.

        Returns
        -------
        ndarray of float64, shape (N,)
            The thresholds.
        """
        u = rng.random(graph.n_grains)
        return self.threshold * (1.0 - self.spread + 2.0 * self.spread * u)


@attrs.frozen
class UniformAdditiveLoading(LoadingProtocol):
    """The piston adds the same force ``d`` to every column between avalanches.

    With ``step = 0`` (quasi-static), ``d`` is the smallest increment that
    brings an intact grain to its threshold (that grain triggers the
    avalanche). With ``step > 0`` the force rises in finite steps of
    ``step``: ``d`` is the smallest multiple of ``step`` that reaches a
    threshold, so grains may overshoot it. Unlike extremal loading, ``f``
    does not keep its shape: after ``f_k -> alpha f_k`` a column regains
    load additively. Plain Python: runs on the reference backend.

    Parameters
    ----------
    step : float, default 0.0
        Force step, >= 0 (``loading_params={"step": 0.0}``).
    """

    name = "uniform-additive"

    step: float = attrs.field(default=0.0, validator=in_interval("step", 0.0, 1e300))

    def load(self, state: PileState) -> int:
        """Add ``d`` to every column's force (see the class).

        Parameters
        ----------
        state : PileState
            The pile; ``state.f`` is changed.

        Returns
        -------
        int
            The trigger grain, or -1.
        """
        g = state.graph
        if not state.cracked.any():
            # Before the first avalanche the piston starts from zero force.
            state.f[:] = 0.0
            state.stress[:] = 0.0
        unit = graph_stress(g, np.ones(g.n_columns), state.share)  # stress per unit added force
        true_stress = state.scale * state.stress
        intact = ~state.cracked & (unit > 0.0)
        if not intact.any():
            return -1
        need = np.full(g.n_grains, np.inf)
        need[intact] = np.maximum(state.thresholds[intact] - true_stress[intact], 0.0) / unit[intact]
        trigger = int(np.argmin(need))
        d = float(need[trigger])
        if self.step > 0.0:
            d = float(np.ceil(d / self.step) * self.step) if d > 0 else 0.0
        if not np.isfinite(d):
            return -1
        # f and stress are in reduced units (true = scale * reduced).
        state.f += d / state.scale
        state.stress += (d / state.scale) * unit
        return trigger
