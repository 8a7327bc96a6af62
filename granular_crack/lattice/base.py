"""The lattice-geometry interface: which grains exist and who loads whom.

A lattice is a directed acyclic graph of grains. Load enters at the *top
grains* (grains without parents) from the piston, one piston segment
("column") per top grain, and flows from each grain to its children. The
engine never looks at coordinates: it sees only the flat arrays of
:class:`LatticeGraph`, so any geometry that can be written as such a graph
works with every backend.
"""

from __future__ import annotations

import contextlib
import contextvars
from abc import ABC, abstractmethod
from collections.abc import Iterator
from typing import TYPE_CHECKING, ClassVar

import attrs
import numpy as np
from numpy.typing import NDArray

from granular_crack._kernels import graph as graph_kernels
from granular_crack.lattice.rows import RowStencil
from granular_crack.parameters import Configurable

if TYPE_CHECKING:
    import networkx as nx

IntArray = NDArray[np.int64]


#: The arrays of a :class:`LatticeGraph`, each checked and stored as read-only int64.
_ARRAYS = ("child_ptr", "child_idx", "parent_ptr", "parent_idx", "parent_edge", "column", "level")


#: Set while from_rows / from_children build a graph whose structure their own code guarantees:
#: the one-pass check below is then skipped (it is 3-4x the build on a 1000 x 1000 lattice).
_BUILT_HERE: contextvars.ContextVar[bool] = contextvars.ContextVar("built_here", default=False)


@contextlib.contextmanager
def _built_here() -> Iterator[None]:
    """While it lasts, graphs are built by this module's own code (see ``_BUILT_HERE``)."""
    token = _BUILT_HERE.set(True)
    try:
        yield
    finally:
        _BUILT_HERE.reset(token)


def _structure_error(g: LatticeGraph) -> str:
    """The first rule of the graph's arrays that ``g`` breaks, as a message, or ``""``.

    Vectorised NumPy, O(N + E), no compiled code: a plain run's start must
    not wait for numba (the kernels it runs are compiled ahead of time). The
    lengths are checked before.
    """
    n, e = g.n_grains, g.n_edges
    for name in ("child_ptr", "parent_ptr"):
        ptr = getattr(g, name)
        bad = np.flatnonzero(np.diff(ptr) < 0)
        if ptr[0] != 0 or ptr[-1] != e or bad.size:
            i = 0 if ptr[0] != 0 else int(bad[0]) + 1 if bad.size else n
            return f"{name}[{i}] = {int(ptr[i])}: CSR offsets must rise from 0 to E = {e}"
    owner = np.repeat(np.arange(n, dtype=np.int64), np.diff(g.child_ptr))  # each edge's parent
    bad = np.flatnonzero((g.child_idx <= owner) | (g.child_idx >= n))
    if bad.size:
        i = int(bad[0])
        return (
            f"child_idx[{i}] = {int(g.child_idx[i])}: a child must be numbered above its parent "
            f"(topological order) and below N = {n}"
        )
    child = np.repeat(np.arange(n, dtype=np.int64), np.diff(g.parent_ptr))  # each parent slot's grain
    bad = np.flatnonzero((g.parent_idx < 0) | (g.parent_idx >= child))
    if bad.size:
        i = int(bad[0])
        return f"parent_idx[{i}] = {int(g.parent_idx[i])}: a parent must be numbered below its child and >= 0"
    edge = g.parent_edge
    bad = np.flatnonzero((edge < 0) | (edge >= e))
    if bad.size:
        i = int(bad[0])
        return f"parent_edge[{i}] = {int(edge[i])}: edges are numbered 0 .. E-1 = {e - 1}"
    if e and not (np.bincount(edge, minlength=e) == 1).all():  # E slots: once each, or one twice
        order = np.argsort(edge, kind="stable")  # only here: slots by edge, a repeat's later slots
        i = int(order[1:][edge[order[1:]] == edge[order[:-1]]].min())
        return f"parent_edge[{i}] = {int(edge[i])}: that edge is some other parent slot's already"
    bad = np.flatnonzero((g.child_idx[edge] != child) | (owner[edge] != g.parent_idx))
    if bad.size:
        i = int(bad[0])
        return (
            f"parent_edge[{i}] = {int(edge[i])}: that edge does not join parent_idx[{i}] to this slot's grain"
        )
    # Level: 0 without parents, else one more than the deepest parent's (grain by grain, which
    # by induction over the topological order is the whole definition).
    expected = np.zeros(n, dtype=np.int64)
    has = np.diff(g.parent_ptr) > 0
    if e:
        expected[has] = np.maximum.reduceat(g.level[g.parent_idx], g.parent_ptr[:-1][has]) + 1
    bad = np.flatnonzero(g.level != expected)
    if bad.size:
        i = int(bad[0])
        return (
            f"level[{i}] = {int(g.level[i])}: a grain's level is 0 without parents, else one more "
            "than its deepest parent's"
        )
    return ""


