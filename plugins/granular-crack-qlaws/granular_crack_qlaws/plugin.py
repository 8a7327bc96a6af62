"""The entry point: registers the q laws through granular-crack's hook."""

from __future__ import annotations

from granular_crack import hookimpl
from granular_crack.transfer import QDistribution
from granular_crack_qlaws.laws import BetaQ, TriangularQ, TwoPointQ


@hookimpl
def register_q_distributions() -> list[type[QDistribution]]:
    """The plugin's q distributions.

    Returns
    -------
    list of type of QDistribution
        ``[BetaQ, TwoPointQ, TriangularQ]``.
    """
    return [BetaQ, TwoPointQ, TriangularQ]
