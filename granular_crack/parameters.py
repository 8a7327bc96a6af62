"""Component parameters: the immutable mappings a scene carries, and how a component is built from them.

A scene names each component by a string and gives it parameters in a
mapping (``Scene.q_params``, ``Scene.lattice_params``, ...). The mapping is a
:class:`Params`: a ``dict`` that cannot be changed and can be hashed, with
string keys and scalar values (``str``, ``int``, ``float``, ``bool`` or
``None``), so a scene stays hashable and can be written as TOML or JSON.

A component turns a scene into an instance with :meth:`Configurable.from_scene`.
The default takes the scene fields listed in ``scene_parameters`` (for
example ``("beta",)``) plus the component's own parameters, checks that
every parameter is one the component's constructor accepts, and lets the
constructor's validators check the values.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar, NoReturn

import attrs
import numpy as np

if TYPE_CHECKING:
    from typing import Self

    from granular_crack.registry import Registry
    from granular_crack.scene import Scene

__all__ = [
    "Configurable",
    "Params",
    "Scalar",
    "accepted_parameters",
    "construct",
    "params_validator",
    "to_params",
]

Scalar = str | int | float | bool | None
_SCALARS = (str, int, float, bool, type(None))


class Params(dict[str, Scalar]):
    """An immutable, hashable ``dict`` of component parameters (string keys, scalar values).

    It is a ``dict`` so that ``json.dumps``, TOML writers and ``attrs.asdict``
    treat it as one; every method that would change it raises ``TypeError``.
    """

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(frozenset(self.items()))

    def _immutable(self, *_args: Any, **_kwargs: Any) -> NoReturn:
        raise TypeError("component parameters are immutable: derive a changed scene with attrs.evolve")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _immutable  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"{dict(self)!r}"

    def __reduce__(self) -> tuple[Any, ...]:
        return (Params, (dict(self),))


def to_params(value: Mapping[str, Any] | None) -> Params:
    """Convert ``None`` or a mapping to :class:`Params` (the scene's converter).

    Parameters
    ----------
    value : Mapping of str to Any, or None
        A component's parameters; ``None`` for none.

    Returns
    -------
    Params
        The same items, immutable (empty for ``None``).
    """
    if value is None:
        return Params()
    if isinstance(value, Params):
        return value
    if not isinstance(value, Mapping):
        # Left to the validator, which names the field.
        return value  # type: ignore[return-value]
    # NumPy scalars (a value taken from an array) as the Python numbers they hold: the scene's
    # own fields take them so, and a scene file writes Python numbers.
    return Params({k: v.item() if isinstance(v, np.generic) else v for k, v in value.items()})


def params_validator(name: str) -> Any:
    """An attrs validator: string keys and scalar values.

    Parameters
    ----------
    name : str
        The scene field's name, for the error message.

    Returns
    -------
    Any
        The validator; it raises ``ValueError`` for a value that is not a mapping of
        strings to str, int, float, bool or None.
    """

    def check(_inst: Any, _attr: Any, value: Any) -> None:
        if not isinstance(value, Mapping):
            raise ValueError(
                f"{name}={value!r} is not allowed: {name} must be a mapping of parameter names to "
                "str, int, float, bool or None"
            )
        for key, item in value.items():
            if not isinstance(key, str):
                raise ValueError(f"{name}={dict(value)!r} is not allowed: key {key!r} is not a string")
            if not isinstance(item, _SCALARS):
                raise ValueError(
                    f"{name}={dict(value)!r} is not allowed: {name}[{key!r}]={item!r} must be "
                    "str, int, float, bool or None"
                )

    return check


def accepted_parameters(cls: type) -> tuple[str, ...]:
    """Names a component class's constructor accepts (attrs fields, else its signature).

    ``cls`` is a component class (numpydoc takes a first parameter named ``cls`` for a
    classmethod's, so it is not listed under Parameters).

    Returns
    -------
    tuple of str
        The parameter names, in the constructor's order.
    """
    if attrs.has(cls):
        return tuple(a.alias or a.name for a in attrs.fields(cls) if a.init)
    sig = inspect.signature(cls)
    return tuple(
        p.name for p in sig.parameters.values() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    )


class Configurable:
    """Mixin of every component base class: a registry name and construction from a scene.

    Attributes
    ----------
    name : str
        The unique name a scene uses for this component (a class attribute, as are the others).
    interface : str
        The interface's name in messages ("lattice", "q distribution", ...).
    params_field : str
        The scene field holding this interface's parameters.
    scene_parameters : tuple of str
        Scene fields passed to the constructor (for example
        ``("width", "height")`` for a lattice, ``("beta",)`` for a q law).
    """

    name: ClassVar[str]
    interface: ClassVar[str] = "component"
    params_field: ClassVar[str] = ""
    scene_parameters: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def from_scene(cls, scene: Scene, registry: Registry) -> Self:
        """Build the component for ``scene``.

        The default passes ``scene_parameters`` and the scene's
        ``params_field`` mapping to the constructor. Override it for full
        control (the q-model does, to resolve its q distribution through
        ``registry``).

        Parameters
        ----------
        scene : Scene
            The scene the component is built for.
        registry : Registry
            The registry, for components that name other components.

        Returns
        -------
        Self
            The component.
        """
        params = getattr(scene, cls.params_field) if cls.params_field else Params()
        return construct(cls, scene, params)

    def _repr_html_(self) -> str:
        """The component's interface, name and parameters (notebooks)."""
        from granular_crack._repr import block, table

        cls: Any = type(self)
        values = [(a.name, getattr(self, a.name)) for a in attrs.fields(cls)] if attrs.has(cls) else []
        title = f"{self.interface} {getattr(self, 'name', type(self).__name__)!r} ({type(self).__name__})"
        return block(title, table(values))


def construct(cls: type[Any], scene: Scene, params: Mapping[str, Any]) -> Any:
    """``cls(**scene_parameters, **params)``, with errors that name the component and parameter.

    ``cls`` is a component class, a :class:`Configurable` (numpydoc takes a first
    parameter named ``cls`` for a classmethod's, so it is not listed under Parameters).

    Parameters
    ----------
    scene : Scene
        The scene its ``scene_parameters`` are read from.
    params : Mapping of str to Any
        Its own parameters (the scene's ``params_field`` mapping).

    Returns
    -------
    Any
        The component.

    Raises
    ------
    ValueError
        ``params`` names a scene parameter or one the component does not take, or
        the component rejects a value (the message names the scene field).
    """
    field = cls.params_field or "params"
    label = f"{cls.interface} {getattr(cls, 'name', cls.__name__)!r}"
    accepted = accepted_parameters(cls)
    scene_params = tuple(cls.scene_parameters)
    own = [p for p in accepted if p not in scene_params]
    for key in params:
        if key in scene_params:
            raise ValueError(
                f"{field}={dict(params)!r} is not allowed: {key!r} of {label} is set by the scene "
                f"field {key}, not by {field}"
            )
        if key not in accepted:
            allowed = ", ".join(own) if own else "none"
            raise ValueError(
                f"{field}={dict(params)!r} is not allowed: {label} has no parameter {key!r}; "
                f"its parameters are: {allowed}"
            )
    kwargs = {p: getattr(scene, p) for p in scene_params}
    kwargs.update(params)
    try:
        return cls(**kwargs)
    except ValueError as err:
        # Name the scene field the parameters came from, so that a scene file's error finds its line.
        where = f"{cls.params_field}: {label}" if cls.params_field else label
        raise ValueError(f"{where}: {err}") from None
    except TypeError as err:
        raise ValueError(f"{label} cannot be built from {field}={dict(params)!r}: {err}") from None
