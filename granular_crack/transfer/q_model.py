"""The scalar q-model (Liu et al. 1995; Coppersmith et al. 1996) with a q distribution.

A grain passes ``q w`` to its left-bottom and ``(1 - q) w`` to its right-bottom
child. The q distribution is its own small component so that plugins can
offer other laws without touching the rule.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, ClassVar

import attrs
import numpy as np

from granular_crack.parameters import Configurable, construct
from granular_crack.transfer.base import FloatArray, TransferRule
from granular_crack.validation import in_interval

if TYPE_CHECKING:
    from typing import Self

    from granular_crack.registry import Registry
    from granular_crack.scene import Scene


class QDistribution(Configurable, ABC):
    """Base class of q distributions on [0, 1]. Override :meth:`sample`.

    ``sample`` is called with large ``n`` (the engine draws in blocks of
    :data:`granular_crack.engine.stream.BLOCK`), so a vectorised NumPy
    implementation is as fast as a compiled one. A scene builds the law as
    ``cls(**scene.q_params)``; set ``scene_parameters = ("beta",)`` to take
    the scene's ``beta`` as well.
    """

    name: ClassVar[str]
    interface: ClassVar[str] = "q distribution"
    params_field: ClassVar[str] = "q_params"

    @abstractmethod
    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """Draw ``n`` values of q in [0, 1].

        Parameters
        ----------
        rng : numpy.random.Generator
            The generator to draw from.
        n : int
            How many.

        Returns
        -------
        ndarray of float64, shape (n,)
            The values.
        """


@attrs.frozen
class UniformQ(QDistribution):
    """q uniform on ``((1 - beta) / 2, (1 + beta) / 2)`` (the paper's law).

    Parameters
    ----------
    beta : float
        The disorder, in [0, 1]; ``beta = 0`` is the deterministic limit: every q is exactly 1/2.
    """

    name = "uniform"
    scene_parameters = ("beta",)

    beta: float = attrs.field(validator=in_interval("beta", 0.0, 1.0))

    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """Draw ``n`` values uniform on ``((1 - beta) / 2, (1 + beta) / 2)``.

        Parameters
        ----------
        rng : numpy.random.Generator
            The generator to draw from.
        n : int
            How many.

        Returns
        -------
        ndarray of float64, shape (n,)
            The values.
        """
        low = 0.5 * (1.0 - self.beta)
        return low + self.beta * rng.random(n)


@attrs.frozen
class QModel(TransferRule):
    """The scalar q-model: variates are the q values of ``distribution``.

    Parameters
    ----------
    distribution : QDistribution
        The law of q.
    """

    name = "q-model"

    distribution: QDistribution

    @classmethod
    def from_scene(cls, scene: Scene, registry: Registry) -> Self:
        """The q-model with the q distribution ``scene.q_distribution`` (and ``scene.q_params``).

        Parameters
        ----------
        scene : Scene
            The scene.
        registry : Registry
            Where the q distribution is looked up.

        Returns
        -------
        Self
            The q-model.
        """
        if "distribution" in scene.transfer_params:
            raise ValueError(
                f"transfer_params={dict(scene.transfer_params)!r} is not allowed: the q-model's "
                "distribution is chosen by the scene field q_distribution (parameters in q_params)"
            )
        value: object = scene.q_distribution
        if isinstance(value, QDistribution):  # a q law object given in Python
            from granular_crack.components import _check_object  # components imports this module

            _check_object("q_distribution", value, scene)  # no q_params, and the scene's beta
            law_object = value
        else:
            law_object = registry.get("q_distribution", scene.q_distribution).from_scene(scene, registry)
        return construct(cls, scene, {**scene.transfer_params, "distribution": law_object})

    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """Draw ``n`` q values of :attr:`distribution`.

        Parameters
        ----------
        rng : numpy.random.Generator
            The generator to draw from.
        n : int
            How many.

        Returns
        -------
        ndarray of float64, shape (n,)
            The values.
        """
        return self.distribution.sample(rng, n)
