"""Resolve a scene's component names to component objects through the plugin registry."""

from __future__ import annotations

import re
from typing import Any

import attrs

from granular_crack.crack import CrackRule
from granular_crack.lattice import Lattice
from granular_crack.loading import LoadingProtocol
from granular_crack.registry import INTERFACES, Registry, get_registry
from granular_crack.scene import Scene
from granular_crack.transfer import TransferRule
from granular_crack.transfer.q_model import QDistribution

__all__ = ["Components", "build"]


@attrs.frozen
class Components:
    """The four components of a run.

    Attributes
    ----------
    lattice : Lattice
        The geometry.
    transfer : TransferRule
        The stress-transfer rule.
    crack : CrackRule
        The crack rule.
    loading : LoadingProtocol
        The loading protocol.
    """

    lattice: Lattice
    transfer: TransferRule
    crack: CrackRule
    loading: LoadingProtocol


def _check_object(key: str, component: Any, scene: Scene) -> None:
    """Refuse scene values that a component object would silently override.

    The object keeps its own parameters: parameters for it in the scene would
    be ignored, and a scene field it also takes (``alpha`` for the paper's
    crack rule, ``width`` and ``height`` for its lattice) would be recorded
    with the run while the object's value ran.
    """
    field = getattr(type(component), "params_field", "")
    params = getattr(scene, field, None) if field else None
    if params:
        raise ValueError(
            f"{field}={dict(params)!r} is not allowed with {key}={component!r}: a component object keeps "
            f"its own parameters (set them on the object), so {field} must be empty"
        )
    for name in getattr(type(component), "scene_parameters", ()):
        if not hasattr(component, name) or not hasattr(scene, name):
            continue
        ours, theirs = getattr(component, name), getattr(scene, name)
        if ours != theirs:
            raise ValueError(
                f"{name}={theirs!r} is not allowed with {key}={component!r}, whose {name} is {ours!r}: "
                f"the object's {name} runs and the scene's is recorded, so they must agree"
            )
    law = getattr(component, "distribution", None)
    if key == "transfer" and isinstance(law, QDistribution):
        # A q-model object carries its q law: the scene's q_distribution and q_params, recorded
        # with the run, must say the same (else the recorded law is not the one that ran).
        named = scene.q_distribution
        if named != law and named != getattr(type(law), "name", None):
            raise ValueError(
                f"q_distribution={named!r} is not allowed with transfer={component!r}, whose q law is "
                f"{law!r}: the object's law runs and the scene's is recorded, so give q_distribution="
                f"{getattr(type(law), 'name', law)!r} (or the same object)"
            )
        _check_object("q_distribution", law, scene)


def _make(registry: Registry, key: str, scene: Scene) -> Any:
    value = getattr(scene, key)
    base = INTERFACES[key].base_class()
    if not isinstance(value, str):
        # A component object given in Python (Scene(crack=MyRule(alpha=0.9))): used as it is.
        if isinstance(value, base):
            _check_object(key, value, scene)
            return value
        raise TypeError(
            f"{key}={value!r} is not allowed: {key} must be a registered name or a {INTERFACES[key].base} "
            "object"
        )
    cls = registry.get(key, value)
    try:
        component = cls.from_scene(scene, registry)
    except ValueError as err:
        # The scene field the error is about, for a scene file's error to find its line
        # (scenefile.locate): the field the message starts with, else the component's parameters.
        if getattr(err, "scene_field", None) is None:
            lead = re.split(r"[=:.\[\s]", str(err), maxsplit=1)[0]
            known = {f.name for f in attrs.fields(Scene)}
            err.scene_field = lead if lead in known else (getattr(cls, "params_field", "") or key)  # type: ignore[attr-defined]
        raise
    if not isinstance(component, base):
        raise TypeError(
            f"{key}={getattr(scene, key)!r}: {cls.__qualname__}.from_scene returned {component!r}, "
            f"not a {INTERFACES[key].base}"
        )
    return component


def build(scene: Scene, registry: Registry | None = None) -> Components:
    """The components a scene names, with the scene's parameters.

    Parameters
    ----------
    scene : Scene
        Names the components (``scene.lattice``, ...) and their parameters.
    registry : Registry or None, default None
        Where names are looked up; None: the process-wide
        :func:`~granular_crack.registry.get_registry`.

    Returns
    -------
    Components
        The components, built.
    """
    registry = get_registry() if registry is None else registry
    for name in scene.record:  # a misspelt recorder must not be ignored until the file lacks it
        try:
            registry.get("recorder", name)
        except ValueError as err:
            raise ValueError(f"record: {err}") from None
    return Components(
        lattice=_make(registry, "lattice", scene),
        transfer=_make(registry, "transfer", scene),
        crack=_make(registry, "crack", scene),
        loading=_make(registry, "loading", scene),
    )
