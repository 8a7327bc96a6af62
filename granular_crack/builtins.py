"""The built-in components, the paper's model among them, registered through the plugin hooks.

This module is a plugin like any other: the registry registers it first,
under the distribution ``granular-crack``, and resolves its components by
name exactly as it resolves a third-party plugin's.
"""

from __future__ import annotations

from granular_crack.crack import CrackRule, ThresholdCrackRule
from granular_crack.hookspecs import hookimpl
from granular_crack.lattice import Lattice, RotatedSquareLattice
from granular_crack.loading import ExtremalLoading, LoadingProtocol
from granular_crack.recorder import AvalancheRecorder, CrackMapRecorder, Recorder, SummaryRecorder
from granular_crack.transfer import QDistribution, QModel, TransferRule, UniformQ


@hookimpl
def register_lattices() -> list[type[Lattice]]:
    """The built-in lattice.

    Returns
    -------
    list of type of Lattice
        ``[RotatedSquareLattice]``.
    """
    return [RotatedSquareLattice]


@hookimpl
def register_transfer_rules() -> list[type[TransferRule]]:
    """The built-in transfer rule.

    Returns
    -------
    list of type of TransferRule
        ``[QModel]``.
    """
    return [QModel]


@hookimpl
def register_q_distributions() -> list[type[QDistribution]]:
    """The built-in q distribution.

    Returns
    -------
    list of type of QDistribution
        ``[UniformQ]``.
    """
    return [UniformQ]


@hookimpl
def register_crack_rules() -> list[type[CrackRule]]:
    """The built-in crack rule.

    Returns
    -------
    list of type of CrackRule
        ``[ThresholdCrackRule]``.
    """
    return [ThresholdCrackRule]


@hookimpl
def register_loading_protocols() -> list[type[LoadingProtocol]]:
    """The built-in loading protocol.

    Returns
    -------
    list of type of LoadingProtocol
        ``[ExtremalLoading]``.
    """
    return [ExtremalLoading]


@hookimpl
def register_recorders() -> list[type[Recorder]]:
    """The built-in recorders.

    Returns
    -------
    list of type of Recorder
        ``[SummaryRecorder, AvalancheRecorder, CrackMapRecorder]``.
    """
    return [SummaryRecorder, AvalancheRecorder, CrackMapRecorder]
