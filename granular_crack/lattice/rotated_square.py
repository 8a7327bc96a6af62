"""The paper's lattice: a square lattice rotated by 45 degrees, periodic sides.

Rows ``i = 0 .. H-1`` from the top, ``k = 0 .. L-1`` across, periodic in
``k``; rows alternate a half-grain offset ("brick" indexing, see docs/model.md, "Geometry"):

- ``i`` even: children ``(i+1, k-1)`` (left-bottom) and ``(i+1, k)`` (right-bottom)
- ``i`` odd:  children ``(i+1, k)`` (left-bottom) and ``(i+1, k+1)`` (right-bottom)

This parity is that of the row; the paper's Eq. (1) prints it as the parity
of ``k``, which would split the pile into isolated ladders.
"""

from __future__ import annotations

import attrs

from granular_crack.lattice.base import Lattice, LatticeGraph
from granular_crack.lattice.rows import ROTATED_SQUARE
from granular_crack.validation import at_least


@attrs.frozen
class RotatedSquareLattice(Lattice):
    """``H x L`` rotated square lattice with cylindrical (periodic) sides.

    Grain ``(i, k)`` is number ``i * L + k``. Its edge ``2g`` goes to the
    left-bottom child (share ``q``), edge ``2g + 1`` to the right-bottom one
    (share ``1 - q``). Its parents are listed left-top first.

    Parameters
    ----------
    width : int
        Grains per row ``L`` (>= 3, so that a grain's left and right
        neighbours in its row are different grains).
    height : int
        Rows ``H`` (>= 1).
    """

    name = "rotated-square"

    width: int = attrs.field(validator=at_least("width", 3))
    height: int = attrs.field(validator=at_least("height", 1))

    def graph(self) -> LatticeGraph:
        """The ``height x width`` rows of the stencil :data:`~granular_crack.lattice.rows.ROTATED_SQUARE`.

        Returns
        -------
        LatticeGraph
            The lattice.
        """
        # Declared as a stencil: the compiled engine runs its square rows on this declaration.
        return LatticeGraph.from_rows(self.height, self.width, ROTATED_SQUARE)
