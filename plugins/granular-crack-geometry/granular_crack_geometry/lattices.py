"""Lattices: hard side walls, three children per grain, any DAG from networkx."""

from __future__ import annotations

from typing import Any, ClassVar

import attrs
import numpy as np

from granular_crack.lattice import Lattice, LatticeGraph, RowStencil
from granular_crack.validation import at_least


@attrs.frozen
class HardWallLattice(Lattice):
    """The paper's rotated square lattice with hard side walls instead of periodic sides.

    Grain ``(i, k)`` has the children of the brick indexing of docs/model.md that lie
    inside the pile: an even-row grain at ``k = 0`` keeps only its
    right-bottom child ``(i+1, 0)``, an odd-row grain at ``k = L-1`` only its
    left-bottom child ``(i+1, L-1)``; a grain with one child passes it all
    its load (the wall carries no load: every row still carries the piston's
    total). Grain number ``i * L + k``; parents listed left-top first.

    Parameters
    ----------
    width : int
        Grains per row ``L`` (>= 3).
    height : int
        Rows ``H`` (>= 1).
    """

    name = "hard-walls"

    width: int = attrs.field(validator=at_least("width", 3))
    height: int = attrs.field(validator=at_least("height", 1))

    #: The paper's children, dropped where they fall outside the walls.
    stencil: ClassVar[RowStencil] = RowStencil(even=(-1, 0), odd=(0, 1), periodic=False)

    def graph(self) -> LatticeGraph:
        """The ``height x width`` rows of :attr:`stencil`, declared (the compiled band update runs on it).

        Returns
        -------
        LatticeGraph
            The lattice, with its stencil.
        """
        # Ascending offsets are left-top first: there is no wrap-around.
        return LatticeGraph.from_rows(self.height, self.width, self.stencil)


@attrs.frozen
class ThreeChildLattice(Lattice):
    """Square rows in which grain ``(i, k)`` loads ``(i+1, k-1)``, ``(i+1, k)`` and ``(i+1, k+1)``.

    Periodic in ``k``. The three shares come from two q variates by
    stick-breaking (``q1``, ``(1-q1) q2``, the rest). Parents of a grain are
    visited left-top first: ``(i-1, k-1)``, ``(i-1, k)``, ``(i-1, k+1)``.

    Parameters
    ----------
    width : int
        Grains per row ``L`` (>= 3, so the three children differ).
    height : int
        Rows ``H`` (>= 1).
    """

    name = "three-children"

    width: int = attrs.field(validator=at_least("width", 3))
    height: int = attrs.field(validator=at_least("height", 1))

    #: Three children below, periodic sides.
    stencil: ClassVar[RowStencil] = RowStencil(even=(-1, 0, 1), odd=(-1, 0, 1), periodic=True)

    def graph(self) -> LatticeGraph:
        """The ``height x width`` rows of :attr:`stencil`, declared (the compiled band update runs on it).

        Returns
        -------
        LatticeGraph
            The lattice, with its stencil.
        """
        return LatticeGraph.from_rows(self.height, self.width, self.stencil)


#: The largest graph file read (bytes): networkx holds a graph in Python objects, many
#: times the file's size, so a bigger file is refused before it is read.
MAX_GRAPH_FILE = 256 * 2**20


