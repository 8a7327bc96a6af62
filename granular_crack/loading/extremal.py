"""The paper's loading: quasi-static, extremal scaling of the piston force."""

from __future__ import annotations

from typing import TYPE_CHECKING

import attrs
import numpy as np

from granular_crack.hooks import extremal_load_hook
from granular_crack.loading.base import LoadingProtocol

if TYPE_CHECKING:
    from granular_crack.engine.state import PileState


@attrs.frozen
class ExtremalLoading(LoadingProtocol):
    """Scale every ``f_k`` by one factor so the most loaded intact grain is at threshold.

    "Most loaded" is the largest ``stress / threshold``; ties go to the
    lowest grain number. The scale lives in ``state.scale`` (the stress field
    is linear in ``f``), so loading costs no recomputation of the field.
    """

    name = "extremal"

    def load(self, state: PileState) -> int:
        """Scale the load until the most loaded intact grain is at threshold.

        Parameters
        ----------
        state : PileState
            The pile; ``state.scale`` is changed.

        Returns
        -------
        int
            That grain; ``-1`` when no intact grain carries load.
        """
        peak, trigger = state.most_loaded()
        if trigger < 0:
            return -1
        scale = 1.0 / peak
        if not np.isfinite(scale):
            return -1
        state.scale = float(scale)
        return trigger

    # The kernels run load() as this hook (a subclass with its own load() and no hook gets False).
    load_hook = extremal_load_hook
    compiled_load = True
    reads_block_max = False  # most_loaded() alone
