"""Lattice geometries: the interface and the paper's rotated square lattice."""

from granular_crack.lattice.base import Lattice, LatticeGraph
from granular_crack.lattice.rotated_square import RotatedSquareLattice
from granular_crack.lattice.rows import ROTATED_SQUARE, RowStencil

__all__ = ["ROTATED_SQUARE", "Lattice", "LatticeGraph", "RotatedSquareLattice", "RowStencil"]