def _integers(name: str, value: object) -> IntArray:
    """``value`` as a read-only C-contiguous int64 array of one dimension, or a ValueError naming ``name``."""
    array = np.asarray(value)
    if array.size == 0 and array.ndim == 1:
        array = array.astype(np.int64)
    if (
        array.ndim != 1
        or array.dtype.kind not in "iu"
        or (array.dtype == np.uint64 and array.size and array.max() >= 2**63)
    ):
        raise ValueError(
            f"LatticeGraph {name}: an array of dtype {array.dtype} and shape {array.shape}; it must be "
            "a 1-d array of integers (int64)"
        )
    array = np.ascontiguousarray(array, dtype=np.int64)
    array.setflags(write=False)  # as before: an int64 array passed in is frozen, not copied
    return array


def _ragged(lists: list[list[int]] | IntArray, n: int, what: str) -> tuple[IntArray, IntArray]:
    """``(lengths (n,), entries)`` of ``n`` lists of ints, flattened in order.

    ``lists`` is a list of lists, or a 2-D integer array (one row per list; its
    callers have checked there are ``n``) whose entries ``-1`` are padding,
    read without a Python loop.
    """
    if isinstance(lists, np.ndarray):
        if lists.ndim != 2 or not np.issubdtype(lists.dtype, np.integer):
            raise ValueError(
                f"{what} as an array must be 2-D integers with one row per grain (N={n}), -1 for "
                f"padding; got shape {lists.shape} and dtype {lists.dtype}"
            )
        keep = lists != -1
        entries = lists[keep]
        if entries.dtype == np.uint64 and entries.size and int(entries.max()) >= 2**63:  # int64 wraps it
            raise ValueError(
                f"{what} holds {int(entries.max())}: its entries must be grain indices below N={n}"
            )
        return keep.sum(axis=1, dtype=np.int64), entries.astype(np.int64)
    try:
        lengths = np.fromiter(map(len, lists), dtype=np.int64, count=n)
    except TypeError:
        g, entry = next((g, x) for g, x in enumerate(lists) if not hasattr(x, "__len__"))
        raise ValueError(
            f"{what}[{g}] is {entry!r} ({type(entry).__name__}): each entry must be a list of grain indices"
        ) from None
    # One Python list, then one conversion: a third faster than np.fromiter over a chain of
    # the lists (benchmarks/from_children.py), and NumPy's choice of dtype tells an entry that
    # is no integer (1.5, "3", 2**64), which a cast to int64 would take silently.
    flat: list[int] = []
    extend = flat.extend
    for entries in lists:
        extend(entries)
    if not flat:
        return lengths, np.zeros(0, dtype=np.int64)
    try:
        array = np.array(flat)
        integers = array.ndim == 1 and array.dtype.kind in "iu" and array.dtype != np.uint64
    except (ValueError, TypeError):  # an entry that is itself a sequence
        integers = False
    if not integers:
        bad = next((x for x in flat if not _int64(x)), flat[0])
        raise ValueError(
            f"{what} holds {bad!r} ({type(bad).__name__}): its entries must be grain indices, integers"
        )
    return lengths, array.astype(np.int64, copy=False)


def _int64(x: object) -> bool:
    """Whether ``x`` is an integer (not a bool) that int64 holds."""
    if isinstance(x, bool | np.bool_) or not isinstance(x, int | np.integer):
        return False
    return bool(-(2**63) <= x < 2**63)


def _parent_order(
    parent_order: list[list[int]] | IntArray, parent_ptr: IntArray, parent: IntArray, child: IntArray
) -> IntArray:
    """Reorder edges sorted by ``(child, parent)`` into each child's ``parent_order``.

    ``parent``, ``child``: ``(E,)`` each edge's ends, sorted by child and then
    parent; ``parent_ptr (N+1,)``: where each child's edges start. Returns the
    permutation of those edges that lists each child's parents in the order of
    its ``parent_order`` list (where a parent is listed twice, its last place
    counts; edges to the same parent keep their order).
    """
    n = parent_ptr.shape[0] - 1
    if len(parent_order) != n:
        raise ValueError(f"parent_order has {len(parent_order)} lists: it needs one per grain, N={n}")
    lengths, listed = _ragged(parent_order, n, "parent_order")
    order_ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(lengths, out=order_ptr[1:])
    perm = np.empty(parent.shape[0], dtype=np.int64)
    e = graph_kernels.parent_ranks(
        parent_ptr, parent, order_ptr, listed, np.full(n, -1, dtype=np.int64), perm
    )
    if e >= 0:
        raise ValueError(
            f"parent_order[{int(child[e])}] does not list parent {int(parent[e])}: "
            "it must list every parent of the grain"
        )
    return perm


