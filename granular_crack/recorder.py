"""Recorders: named observables computed from a finished run.

A recorder is the fifth extension point: it turns a
:class:`~granular_crack.Result` into a mapping of names to arrays or
numbers (what an output file or an analysis keeps). Built-ins: ``summary``,
``avalanches`` and ``crack-map``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, ClassVar

import attrs

from granular_crack import columns
from granular_crack.parameters import Configurable

if TYPE_CHECKING:
    from granular_crack.registry import Registry
    from granular_crack.result import Result
    from granular_crack.scene import Scene

__all__ = ["AvalancheRecorder", "CrackMapRecorder", "Recorder", "SummaryRecorder", "build_recorders"]


class Recorder(Configurable, ABC):
    """Base class of recorders. Override :meth:`record` and give the class a unique ``name``."""

    name: ClassVar[str]
    interface: ClassVar[str] = "recorder"

    @abstractmethod
    def record(self, result: Result) -> dict[str, Any]:
        """Observables of ``result``.

        Parameters
        ----------
        result : Result
            A finished run.

        Returns
        -------
        dict of str to Any
            Names to ``numpy`` arrays or scalars.
        """


@attrs.frozen
class SummaryRecorder(Recorder):
    """The headline numbers of :meth:`Result.summary`."""

    name = "summary"

    def record(self, result: Result) -> dict[str, Any]:
        """:meth:`Result.summary` of ``result``.

        Parameters
        ----------
        result : Result
            A finished run.

        Returns
        -------
        dict of str to Any
            The summary's scalars by name.
        """
        return dict(result.summary())


@attrs.frozen
class AvalancheRecorder(Recorder):
    """The per-avalanche columns (:data:`granular_crack.columns.AVALANCHE_COLUMNS`), by name."""

    name = "avalanches"

    def record(self, result: Result) -> dict[str, Any]:
        """The columns of ``result``.

        Parameters
        ----------
        result : Result
            A finished run.

        Returns
        -------
        dict of str to Any
            Column name -> ``ndarray, shape (T,)``.
        """
        return columns.of(result)


@attrs.frozen
class CrackMapRecorder(Recorder):
    """The crack map: the avalanche that cracked each grain (0 if intact), lattice shape."""

    name = "crack-map"

    def record(self, result: Result) -> dict[str, Any]:
        """The crack map of ``result``.

        Parameters
        ----------
        result : Result
            A finished run.

        Returns
        -------
        dict of str to Any
            ``{"crack_time": result.crack_time}``.
        """
        return {"crack_time": result.crack_time}


def build_recorders(
    names: Iterable[str], scene: Scene, registry: Registry | None = None
) -> dict[str, Recorder]:
    """The recorders named (``scene.record`` and any others), built for ``scene``.

    Parameters
    ----------
    names : iterable of str
        Registered recorder names.
    scene : Scene
        The scene they record.
    registry : Registry or None, optional
        Where to look the names up; default the process-wide one.

    Returns
    -------
    dict of str to Recorder
        Name -> recorder.

    Raises
    ------
    UnknownComponentError
        An unknown name (the message lists the available recorders), before anything runs.
    """
    from granular_crack.registry import get_registry

    registry = get_registry() if registry is None else registry
    wanted = dict.fromkeys([*scene.record, *names])
    return {name: registry.get("recorder", name).from_scene(scene, registry) for name in wanted}
