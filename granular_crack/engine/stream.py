"""The variate stream: every random number drawn after set-up comes through here.

Variates are drawn from the transfer rule in blocks of a fixed size, so the
sequence a run consumes does not depend on when a backend asks for more:
the reference backend takes them one redraw at a time, the compiled one
hands the kernel a buffer and refills it between kernel calls, and both see
the same numbers in the same order.

Rules and protocols that need random numbers of their own take uniform
variates on [0, 1) from :meth:`VariateStream.uniform` (``crack()`` gets the
stream as its argument, ``load()`` reads it as ``state.stream``). They come
from a second generator, the run's generator jumped ahead (PCG64's
``jumped()``, made when the stream is), so that they are part of the run's
one random stream, do not shift the transfer variates, and are the same on
every backend and after a resumed checkpoint.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from granular_crack.transfer.base import TransferRule

BLOCK = 16384


class VariateStream:
    """A buffered stream of transfer-rule variates.

    Parameters
    ----------
    rule : TransferRule
        The rule whose ``sample`` draws the variates.
    rng : numpy.random.Generator
        The run's generator.
    block : int, optional
        Variates drawn at a time.

    Attributes
    ----------
    buffer : ndarray of float64, shape (B,)
        Drawn but possibly unconsumed variates.
    pos : int
        Index of the next unconsumed variate in ``buffer``.
    """

    def __init__(self, rule: TransferRule, rng: np.random.Generator, block: int = BLOCK) -> None:
        self.rule = rule
        self.rng = rng
        self.block = block
        self.buffer: NDArray[np.float64] = np.empty(0, dtype=np.float64)
        self.pos = 0
        #: The generator of :meth:`uniform`: the run's one jumped ahead, so its numbers never meet.
        self.uniform_rng = np.random.Generator(cast(Any, rng.bit_generator).jumped())

    def uniform(self, n: int | None = None) -> NDArray[np.float64] | float:
        """Uniform variates on [0, 1) for a rule or protocol.

        The sequence depends only on how many were taken before, not on how
        they were asked for (``uniform(3)`` then ``uniform(2)`` gives
        ``uniform(5)``), so every backend and a resumed run see the same numbers.

        Parameters
        ----------
        n : int or None, optional
            How many; None for one float.

        Returns
        -------
        ndarray of float64, shape (n,), or float
            The variates.
        """
        return self.uniform_rng.random(n)

    def ensure(self, n: int) -> None:
        """Make at least ``n`` unconsumed variates available from ``pos``.

        Parameters
        ----------
        n : int
            How many.
        """
        missing = n - (len(self.buffer) - self.pos)
        if missing <= 0:
            return
        blocks = -(-missing // self.block)
        fresh = [
            self.rule._checked(self.rule.sample(self.rng, self.block), self.block) for _ in range(blocks)
        ]
        self.buffer = np.concatenate([self.buffer[self.pos :], *fresh])
        self.pos = 0

    def take(self, n: int) -> NDArray[np.float64]:
        """Consume the next ``n`` variates.

        Parameters
        ----------
        n : int
            How many.

        Returns
        -------
        ndarray of float64, shape (n,)
            The variates.
        """
        self.ensure(n)
        out = self.buffer[self.pos : self.pos + n]
        self.pos += n
        return out
