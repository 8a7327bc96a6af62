"""The scalar q-model (Liu et al. 1995; Coppersmith et al. 1996) with a q distribution.

A grain passes ``q w`` to its left-bottom and ``(1 - q) w`` to its right-bottom
child. The q distribution is its own small component so that plugins can
offer other laws without touching the rule.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import attrs
import numpy as np

from granular_crack.transfer.base import FloatArray, TransferRule
from granular_crack.validation import in_interval


class QDistribution(ABC):
    """Base class of q distributions on [0, 1]. Override :meth:`sample`."""

    name: ClassVar[str]

    @abstractmethod
    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """Draw ``n`` values of q, ``ndarray(float64, (n,))`` in [0, 1]."""


@attrs.frozen
class UniformQ(QDistribution):
    """q uniform on ``((1 - beta) / 2, (1 + beta) / 2)`` (the paper's law).

    ``beta = 0`` is the deterministic limit: every q is exactly 1/2.
    """

    name = "uniform"

    beta: float = attrs.field(validator=in_interval("beta", 0.0, 1.0))

    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        low = 0.5 * (1.0 - self.beta)
        return low + self.beta * rng.random(n)


@attrs.frozen
class QModel(TransferRule):
    """The scalar q-model: variates are the q values of ``distribution``."""

    name = "q-model"

    distribution: QDistribution

    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        return self.distribution.sample(rng, n)
