"""Other geometries and rules for granular-crack."""

from granular_crack_geometry.lattices import DagLattice, HardWallLattice, ThreeChildLattice
from granular_crack_geometry.rules import RandomThresholdCrackRule, UniformAdditiveLoading

__all__ = [
    "DagLattice",
    "HardWallLattice",
    "RandomThresholdCrackRule",
    "ThreeChildLattice",
    "UniformAdditiveLoading",
]
__version__ = "0.1.0"