@attrs.frozen(eq=False)
class LatticeGraph:
    """A lattice as flat integer arrays, in the form the kernels consume.

    Grains are numbered ``0 .. N-1`` in topological order: every parent has a
    smaller number than its children. For grid-like lattices this is the
    row-major order of :attr:`shape`.

    Edges are numbered ``0 .. E-1`` grouped by parent: the children of grain
    ``g`` are ``child_idx[child_ptr[g]:child_ptr[g+1]]``, and the share of
    ``g``'s load that edge ``e`` carries is ``share[e]`` in the engine's state.

    Attributes
    ----------
    shape : tuple of int
        Grid shape of per-grain outputs; ``prod(shape) == N``.
    n_columns : int
        Number of piston segments ``L`` (length of ``f``).
    child_ptr : ndarray of int64, shape (N+1,)
        CSR offsets of the children.
    child_idx : ndarray of int64, shape (E,)
        Child grain of each edge.
    parent_ptr : ndarray of int64, shape (N+1,)
        CSR offsets of the parents.
    parent_idx : ndarray of int64, shape (E,)
        Parent grains, each grain's in
        the lattice's own order (the crack rule visits them in it).
    parent_edge : ndarray of int64, shape (E,)
        Edge from that parent to the grain.
    column : ndarray of int64, shape (N,)
        Piston segment of each grain: a top
        grain is loaded by ``f[column]``, a cracked grain lowers it.
    level : ndarray of int64, shape (N,)
        Generation: top grains 0, every other
        grain one more than its deepest parent (rows, for a grid).
    stencil : RowStencil or None
        ``None``, or the :class:`~granular_crack.lattice.rows.RowStencil`
        of a lattice of rows with ``shape == (H, L)`` (build such a graph
        with :meth:`from_rows`). The compiled engine picks its row updates
        from it; a graph whose arrays differ from what its stencil gives
        raises ``ValueError``.
    """

    shape: tuple[int, ...]
    n_columns: int
    child_ptr: IntArray
    child_idx: IntArray
    parent_ptr: IntArray
    parent_idx: IntArray
    parent_edge: IntArray
    column: IntArray
    level: IntArray
    stencil: RowStencil | None = attrs.field(
        default=None,
        kw_only=True,
        validator=attrs.validators.optional(attrs.validators.instance_of(RowStencil)),
    )

    def __attrs_post_init__(self) -> None:
        for name in _ARRAYS:
            object.__setattr__(self, name, _integers(name, getattr(self, name)))
        self._check_sizes()
        if not _BUILT_HERE.get():
            self._check_structure()
        if self.stencil is not None:
            self._check_stencil(self.stencil)

    def _check_sizes(self) -> None:
        """Refuse a shape, column count or array length that does not fit N and E."""
        n, e = self.n_grains, self.n_edges
        if n < 1:
            raise ValueError("LatticeGraph column is empty: a lattice needs at least one grain")
        nc = self.n_columns
        if isinstance(nc, bool) or not isinstance(nc, int | np.integer) or nc < 1:
            raise ValueError(f"LatticeGraph n_columns={nc!r} is not allowed: it must be an integer >= 1")
        object.__setattr__(self, "n_columns", int(nc))
        for name, size in (
            ("child_ptr", n + 1), ("parent_ptr", n + 1), ("parent_idx", e), ("parent_edge", e), ("level", n),
        ):  # fmt: skip
            have = getattr(self, name).shape[0]
            if have != size:
                raise ValueError(
                    f"LatticeGraph {name} has {have} entries; it needs {size} (N = {n} grains, from "
                    f"column; E = {e} edges, from child_idx)"
                )
        shape = tuple(self.shape) if isinstance(self.shape, list) else self.shape
        if (
            not isinstance(shape, tuple)
            or not shape
            or not all(isinstance(x, int | np.integer) and not isinstance(x, bool) and x >= 1 for x in shape)
            or int(np.prod(shape)) != n
        ):
            raise ValueError(
                f"LatticeGraph shape={shape!r} is not allowed: it must be a tuple of integers >= 1 whose "
                f"product is the number of grains N = {n}"
            )
        object.__setattr__(self, "shape", tuple(int(x) for x in shape))
        bad = np.flatnonzero((self.column < 0) | (self.column >= nc))
        if bad.size:  # the user's numbers even where the builders made the rest (from_children)
            i = int(bad[0])
            raise ValueError(
                f"LatticeGraph column[{i}] = {int(self.column[i])}: piston segments are 0 .. "
                f"n_columns-1 = {nc - 1}"
            )

    def _check_structure(self) -> None:
        """Refuse arrays that are not one consistent DAG: the kernels index with them unchecked."""
        error = _structure_error(self)
        if error:
            raise ValueError(f"LatticeGraph {error}")

    def _check_stencil(self, stencil: RowStencil) -> None:
        """Refuse a declared stencil that the arrays do not follow (a lie would corrupt the field)."""
        claim = f"LatticeGraph declares stencil={stencil!r} with shape={self.shape!r}"
        if len(self.shape) != 2:
            raise ValueError(f"{claim}: a lattice of rows needs shape (H, L)")
        h, w = (int(x) for x in self.shape)
        if h < 1 or w < 1 or self.n_grains != h * w or self.n_columns != w:
            raise ValueError(
                f"{claim}, {self.n_grains} grains and n_columns={self.n_columns}: rows need H * L grains "
                "and L columns"
            )
        expected = stencil.arrays(h, w)
        for name, want in expected.items():
            have = getattr(self, name)
            if have is want:  # built by from_rows from these very arrays
                continue
            if have.shape != want.shape:
                raise ValueError(
                    f"{claim}, but its {name} has shape {have.shape}, the stencil's {want.shape}"
                )
            bad = np.flatnonzero(have != want)
            if bad.size:
                j = int(bad[0])
                raise ValueError(
                    f"{claim}, but its {name} differs from the stencil's at index {j} "
                    f"({int(have[j])}, the stencil gives {int(want[j])})"
                )

    @classmethod
    def from_rows(cls, height: int, width: int, stencil: RowStencil) -> LatticeGraph:
        """The lattice of ``height x width`` rows in which cells load their neighbours by ``stencil``.

        Vectorised (a 1000 x 1000 lattice in well under a second); the graph
        carries ``stencil``, so the compiled engine runs its row updates on it.

        Parameters
        ----------
        height : int
            Rows ``H`` (>= 1).
        width : int
            Cells per row ``L`` (>= 1; periodic stencils need more
            cells than their children span).
        stencil : RowStencil
            Who loads whom (:class:`~granular_crack.lattice.rows.RowStencil`).

        Returns
        -------
        LatticeGraph
            The lattice, with ``stencil``.
        """
        for name, value in (("height", height), ("width", width)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{name}={value!r} is not allowed: {name} must be an integer >= 1")
        arrays = stencil.arrays(int(height), int(width))
        with _built_here():  # the stencil's arrays are a DAG by construction
            return cls(shape=(int(height), int(width)), n_columns=int(width), stencil=stencil, **arrays)

    @property
    def n_grains(self) -> int:
        """Number of grains ``N``."""
        return int(self.column.shape[0])

    @property
    def n_edges(self) -> int:
        """Number of load-carrying contacts ``E``."""
        return int(self.child_idx.shape[0])

    def n_children(self) -> IntArray:
        """How many children each grain has.

        Returns
        -------
        ndarray of int64, shape (N,)
            The counts.
        """
        return np.diff(self.child_ptr)

    @classmethod
    def from_children(
        cls,
        children: list[list[int]] | IntArray,
        column: list[int] | IntArray,
        n_columns: int,
        shape: tuple[int, ...] | None = None,
        parent_order: list[list[int]] | IntArray | None = None,
    ) -> LatticeGraph:
        """Build the arrays from a list of child lists (vectorised).

        For a lattice of rows prefer :meth:`from_rows`, which also declares its
        stencil.

        Parameters
        ----------
        children : list of list of int, or ndarray of int, shape (N, k)
            ``children[g]`` lists the children of grain ``g``, all ``> g``. As
            a 2-D array (at most ``k`` children per grain, ``-1`` for none),
            it is read without a Python loop: the fast form for large
            lattices (a 1000 x 1000 lattice's lists of Python ints take
            about 0.4 s just to read).
        column : list of int or ndarray of int64
            Piston segment of each grain, in ``0 .. n_columns-1``.
        n_columns : int
            Number of piston segments.
        shape : tuple of int or None, optional
            Output grid shape (default ``(N,)``).
        parent_order : list of list of int, ndarray of int, shape (N, k), or None, optional
            Optional ``parent_order[g]``, the parents of ``g`` in
            the order the crack rule must visit them (default: ascending);
            as a 2-D array, ``-1`` is padding, as for ``children``.
            It must list every parent of ``g``; others are ignored, and
            of a parent listed twice the last place counts.

        Returns
        -------
        LatticeGraph
            The lattice.
        """
        if not isinstance(children, np.ndarray | list | tuple):
            raise ValueError(
                f"children={children!r} is not allowed: it must be a list of lists of grain indices or a "
                "2-D integer array"
            )
        n = len(children)
        if np.shape(column) != (n,):
            raise ValueError(
                f"column has shape {np.shape(column)}; it needs one entry per grain, shape ({n},) "
                "(N from children)"
            )
        lengths, child_idx = _ragged(children, n, "children")
        child_ptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(lengths, out=child_ptr[1:])
        owner = np.repeat(np.arange(n, dtype=np.int64), lengths)  # the parent of each edge
        bad = np.flatnonzero((child_idx <= owner) | (child_idx >= n))
        if bad.size:
            e = int(bad[0])
            g, c = int(owner[e]), int(child_idx[e])
            raise ValueError(
                f"children[{g}] contains {c}: children must be numbered above their parent "
                f"(topological order) and below N={n}"
            )
        # Edges grouped by child; a stable sort keeps each child's parents in edge order, which is
        # ascending parent number (edges are numbered parent by parent).
        by_child = np.argsort(child_idx, kind="stable")
        parent_ptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(child_idx, minlength=n), out=parent_ptr[1:])
        if parent_order is not None:
            by_child = by_child[_parent_order(parent_order, parent_ptr, owner[by_child], child_idx[by_child])]
        parent_idx = owner[by_child]
        parent_edge = by_child.astype(np.int64)
        level = np.zeros(n, dtype=np.int64)
        graph_kernels.levels(parent_ptr, parent_idx, level)
        # The edges and levels are consistent by construction (the children were checked above);
        # the constructor still checks column, n_columns and shape, the caller's own.
        with _built_here():
            return cls(
                shape=shape or (n,),
                n_columns=n_columns,
                child_ptr=child_ptr,
                child_idx=child_idx,
                parent_ptr=parent_ptr,
                parent_idx=parent_idx,
                parent_edge=parent_edge,
                column=np.asarray(column),
                level=level,
            )


