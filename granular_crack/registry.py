"""The component registry: a pluggy plugin manager and a name -> class table per interface.

The registry registers the built-in plugin (:mod:`granular_crack.builtins`)
and then every entry point of the group ``granular_crack``, unless the
environment variable ``GRANULAR_CRACK_DISABLE_PLUGINS`` is set to ``1``
(or ``true``/``yes``), which switches off entry-point autoloading (the
built-ins stay). Every failure is an error that says what to do:

- an unknown component name lists the available names
  (:class:`UnknownComponentError`);
- two plugins registering one name name both distributions
  (:class:`DuplicateComponentError`);
- a plugin that fails to import names its distribution and entry point
  (:class:`PluginLoadError`);
- a hook implementation matching no specification raises
  ``pluggy.PluginValidationError`` (``check_pending``).
"""

from __future__ import annotations

import importlib.metadata
import os
from collections.abc import Iterable
from types import ModuleType
from typing import Any

import attrs
import pluggy

from granular_crack import hookspecs
from granular_crack._version import __version__
from granular_crack.hookspecs import ENTRY_POINT_GROUP, PROJECT

__all__ = [
    "DISABLE_ENV",
    "ENTRY_POINT_GROUP",
    "INTERFACES",
    "DuplicateComponentError",
    "Entry",
    "Interface",
    "InvalidPluginError",
    "PluginError",
    "PluginLoadError",
    "Registry",
    "Source",
    "UnknownComponentError",
    "autoload_disabled",
    "get_registry",
    "reset_registry",
]

#: Set to ``1`` to load no plugin from entry points (the built-ins stay).
DISABLE_ENV = "GRANULAR_CRACK_DISABLE_PLUGINS"

BUILTIN_PLUGIN = "granular_crack.builtins"
BUILTIN_DISTRIBUTION = "granular-crack"


@attrs.frozen
class Interface:
    """One extension point: the scene field naming it, its hook, its base class and label.

    Attributes
    ----------
    key : str
        The scene field that names a component of it (``"lattice"``, ``"crack"`` ...).
    hook : str
        The name of the hook specification plugins implement to register one.
    base : str
        The import path of the base class its components subclass.
    label : str
        Its name in messages (``"crack rule"``).
    """

    key: str
    hook: str
    base: str
    label: str

    def base_class(self) -> type:
        """The base class a component of this interface subclasses (imported on first use).

        Returns
        -------
        type
            The class :attr:`base` names.
        """
        module, _, name = self.base.rpartition(".")
        return getattr(__import__(module, fromlist=[name]), name)


#: The interfaces, keyed as the scene fields that name them.
INTERFACES: dict[str, Interface] = {
    i.key: i
    for i in (
        Interface("lattice", "register_lattices", "granular_crack.lattice.Lattice", "lattice"),
        Interface(
            "transfer", "register_transfer_rules", "granular_crack.transfer.TransferRule", "transfer rule"
        ),
        Interface(
            "q_distribution",
            "register_q_distributions",
            "granular_crack.transfer.QDistribution",
            "q distribution",
        ),
        Interface("crack", "register_crack_rules", "granular_crack.crack.CrackRule", "crack rule"),
        Interface(
            "loading",
            "register_loading_protocols",
            "granular_crack.loading.LoadingProtocol",
            "loading protocol",
        ),
        Interface("recorder", "register_recorders", "granular_crack.recorder.Recorder", "recorder"),
    )
}


class PluginError(Exception):
    """Base class of the registry's errors."""


class PluginLoadError(PluginError, ImportError):
    """A plugin's entry point could not be imported."""


class DuplicateComponentError(PluginError, ValueError):
    """Two plugins register the same name for one interface."""


class UnknownComponentError(PluginError, ValueError):
    """A scene names a component no plugin registers."""


class InvalidPluginError(PluginError, TypeError):
    """A hook returned something that is not a list of component classes."""


@attrs.frozen
class Source:
    """Where a plugin comes from.

    Attributes
    ----------
    distribution : str
        The name of the distribution that ships it (``"<name>"`` for one registered by hand).
    version : str
        That distribution's version (empty when unknown).
    entry_point : str or None
        The entry point it was loaded from, if any.
    """

    distribution: str
    version: str
    entry_point: str | None = None


@attrs.frozen
class Entry:
    """One registered component.

    Attributes
    ----------
    interface : str
        The key of its :class:`Interface`.
    name : str
        The name a scene gives it.
    cls : type
        The component class.
    plugin : str
        The name of the plugin that registered it.
    source : Source
        Where that plugin comes from.
    """

    interface: str
    name: str
    cls: type
    plugin: str
    source: Source

    @property
    def distribution(self) -> str:
        """The name of the distribution that registered it."""
        return self.source.distribution

    @property
    def version(self) -> str:
        """That distribution's version."""
        return self.source.version


