"""The q laws. Each draws its values from the ``rng`` it is given, vectorised over ``n``."""

from __future__ import annotations

import math
from typing import Any

import attrs
import numpy as np
from numpy.typing import NDArray

from granular_crack.transfer import QDistribution
from granular_crack.validation import in_interval


def _positive(_inst: Any, _attr: Any, value: Any) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value) and value > 0
    if not ok:
        raise ValueError(f"a={value!r} is not allowed: a must be a finite number > 0")


@attrs.frozen
class BetaQ(QDistribution):
    """q from the symmetric Beta(a, a) law on [0, 1].

    Mean 1/2 and variance ``1 / (4 (2a + 1))``; ``a = 1`` is the uniform law
    on (0, 1) (the scene's ``beta = 1``), ``a -> infinity`` the deterministic
    q = 1/2. Coppersmith et al., Phys. Rev. E 53, 4673 (1996) treat this
    family of q laws.

    Parameters
    ----------
    a : float, default 1.0
        Shape parameter, > 0 (``q_params={"a": 2.0}``).
    """

    name = "beta"

    a: float = attrs.field(default=1.0, validator=_positive)

    def sample(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """Draw ``n`` values of Beta(a, a).

        Parameters
        ----------
        rng : numpy.random.Generator
            The generator to draw from.
        n : int
            How many.

        Returns
        -------
        ndarray of float64, shape (n,)
            The values, in [0, 1].
        """
        return rng.beta(self.a, self.a, size=n)


@attrs.frozen
class TwoPointQ(QDistribution):
    """q is ``(1 - beta) / 2`` or ``(1 + beta) / 2`` with probability 1/2 each.

    The same mean and range as the paper's uniform law, the largest variance
    ``beta**2 / 4`` a law on that range can have. ``beta = 0`` is q = 1/2.

    Parameters
    ----------
    beta : float
        The scene's disorder, in [0, 1].
    """

    name = "two-point"
    scene_parameters = ("beta",)

    beta: float = attrs.field(validator=in_interval("beta", 0.0, 1.0))

    def sample(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """Draw ``n`` values, each of the two with probability 1/2.

        Parameters
        ----------
        rng : numpy.random.Generator
            The generator to draw from.
        n : int
            How many.

        Returns
        -------
        ndarray of float64, shape (n,)
            The values, in [0, 1].
        """
        low = 0.5 * (1.0 - self.beta)
        return np.where(rng.random(n) < 0.5, low, 1.0 - low)


@attrs.frozen
class TriangularQ(QDistribution):
    """q triangular on ``((1 - beta) / 2, (1 + beta) / 2)`` with its mode at 1/2.

    The sum of two independent uniform variates of half the width, so its
    variance is ``beta**2 / 24``, half that of the paper's uniform law.

    Parameters
    ----------
    beta : float
        The scene's disorder, in [0, 1].
    """

    name = "triangular"
    scene_parameters = ("beta",)

    beta: float = attrs.field(validator=in_interval("beta", 0.0, 1.0))

    def sample(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """Draw ``n`` triangular values.

        Parameters
        ----------
        rng : numpy.random.Generator
            The generator to draw from.
        n : int
            How many.

        Returns
        -------
        ndarray of float64, shape (n,)
            The values, in [0, 1].
        """
        u = rng.random((2, n))
        low = 0.5 * (1.0 - self.beta)
        # Clip: low + beta * (u0 + u1) / 2 can exceed the upper end by one ulp.
        return np.clip(low + 0.5 * self.beta * (u[0] + u[1]), 0.0, 1.0)