class Lattice(Configurable, ABC):
    """Base class of lattice geometries.

    Override :meth:`graph` and give the class a unique ``name``. The graph
    is built once per run; it must be deterministic (no randomness here: the
    random parts of a pile live in the transfer and crack rules).

    A scene builds the lattice as ``cls(width=scene.width,
    height=scene.height, **scene.lattice_params)``; a lattice without a width
    and height sets ``scene_parameters = ()`` (or overrides ``from_scene``).
    Set ``conserves_level_totals = False`` if load does not pass from every
    level to the next one entire (the conformance check then only checks that
    stresses are non-negative).
    """

    name: ClassVar[str]
    interface: ClassVar[str] = "lattice"
    params_field: ClassVar[str] = "lattice_params"
    scene_parameters: ClassVar[tuple[str, ...]] = ("width", "height")
    #: Every level (row) carries the total piston force, as long as shares sum to one.
    conserves_level_totals: ClassVar[bool] = True

    @abstractmethod
    def graph(self) -> LatticeGraph:
        """Return the lattice as flat arrays (see :class:`LatticeGraph`).

        Returns
        -------
        LatticeGraph
            The lattice's grains, edges and columns.
        """

    def to_networkx(self) -> nx.DiGraph:
        """The lattice as a ``networkx.DiGraph``.

        Returns
        -------
        networkx.DiGraph
            Parent -> child edges; each node has its ``column``.
        """
        import networkx as nx  # imported here: a run does not need it, and it is slow to import

        g = self.graph()
        dg = nx.DiGraph()
        dg.add_nodes_from((int(i), {"column": int(c)}) for i, c in enumerate(g.column))
        parents = np.repeat(np.arange(g.n_grains), g.n_children())
        dg.add_edges_from(zip(parents.tolist(), g.child_idx.tolist(), strict=True))
        return dg
