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
    return [RotatedSquareLattice]


@hookimpl
def register_transfer_rules() -> list[type[TransferRule]]:
    return [QModel]


@hookimpl
def register_q_distributions() -> list[type[QDistribution]]:
    return [UniformQ]


@hookimpl
def register_crack_rules() -> list[type[CrackRule]]:
    return [ThresholdCrackRule]


@hookimpl
def register_loading_protocols() -> list[type[LoadingProtocol]]:
    return [ExtremalLoading]


@hookimpl
def register_recorders() -> list[type[Recorder]]:
    return [SummaryRecorder, AvalancheRecorder, CrackMapRecorder]
