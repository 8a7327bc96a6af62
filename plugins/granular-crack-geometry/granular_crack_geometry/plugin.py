"""The entry point: registers the components through granular-crack's hooks."""

from __future__ import annotations

from granular_crack import hookimpl
from granular_crack.crack import CrackRule
from granular_crack.lattice import Lattice
from granular_crack.loading import LoadingProtocol
from granular_crack_geometry.lattices import DagLattice, HardWallLattice, ThreeChildLattice
from granular_crack_geometry.rules import RandomThresholdCrackRule, UniformAdditiveLoading


@hookimpl
def register_lattices() -> list[type[Lattice]]:
    """The plugin's lattices.

    Returns
    -------
    list of type of Lattice
        ``[HardWallLattice, ThreeChildLattice, DagLattice]``.
    """
    return [HardWallLattice, ThreeChildLattice, DagLattice]


@hookimpl
def register_crack_rules() -> list[type[CrackRule]]:
    """The plugin's crack rule.

    Returns
    -------
    list of type of CrackRule
        ``[RandomThresholdCrackRule]``.
    """
    return [RandomThresholdCrackRule]


@hookimpl
def register_loading_protocols() -> list[type[LoadingProtocol]]:
    """The plugin's loading protocol.

    Returns
    -------
    list of type of LoadingProtocol
        ``[UniformAdditiveLoading]``.
    """
    return [UniformAdditiveLoading]