def _load_digraph(path: str) -> Any:
    """The graph in the file at ``path``; an error names the path and what is wrong."""
    import os
    import stat
    from xml.etree.ElementTree import ParseError

    import networkx as nx

    try:
        info = os.stat(path)
    except OSError as err:
        raise ValueError(f"lattice_params path={path!r} cannot be read: {err.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        # A device (/dev/zero) or a pipe never ends: refuse it rather than read without bound.
        raise ValueError(f"lattice_params path={path!r} is not allowed: it must be a regular file")
    if info.st_size > MAX_GRAPH_FILE:
        raise ValueError(
            f"lattice_params path={path!r} is not allowed: the file has {info.st_size} bytes, "
            f"more than the {MAX_GRAPH_FILE} a graph file may have"
        )
    try:
        return _parse_digraph(path)
    except (
        TypeError,
        ValueError,
        KeyError,
        IndexError,
        ParseError,
        UnicodeDecodeError,
        nx.NetworkXError,
    ) as err:
        kind = "GraphML" if path.endswith((".graphml", ".xml")) else "an edge list (two node names a line)"
        raise ValueError(f"lattice_params path={path!r} cannot be read as {kind}: {err}") from None


def _parse_digraph(path: str) -> Any:
    import networkx as nx

    if path.endswith((".graphml", ".xml")):
        graph = nx.read_graphml(path)
        return graph if graph.is_directed() else graph.to_directed()
    return nx.read_edgelist(path, create_using=nx.DiGraph)


@attrs.frozen(eq=False)
class DagLattice(Lattice):
    """Any directed acyclic graph as a pile: edges point from a grain to the grains it loads.

    Grains are numbered in lexicographic topological order of the node
    names (as strings). Piston columns: the nodes' ``column`` attribute if
    every node has one (integers from 0); otherwise each top grain (no
    parents) gets its own column in order and every other grain the column
    of its lowest-numbered parent. Parents are visited in grain order.

    Build it from a graph with :meth:`from_networkx`, or from a scene with
    ``lattice="dag", lattice_params={"path": "pile.graphml"}`` (GraphML, or
    a whitespace-separated edge list for any other suffix). The scene's
    width and height are ignored.

    Parameters
    ----------
    path : str or None, default None
        File to read the graph from.
    digraph : networkx.DiGraph or None, default None
        A ``networkx.DiGraph`` (takes precedence over ``path``).
    """

    name = "dag"
    scene_parameters = ()

    path: str | None = None
    digraph: Any = None

    @classmethod
    def from_networkx(cls, digraph: Any) -> DagLattice:
        """The lattice of a ``networkx.DiGraph``.

        Parameters
        ----------
        digraph : networkx.DiGraph
            A non-empty DAG; a node's optional ``column`` attribute is its piston segment.

        Returns
        -------
        DagLattice
            The lattice.
        """
        return cls(digraph=digraph)

    def _graph(self) -> Any:
        if self.digraph is not None:
            return self.digraph
        if self.path is None:
            raise ValueError(
                "lattice 'dag' needs a graph: lattice_params={'path': 'pile.graphml'} "
                "(or DagLattice.from_networkx(graph) in Python)"
            )
        try:
            return _load_digraph(self.path)
        except OSError as err:
            raise ValueError(f"lattice_params path={self.path!r} cannot be read: {err}") from None

    def graph(self) -> LatticeGraph:
        """The DAG as flat arrays, its nodes numbered in topological order.

        Returns
        -------
        LatticeGraph
            The lattice.

        Raises
        ------
        ValueError
            No graph (or an unreadable file), a graph that is not a non-empty
            DAG, or bad ``column`` node attributes.
        """
        import networkx as nx

        dg = self._graph()
        if not dg.is_directed() or not nx.is_directed_acyclic_graph(dg) or dg.number_of_nodes() == 0:
            raise ValueError("lattice 'dag': the graph must be a non-empty directed acyclic graph")
        order = list(nx.lexicographical_topological_sort(dg, key=str))
        index = {node: i for i, node in enumerate(order)}
        children = [sorted(index[c] for c in dg.successors(node)) for node in order]
        parents = [sorted(index[p] for p in dg.predecessors(node)) for node in order]
        if all("column" in dg.nodes[node] for node in order):
            column = [int(dg.nodes[node]["column"]) for node in order]
            if min(column) < 0:
                raise ValueError("lattice 'dag': node attribute 'column' must be >= 0")
            n_columns = max(column) + 1
        else:
            column = [0] * len(order)
            n_columns = 0
            for g in range(len(order)):
                if parents[g]:
                    column[g] = column[parents[g][0]]
                else:
                    column[g] = n_columns
                    n_columns += 1
        return LatticeGraph.from_children(children, column=column, n_columns=n_columns)

    @property
    def conserves_level_totals(self) -> bool:  # type: ignore[override]
        """True if the DAG is layered: edges join consecutive levels and only the bottom level is bare."""
        g = self.graph()
        parents = np.repeat(np.arange(g.n_grains), g.n_children())
        if not (g.level[g.child_idx] == g.level[parents] + 1).all():
            return False
        bottom = g.level.max()
        return bool(((g.n_children() > 0) | (g.level == bottom)).all())
