"""The loading-protocol interface: how the piston drives the pile between avalanches."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, ClassVar

from granular_crack.parameters import Configurable

if TYPE_CHECKING:
    from granular_crack.engine.state import PileState


class LoadingProtocol(Configurable, ABC):
    """Base class of loading protocols. Override :meth:`load`.

    A protocol written in Python runs on the reference backend (the default
    engine falls back to it with a warning); only protocols the compiled
    kernels implement report ``compiled = True``. A scene builds the
    protocol as ``cls(**scene.loading_params)``.
    """

    name: ClassVar[str]
    interface: ClassVar[str] = "loading protocol"
    params_field: ClassVar[str] = "loading_params"

    @abstractmethod
    def load(self, state: PileState) -> int:
        """Drive the pile up to the start of the next avalanche.

        Changes ``state.scale`` (and, for protocols that do, ``state.f``) and
        returns the grain that triggers the avalanche, or ``-1`` when no
        finite force can crack another grain (the run then stops, ``no_load``).
        """

    @property
    def compiled(self) -> bool:
        """True if the compiled kernels implement this protocol."""
        return False
