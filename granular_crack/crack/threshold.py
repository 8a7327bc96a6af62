"""The paper's crack rule: a threshold, ``f -> alpha f``, and load rerouting."""

from __future__ import annotations

from typing import TYPE_CHECKING

import attrs
import numpy as np
from numpy.typing import NDArray

from granular_crack.crack.base import CrackRule
from granular_crack.lattice.base import LatticeGraph
from granular_crack.transfer.base import stick_breaking
from granular_crack.validation import in_interval, positive_finite

if TYPE_CHECKING:
    from granular_crack.engine.state import PileState
    from granular_crack.engine.stream import VariateStream


@attrs.frozen
class ThresholdCrackRule(CrackRule):
    """Slanina's rule (MODEL.md, "Cracking").

    An intact grain whose stress reaches ``threshold * (1 - tie_tol)`` cracks.
    Cracking grain ``g`` multiplies the piston force of its column by
    ``alpha`` (the ductility), then for each parent of ``g``, in the
    lattice's order, moves ``g``'s share to the parent's other intact
    children in proportion to their shares (equally if those are zero); a
    parent with no other intact child redraws its split. On the rotated
    square lattice this is: left-top gets ``q = 1`` if ``(i, k-1)`` is intact,
    right-top ``q = 0`` if ``(i, k+1)`` is intact, otherwise a new ``q``.

    Args:
        alpha: ductility, in [0, 1].
        threshold: ``w_thr``, finite and > 0 (stress units of the piston force).
        tie_tol: relative tolerance that makes grains within rounding of the
            threshold crack together, in [0, 1e-3].
    """

    name = "threshold"
    scene_parameters = ("alpha", "threshold", "tie_tol")

    alpha: float = attrs.field(validator=in_interval("alpha", 0.0, 1.0))
    threshold: float = attrs.field(default=1.0, validator=positive_finite("threshold"))
    tie_tol: float = attrs.field(default=1e-12, validator=in_interval("tie_tol", 0.0, 1e-3))

    def thresholds(self, graph: LatticeGraph, rng: np.random.Generator) -> NDArray[np.float64]:
        return np.full(graph.n_grains, float(self.threshold))

    def at_threshold(self, state: PileState) -> NDArray[np.bool_]:
        limit = state.thresholds * (1.0 - self.tie_tol)
        return ~state.cracked & (state.scale * state.stress >= limit)

    def crack(self, state: PileState, grains: NDArray[np.int64], stream: VariateStream) -> None:
        g_ = state.graph
        for g in grains.tolist():
            state.f[g_.column[g]] *= self.alpha
            for j in range(g_.parent_ptr[g], g_.parent_ptr[g + 1]):
                reroute(state, int(g_.parent_idx[j]), int(g_.parent_edge[j]), g, stream)

    def kernel_parameters(self) -> tuple[float, float] | None:
        """``(alpha, tie_tol)`` for the compiled kernel, which implements this very rule.

        None for a subclass that overrides :meth:`at_threshold` or
        :meth:`crack`: the kernel would not run the override, so such a rule
        runs on the reference backend (a subclass that only changes
        :meth:`thresholds` keeps the compiled path).
        """
        cls = type(self)
        if (
            cls.at_threshold is not ThresholdCrackRule.at_threshold
            or cls.crack is not ThresholdCrackRule.crack
        ):
            return None
        return (float(self.alpha), float(self.tie_tol))


def reroute(state: PileState, parent: int, edge: int, grain: int, stream: VariateStream) -> None:
    """Move ``grain``'s share of ``parent`` (edge ``edge``) to its other intact children.

    The last intact child takes ``1 - (sum of the other shares)`` so that a
    two-child split becomes exactly ``(1, 0)`` or ``(0, 1)``.
    """
    g_ = state.graph
    a, b = int(g_.child_ptr[parent]), int(g_.child_ptr[parent + 1])
    share = state.share
    others = [e for e in range(a, b) if g_.child_idx[e] != grain and not state.cracked[g_.child_idx[e]]]
    if not others:
        share[a:b] = stick_breaking(stream.take(b - a - 1), b - a)
        return
    moved = share[edge]
    total = sum(share[e] for e in others)
    share[edge] = 0.0
    for e in others[:-1]:
        share[e] += moved * share[e] / total if total > 0.0 else moved / len(others)
    last = others[-1]
    rest = 0.0
    for e in range(a, b):
        if e != last:
            rest += share[e]
    share[last] = 1.0 - rest
