"""Resolve a scene's component names to component objects."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import attrs

from granular_crack.crack import CrackRule, ThresholdCrackRule
from granular_crack.lattice import Lattice, RotatedSquareLattice
from granular_crack.loading import ExtremalLoading, LoadingProtocol
from granular_crack.scene import Scene
from granular_crack.transfer import QModel, TransferRule, UniformQ


@attrs.frozen
class Components:
    """The four components of a run."""

    lattice: Lattice
    transfer: TransferRule
    crack: CrackRule
    loading: LoadingProtocol


Factory = Callable[[Scene], Any]

BUILTIN: dict[str, dict[str, Factory]] = {
    "lattice": {"rotated-square": lambda s: RotatedSquareLattice(width=s.width, height=s.height)},
    "q_distribution": {"uniform": lambda s: UniformQ(beta=s.beta)},
    "crack": {
        "threshold": lambda s: ThresholdCrackRule(
            alpha=s.alpha, threshold=s.threshold, tie_tol=s.tie_tol
        )
    },
    "loading": {"extremal": lambda s: ExtremalLoading()},
}


def _pick(kind: str, name: str, scene: Scene) -> Any:
    table = BUILTIN[kind]
    if name not in table:
        raise ValueError(
            f"{kind}={name!r} is not a known component: available are {', '.join(sorted(table))}"
        )
    return table[name](scene)


def build(scene: Scene) -> Components:
    """The components a scene names, with the scene's parameters."""
    if scene.transfer != "q-model":
        raise ValueError(f"transfer={scene.transfer!r} is not a known component: available are q-model")
    return Components(
        lattice=_pick("lattice", scene.lattice, scene),
        transfer=QModel(distribution=_pick("q_distribution", scene.q_distribution, scene)),
        crack=_pick("crack", scene.crack, scene),
        loading=_pick("loading", scene.loading, scene),
    )
