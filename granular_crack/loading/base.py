"""The loading-protocol interface: how the piston drives the pile between avalanches."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

from granular_crack.parameters import Configurable

if TYPE_CHECKING:
    from granular_crack.engine.state import PileState


class LoadingProtocol(Configurable, ABC):
    """Base class of loading protocols. Override :meth:`load`.

    The compiled engine keeps the stress field and calls :meth:`load` once
    before every avalanche; what it writes into the state (``scale``,
    ``f``, ...) is noted and updated incrementally. A protocol the kernels
    run themselves declares ``compiled_load = True`` (the extremal loading);
    a class that defines its own ``load`` without declaring it next to it
    has ``compiled_load`` False (:meth:`__init_subclass__`). A scene builds
    the protocol as ``cls(**scene.loading_params)``.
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

    #: The kernels run :meth:`load` themselves (the extremal loading).
    compiled_load: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "load" in vars(cls) and "compiled_load" not in vars(cls):
            cls.compiled_load = False

    @property
    def compiled(self) -> bool:
        """True if the compiled kernels run this protocol themselves (``compiled_load``)."""
        return self.compiled_load
