"""Small tools shared by the tests: hand-made piles and streams with known variates."""

from __future__ import annotations

import numpy as np

from granular_crack.engine.state import PileState
from granular_crack.engine.stream import VariateStream
from granular_crack.lattice import RotatedSquareLattice
from granular_crack.transfer import TransferRule


class CountingRule(TransferRule):
    """Variates 0.01, 0.02, 0.03, ... in order: a draw is recognisable by its value."""

    name = "counting"

    def __init__(self) -> None:
        self.drawn = 0

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        out = (np.arange(self.drawn, self.drawn + n) % 99 + 1) / 100.0
        self.drawn += n
        return out


def counting_stream(block: int = 4) -> VariateStream:
    return VariateStream(CountingRule(), np.random.default_rng(0), block=block)


def pile(width: int, height: int, q: np.ndarray, f: np.ndarray | None = None) -> PileState:
    """A pile with the given q per grain ``(H, W)`` (left-bottom share) and unit thresholds."""
    graph = RotatedSquareLattice(width=width, height=height).graph()
    n = graph.n_grains
    q = np.asarray(q, dtype=np.float64).reshape(-1)[: n - (width if height > 0 else 0)]
    share = np.empty(graph.n_edges)
    share[0::2] = q[: graph.n_edges // 2]
    share[1::2] = 1.0 - q[: graph.n_edges // 2]
    return PileState(
        graph=graph,
        f=np.ones(width) if f is None else np.asarray(f, dtype=np.float64).copy(),
        share=share,
        thresholds=np.ones(n),
        cracked=np.zeros(n, dtype=bool),
        crack_time=np.zeros(n, dtype=np.int64),
        stress=np.zeros(n),
    )


def q_of(state: PileState, i: int, k: int) -> float:
    """The left-bottom share of grain ``(i, k)``."""
    g = i * state.graph.shape[1] + k
    return float(state.share[state.graph.child_ptr[g]])