def autoload_disabled() -> bool:
    """True if ``GRANULAR_CRACK_DISABLE_PLUGINS`` switches off entry-point loading.

    Returns
    -------
    bool
        Whether the environment variable is set to a true value.
    """
    return os.environ.get(DISABLE_ENV, "").strip().lower() in ("1", "true", "yes", "on")


def _distributions() -> Iterable[importlib.metadata.Distribution]:
    """Installed distributions (a seam for tests)."""
    return importlib.metadata.distributions()


class Registry:
    """Plugins and the components they register.

    Parameters
    ----------
    load_entry_points : bool or None, default None
        Load the ``granular_crack`` entry points; None: load them
        unless ``GRANULAR_CRACK_DISABLE_PLUGINS=1``.
    builtins : bool, default True
        Register the built-in components.
    """

    def __init__(self, *, load_entry_points: bool | None = None, builtins: bool = True) -> None:
        self.manager = pluggy.PluginManager(PROJECT)
        self.manager.add_hookspecs(hookspecs)
        self._sources: dict[str, Source] = {}
        self._table: dict[str, dict[str, Entry]] | None = None
        if builtins:
            from granular_crack import builtins as builtin_plugin

            self.register(
                builtin_plugin, name=BUILTIN_PLUGIN, source=Source(BUILTIN_DISTRIBUTION, __version__)
            )
        if load_entry_points is None:
            load_entry_points = not autoload_disabled()
        if load_entry_points:
            self.load_entry_points()

    def register(
        self, plugin: ModuleType | object, name: str | None = None, source: Source | None = None
    ) -> str:
        """Register a plugin object (a module or any object with hook implementations).

        Registering under a ``name`` already taken replaces that plugin (a
        notebook cell run again after redefining its classes).

        Parameters
        ----------
        plugin : module or object
            The object holding the hook implementations.
        name : str or None, optional
            The name to register it under; default one pluggy derives.
        source : Source or None, optional
            Where it comes from; default ``Source("<name>", "")``.

        Returns
        -------
        str
            The name it is registered under.

        Raises
        ------
        pluggy.PluginValidationError
            A hook implementation matches no specification or has a wrong
            signature; nothing is registered.
        """
        if name is not None and self.manager.has_plugin(name):
            self.manager.unregister(name=name)
            self._table = None
        name = self.manager.register(plugin, name=name)
        if name is None:  # pragma: no cover - only for blocked names
            raise PluginError(f"plugin {plugin!r} is blocked")
        try:
            self.manager.check_pending()
        except pluggy.PluginValidationError:
            self.manager.unregister(name=name)
            raise
        self._sources[name] = source or Source(distribution=f"<{name}>", version="")
        self._table = None
        return name

    def load_entry_points(self, group: str = ENTRY_POINT_GROUP) -> int:
        """Import and register every entry point of ``group``.

        Parameters
        ----------
        group : str, optional
            The entry-point group; default :data:`ENTRY_POINT_GROUP`.

        Returns
        -------
        int
            How many entry points were loaded.
        """
        count = 0
        for dist in list(_distributions()):
            # Only a distribution with such an entry point has its metadata read: parsing every
            # installed distribution's METADATA took most of the registry's start-up.
            eps = [ep for ep in dist.entry_points if ep.group == group]
            if not eps:
                continue
            dist_name = dist.metadata["Name"] or "<unnamed distribution>"
            for ep in eps:
                plugin_name = f"{dist_name}:{ep.name}"
                if self.manager.has_plugin(plugin_name) or self.manager.is_blocked(plugin_name):
                    continue
                try:
                    plugin = ep.load()
                except Exception as err:
                    raise PluginLoadError(
                        f"plugin distribution {dist_name!r} ({dist.version}) failed to load: entry point "
                        f"{ep.name!r} = {ep.value!r} in group {group!r} raised {type(err).__name__}: {err}. "
                        f"Fix or uninstall {dist_name!r}, or set {DISABLE_ENV}=1 to skip plugins."
                    ) from err
                try:
                    self.register(
                        plugin,
                        name=plugin_name,
                        source=Source(dist_name, dist.version, f"{ep.name} = {ep.value}"),
                    )
                except pluggy.PluginValidationError as err:
                    raise pluggy.PluginValidationError(
                        plugin,
                        f"plugin distribution {dist_name!r} ({dist.version}), entry point {ep.name!r} = "
                        f"{ep.value!r}: {err}",
                    ) from err
                count += 1
        return count

    def source(self, plugin: str) -> Source:
        """Where the plugin registered as ``plugin`` comes from.

        Parameters
        ----------
        plugin : str
            The name it is registered under.

        Returns
        -------
        Source
            Its distribution, version and entry point.
        """
        return self._sources[plugin]

    def _collect(self) -> dict[str, dict[str, Entry]]:
        table: dict[str, dict[str, Entry]] = {}
        for key, interface in INTERFACES.items():
            base = interface.base_class()
            found: dict[str, Entry] = {}
            caller = getattr(self.manager.hook, interface.hook)
            for impl in caller.get_hookimpls():
                source = self._sources.get(impl.plugin_name, Source(f"<{impl.plugin_name}>", ""))
                where = f"plugin {impl.plugin_name!r} (distribution {source.distribution!r})"
                try:
                    classes = impl.function()
                except Exception as err:
                    raise PluginError(
                        f"{where}: hook {interface.hook}() raised {type(err).__name__}: {err}"
                    ) from err
                if not isinstance(classes, list | tuple):
                    raise InvalidPluginError(
                        f"{where}: hook {interface.hook}() returned {classes!r}; it must return a list of "
                        f"{interface.label} classes"
                    )
                for cls in classes:
                    if not (isinstance(cls, type) and issubclass(cls, base)):
                        raise InvalidPluginError(
                            f"{where}: hook {interface.hook}() returned {cls!r}, which is not a subclass of "
                            f"{interface.base}"
                        )
                    name = getattr(cls, "name", None)
                    if not isinstance(name, str) or not name:
                        raise InvalidPluginError(
                            f"{where}: {interface.label} class {cls.__qualname__} has no `name` "
                            "(a class attribute: the string a scene uses to select it)"
                        )
                    entry = Entry(key, name, cls, impl.plugin_name, source)
                    if name in found and _qualname(found[name].cls) == _qualname(cls):
                        # The same class defined again (a notebook cell run twice): the latest wins.
                        found[name] = entry
                        continue
                    if name in found:
                        other = found[name]
                        raise DuplicateComponentError(
                            f"{interface.label} {name!r} is registered twice: by distribution "
                            f"{other.distribution!r} ({_qualname(other.cls)}) and by distribution "
                            f"{source.distribution!r} ({_qualname(cls)}); uninstall one of them "
                            f"or set {DISABLE_ENV}=1"
                        )
                    found[name] = entry
            table[key] = found
        return table

    def table(self) -> dict[str, dict[str, Entry]]:
        """Every registered component, collected once, on first use.

        Returns
        -------
        dict of str to dict of str to Entry
            Interface key -> component name -> :class:`Entry`.
        """
        if self._table is None:
            self._table = self._collect()
        return self._table

    def entries(self, interface: str | None = None) -> list[Entry]:
        """Every registered component, or those of one interface, sorted by name.

        Parameters
        ----------
        interface : str or None, optional
            An interface key (``"lattice"`` ...); default all interfaces.

        Returns
        -------
        list of Entry
            The components, sorted by name.
        """
        table = self.table()
        keys = [self._key(interface)] if interface else list(INTERFACES)
        return [table[k][n] for k in keys for n in sorted(table[k])]

    def names(self, interface: str) -> list[str]:
        """The names registered for ``interface``, sorted.

        Parameters
        ----------
        interface : str
            An interface key (``"lattice"`` ...).

        Returns
        -------
        list of str
            The component names.
        """
        return sorted(self.table()[self._key(interface)])

    def get(self, interface: str, name: str) -> Any:
        """The component class registered as ``name`` for ``interface``.

        Parameters
        ----------
        interface : str
            An interface key, i.e. a scene field name (``"lattice"`` ...).
        name : str
            The component's registered name.

        Returns
        -------
        type
            The component class.

        Raises
        ------
        UnknownComponentError
            No plugin registers ``name`` for ``interface``.
        """
        key = self._key(interface)
        found = self.table()[key]
        if name not in found:
            label = INTERFACES[key].label
            raise UnknownComponentError(
                f"{key}={name!r} is not a known {label}: available are {', '.join(sorted(found))} "
                "(`granular-crack plugins` lists every component and where it comes from)"
            )
        return found[name].cls

    @staticmethod
    def _key(interface: str) -> str:
        if interface not in INTERFACES:
            raise ValueError(
                f"interface={interface!r} is not allowed: interface must be one of {', '.join(INTERFACES)}"
            )
        return interface


def _qualname(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


_REGISTRY: Registry | None = None


def get_registry() -> Registry:
    """The process-wide registry, built on first use.

    Returns
    -------
    Registry
        The same object on every call.
    """
    global _REGISTRY
    if _REGISTRY is None:
        _REGISTRY = Registry()
    return _REGISTRY


def reset_registry() -> None:
    """Forget the process-wide registry (the next :func:`get_registry` rebuilds it)."""
    global _REGISTRY
    _REGISTRY = None
