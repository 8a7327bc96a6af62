"""Lattice geometries: the interface and the paper's rotated square lattice."""

from granular_crack.lattice.base import Lattice, LatticeGraph
from granular_crack.lattice.rotated_square import RotatedSquareLattice

__all__ = ["Lattice", "LatticeGraph", "RotatedSquareLattice"]
