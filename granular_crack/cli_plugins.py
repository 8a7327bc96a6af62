"""``granular-crack plugins``: every registered component, by interface, with where it comes from."""

from __future__ import annotations

import json
from typing import Any

import click


@click.command("plugins")
@click.option("--json", "as_json", is_flag=True, help="Print the components as JSON.")
def plugins_command(as_json: bool) -> None:
    """List every component by interface, with the distribution and version it comes from.

    Set GRANULAR_CRACK_DISABLE_PLUGINS=1 to list the built-ins only.
    """
    from granular_crack.engine import component_path
    from granular_crack.registry import INTERFACES, PluginError, Registry, autoload_disabled

    try:
        registry = Registry()
        entries = registry.entries()
    except PluginError as err:
        raise click.ClickException(str(err)) from None
    rows: list[dict[str, Any]] = [
        {
            "interface": e.interface,
            "name": e.name,
            "distribution": e.distribution,
            "version": e.version,
            "class": f"{e.cls.__module__}.{e.cls.__qualname__}",
            "entry_point": e.source.entry_point,
            "path": component_path(e.cls)
            if e.interface in ("crack", "loading")
            else lattice_path(e.cls)
            if e.interface == "lattice"
            else "",
        }
        for e in entries
    ]
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    if autoload_disabled():
        click.echo("entry-point plugins are switched off (GRANULAR_CRACK_DISABLE_PLUGINS); built-ins only\n")
    click.echo("lattices, crack rules and loading protocols: [the path each takes on backend='numba']\n")
    name_w = max(len(r["name"]) for r in rows)
    dist_w = max(len(f"{r['distribution']} {r['version']}") for r in rows)
    for key, interface in INTERFACES.items():
        field = f"Scene field {key!r}, " if key != "recorder" else ""
        click.echo(f"{interface.label}s ({field}hook {interface.hook}):")
        for r in rows:
            if r["interface"] == key:
                source = f"{r['distribution']} {r['version']}"
                path = f"  [{r['path']}]" if r["path"] else ""
                click.echo(f"  {r['name']:<{name_w}}  {source:<{dist_w}}  {r['class']}{path}")
        click.echo("")


def lattice_path(lattice_class: type) -> str:
    """The field update a lattice class gets on the compiled engine, read from an 8 x 8 one's graph.

    The update follows what the graph declares (``numba_backend.lattice_update``),
    which may depend on the lattice's parameters: a class that cannot be built
    with only a width and height (a graph read from a file) is listed as
    decided by its graph, which ``scene check`` reads for a given scene.

    Parameters
    ----------
    lattice_class : type
        A registered :class:`~granular_crack.lattice.Lattice` subclass.

    Returns
    -------
    str
        ``"square rows update"``, ``"band rows update"``, ``"graph update"``,
        what decides it, or ``"broken: ..."`` for an 8 x 8 lattice whose
        ``graph()`` raises anything but a ``ValueError`` (a parameter it
        needs) or returns no ``LatticeGraph``.
    """
    from granular_crack.engine.numba_backend import UPDATE_WORDS, lattice_update
    from granular_crack.lattice import LatticeGraph

    try:
        lattice = lattice_class(width=8, height=8)
    except Exception:  # it needs more than a width and height (a plugin must not break the listing)
        return "update decided by its graph: scene check names it"
    try:
        graph = lattice.graph()
    except ValueError:  # it needs a parameter of its own (a file to read): a scene's graph decides
        return "update decided by its graph: scene check names it"
    except Exception as err:
        why = str(err).splitlines()[0] if str(err) else ""
        why = why if len(why) <= 70 else why[:67] + "..."
        return f"broken: an 8 x 8 one's graph() raised {type(err).__name__}: {why}"
    if not isinstance(graph, LatticeGraph):
        return f"broken: graph() returned a {type(graph).__name__}, not a LatticeGraph"
    return f"{UPDATE_WORDS[lattice_update(graph)]} update"
