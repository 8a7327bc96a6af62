# mypy: disable-error-code="empty-body"
"""The plugin hook specifications: how components are registered.

Every component the engine can run, the paper's own included, is registered
through these hooks (Datasette style: each hook returns a list of classes,
each class carrying a unique ``name``). A plugin is a module or object with
functions named like the hooks below and decorated with
:data:`granular_crack.hookimpl`; a distribution makes it known through an
entry point in the group ``granular_crack``::

    [project.entry-points.granular_crack]
    my_laws = "my_laws.plugin"

A hook implementation whose name matches no specification here is an error
(``pluggy.PluginValidationError``) when the registry is built, so a
misspelt hook fails loudly instead of silently registering nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from granular_crack.crack.base import CrackRule
    from granular_crack.lattice.base import Lattice
    from granular_crack.loading.base import LoadingProtocol
    from granular_crack.recorder import Recorder
    from granular_crack.transfer.base import TransferRule
    from granular_crack.transfer.q_model import QDistribution

__all__ = [
    "hookimpl",
    "hookspec",
    "register_crack_rules",
    "register_lattices",
    "register_loading_protocols",
    "register_q_distributions",
    "register_recorders",
    "register_transfer_rules",
]

PROJECT = "granular_crack"
#: The entry-point group plugins are found in.
ENTRY_POINT_GROUP = "granular_crack"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def register_lattices() -> list[type[Lattice]]:
    """Lattice geometries: subclasses of :class:`granular_crack.lattice.Lattice`.

    Selected by ``Scene(lattice=name, lattice_params={...})``.

    Returns
    -------
    list of type of Lattice
        The classes a plugin registers, each with a unique ``name``.
    """


@hookspec
def register_transfer_rules() -> list[type[TransferRule]]:
    """Stress-transfer rules: subclasses of :class:`granular_crack.transfer.TransferRule`.

    Selected by ``Scene(transfer=name, transfer_params={...})``.

    Returns
    -------
    list of type of TransferRule
        The classes a plugin registers, each with a unique ``name``.
    """


@hookspec
def register_q_distributions() -> list[type[QDistribution]]:
    """Q distributions of the q-model: subclasses of :class:`granular_crack.transfer.QDistribution`.

    Selected by ``Scene(q_distribution=name, q_params={...})``.

    Returns
    -------
    list of type of QDistribution
        The classes a plugin registers, each with a unique ``name``.
    """


@hookspec
def register_crack_rules() -> list[type[CrackRule]]:
    """Crack rules: subclasses of :class:`granular_crack.crack.CrackRule`.

    Selected by ``Scene(crack=name, crack_params={...})``.

    Returns
    -------
    list of type of CrackRule
        The classes a plugin registers, each with a unique ``name``.
    """


@hookspec
def register_loading_protocols() -> list[type[LoadingProtocol]]:
    """Loading protocols: subclasses of :class:`granular_crack.loading.LoadingProtocol`.

    Selected by ``Scene(loading=name, loading_params={...})``.

    Returns
    -------
    list of type of LoadingProtocol
        The classes a plugin registers, each with a unique ``name``.
    """


@hookspec
def register_recorders() -> list[type[Recorder]]:
    """Recorders: subclasses of :class:`granular_crack.recorder.Recorder`.

    A recorder turns a finished :class:`~granular_crack.Result` into named
    observables; resolve one with ``get_registry().get("recorder", name)``.

    Returns
    -------
    list of type of Recorder
        The classes a plugin registers, each with a unique ``name``.
    """
