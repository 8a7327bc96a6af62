"""The loading-protocol interface: how the piston drives the pile between avalanches."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, ClassVar

if TYPE_CHECKING:
    from granular_crack.engine.state import PileState


class LoadingProtocol(ABC):
    """Base class of loading protocols. Override :meth:`load`."""

    name: ClassVar[str]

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
