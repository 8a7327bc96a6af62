"""The rotated square lattice against docs/model.md's neighbour rules ("Geometry"), written out by hand."""

import itertools
import re

import attrs
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granular_crack.lattice import ROTATED_SQUARE, LatticeGraph, RotatedSquareLattice, RowStencil
from granular_crack.testing import layered_children


def expected_children(i: int, k: int, width: int) -> tuple[tuple[int, int], tuple[int, int]]:
    if i % 2 == 0:
        return (i + 1, (k - 1) % width), (i + 1, k)
    return (i + 1, k), (i + 1, (k + 1) % width)


def expected_parents(i: int, k: int, width: int) -> tuple[tuple[int, int], tuple[int, int]]:
    if i % 2 == 1:
        return (i - 1, k), (i - 1, (k + 1) % width)
    return (i - 1, (k - 1) % width), (i - 1, k)


@pytest.mark.parametrize(("height", "width"), [(1, 3), (2, 3), (5, 4), (6, 7)])
def test_children_and_parents_follow_the_model(height: int, width: int) -> None:
    g = RotatedSquareLattice(width=width, height=height).graph()
    num = lambda ik: ik[0] * width + ik[1]  # noqa: E731
    assert g.shape == (height, width)
    assert g.n_columns == width
    for i in range(height):
        for k in range(width):
            n = num((i, k))
            kids = g.child_idx[g.child_ptr[n] : g.child_ptr[n + 1]].tolist()
            pars = g.parent_idx[g.parent_ptr[n] : g.parent_ptr[n + 1]].tolist()
            assert kids == ([num(c) for c in expected_children(i, k, width)] if i < height - 1 else [])
            assert pars == ([num(p) for p in expected_parents(i, k, width)] if i > 0 else [])
            assert g.column[n] == k and g.level[n] == i
            # parent_edge points at the edge from that parent to this grain
            for j in range(g.parent_ptr[n], g.parent_ptr[n + 1]):
                assert g.child_idx[g.parent_edge[j]] == n
            # the left-top parent sends its right-bottom share (edge 2p + 1) here
            if i > 0:
                lt, rt = pars
                assert g.parent_edge[g.parent_ptr[n]] == g.child_ptr[lt] + 1
                assert g.parent_edge[g.parent_ptr[n] + 1] == g.child_ptr[rt]


def test_parents_are_numbered_before_children() -> None:
    g = RotatedSquareLattice(width=5, height=6).graph()
    parents = np.repeat(np.arange(g.n_grains), g.n_children())
    assert (parents < g.child_idx).all()


def test_from_children_matches_the_vectorised_builder() -> None:
    lat = RotatedSquareLattice(width=4, height=5)
    g = lat.graph()
    children = [g.child_idx[g.child_ptr[n] : g.child_ptr[n + 1]].tolist() for n in range(g.n_grains)]
    order = [g.parent_idx[g.parent_ptr[n] : g.parent_ptr[n + 1]].tolist() for n in range(g.n_grains)]
    h = LatticeGraph.from_children(children, g.column, g.n_columns, shape=g.shape, parent_order=order)
    for name in ("child_ptr", "child_idx", "parent_ptr", "parent_idx", "parent_edge", "level"):
        np.testing.assert_array_equal(getattr(h, name), getattr(g, name), err_msg=name)


def test_from_children_rejects_a_non_topological_order() -> None:
    with pytest.raises(ValueError, match="topological"):
        LatticeGraph.from_children([[], [0]], [0, 0], 1)


def test_networkx_view_has_every_contact() -> None:
    dg = RotatedSquareLattice(width=3, height=3).to_networkx()
    assert dg.number_of_nodes() == 9
    assert dg.number_of_edges() == 12
    assert set(dg.successors(0)) == {3 + 2, 3 + 0}


@pytest.mark.parametrize(("width", "height"), [(2, 3), (0, 3), (3, 0), (3.5, 3)])
def test_bad_sizes_are_refused(width: object, height: object) -> None:
    with pytest.raises(ValueError, match="must be an integer"):
        RotatedSquareLattice(width=width, height=height)  # type: ignore[arg-type]


# -- lattices of rows: a declared stencil ---------------------------------------------------------

ARRAYS = ("child_ptr", "child_idx", "parent_ptr", "parent_idx", "parent_edge", "column", "level")


def plain_rows(height: int, width: int, stencil: RowStencil) -> LatticeGraph:
    """The stencil's lattice written out cell by cell, through from_children (the oracle)."""
    children: list[list[int]] = []
    parents: list[list[int]] = []
    for i in range(height):
        ds = stencil.odd if i % 2 else stencil.even
        ups = stencil.even if i % 2 else stencil.odd
        for k in range(width):
            kids = [k + d for d in ds]
            above = [k - d for d in reversed(ups)]  # leftmost parent first
            if stencil.periodic:
                kids, above = [c % width for c in kids], [p % width for p in above]
            else:
                kids = [c for c in kids if 0 <= c < width]
                above = [p for p in above if 0 <= p < width]
            children.append([(i + 1) * width + c for c in kids] if i < height - 1 else [])
            parents.append([(i - 1) * width + p for p in above] if i > 0 else [])
    column = [k for _ in range(height) for k in range(width)]
    return LatticeGraph.from_children(
        children, column=column, n_columns=width, shape=(height, width), parent_order=parents
    )


_OFFSETS = st.lists(st.integers(-3, 3), min_size=1, max_size=4, unique=True).map(lambda x: tuple(sorted(x)))


@settings(max_examples=80, deadline=None)
@given(even=_OFFSETS, odd=_OFFSETS, periodic=st.booleans(), height=st.integers(1, 7), width=st.integers(1, 9))
def test_from_rows_equals_the_stencil_written_out(
    even: tuple[int, ...], odd: tuple[int, ...], periodic: bool, height: int, width: int
) -> None:
    stencil = RowStencil(even=even, odd=odd, periodic=periodic)
    span = max(even[-1] - even[0], odd[-1] - odd[0])
    if periodic and span >= width:
        with pytest.raises(ValueError, match=f"width={width} is not allowed for the periodic stencil"):
            LatticeGraph.from_rows(height, width, stencil)
        return
    g = LatticeGraph.from_rows(height, width, stencil)
    expected = plain_rows(height, width, stencil)
    assert g.stencil == stencil and g.shape == (height, width) and g.n_columns == width
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(g, name), getattr(expected, name), err_msg=name)


def test_the_paper_lattice_declares_its_stencil() -> None:
    g = RotatedSquareLattice(width=5, height=4).graph()
    assert g.stencil == ROTATED_SQUARE
    assert ROTATED_SQUARE.reach().tolist() == [1, 0, 0, 1]


def test_a_declaration_that_lies_is_refused() -> None:
    g = RotatedSquareLattice(width=5, height=4).graph()
    arrays = {name: getattr(g, name) for name in ARRAYS}
    # Every array agrees, but the stencil claims three children: refused, naming the array.
    three = RowStencil(even=(-1, 0, 1), odd=(-1, 0, 1))
    lie = r"declares stencil=.*child_ptr differs from the stencil.s at index 1 \(2, the stencil gives 3\)"
    with pytest.raises(ValueError, match=lie):
        LatticeGraph(shape=(4, 5), n_columns=5, stencil=three, **arrays)
    # One child swapped (grain 0's two edges in the other order, the parent side following them):
    # a consistent graph, but not the stencil's.
    child_idx = g.child_idx.copy()
    child_idx[[0, 1]] = child_idx[[1, 0]]
    parent_edge = g.parent_edge.copy()
    first, second = (parent_edge == 0), (parent_edge == 1)
    parent_edge[first], parent_edge[second] = 1, 0
    swapped = {**arrays, "child_idx": child_idx, "parent_edge": parent_edge}
    with pytest.raises(ValueError, match=r"child_idx differs from the stencil's at index 0 \(5, the stencil"):
        LatticeGraph(shape=(4, 5), n_columns=5, stencil=ROTATED_SQUARE, **swapped)
    # Hard walls declared on periodic arrays.
    walls = RowStencil(even=(-1, 0), odd=(0, 1), periodic=False)
    with pytest.raises(ValueError, match="declares stencil"):
        LatticeGraph(shape=(4, 5), n_columns=5, stencil=walls, **arrays)
    with pytest.raises(ValueError, match="needs shape"):
        LatticeGraph(shape=(20,), n_columns=5, stencil=ROTATED_SQUARE, **arrays)
    with pytest.raises(ValueError, match="rows need H"):
        LatticeGraph(shape=(4, 5), n_columns=6, stencil=ROTATED_SQUARE, **arrays)
    # attrs.evolve re-checks: a graph cannot keep a declaration its new arrays break.
    # (Grain 5's two parents listed the other way round, with their edges.)
    a = int(g.parent_ptr[5])
    parent_idx, parent_edge = g.parent_idx.copy(), g.parent_edge.copy()
    parent_idx[[a, a + 1]], parent_edge[[a, a + 1]] = parent_idx[[a + 1, a]], parent_edge[[a + 1, a]]
    with pytest.raises(ValueError, match="parent_idx differs"):
        attrs.evolve(g, parent_idx=parent_idx, parent_edge=parent_edge)


@pytest.mark.parametrize("bad", [(), (0, 0), (1, 0), (0.5,), ("a",), (True,), None])
def test_bad_stencils_are_refused(bad: object) -> None:
    with pytest.raises(ValueError, match=r"even=.* is not allowed: even must be a non-empty, strictly"):
        RowStencil(even=bad, odd=(0, 1))  # type: ignore[arg-type]


def test_from_rows_checks_its_sizes() -> None:
    with pytest.raises(ValueError, match="height=0 is not allowed"):
        LatticeGraph.from_rows(0, 5, ROTATED_SQUARE)
    with pytest.raises(ValueError, match=r"width=2\.5 is not allowed"):
        LatticeGraph.from_rows(3, 2.5, ROTATED_SQUARE)  # type: ignore[arg-type]


# -- from_children against the plain implementation it replaced -----------------------------------


def plain_from_children(
    children: list[list[int]],
    column: list[int],
    n_columns: int,
    shape: tuple[int, ...] | None = None,
    parent_order: list[list[int]] | None = None,
) -> LatticeGraph:
    """The loop-by-loop builder that from_children was before it was vectorised (the oracle)."""
    n = len(children)
    child_ptr = np.zeros(n + 1, dtype=np.int64)
    child_ptr[1:] = np.cumsum([len(c) for c in children])
    child_idx = np.array([c for cs in children for c in cs], dtype=np.int64)
    parents: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for g, cs in enumerate(children):
        for j, c in enumerate(cs):
            if not g < c < n:
                raise ValueError(f"children[{g}] contains {c}")
            parents[c].append((g, int(child_ptr[g]) + j))
    if parent_order is not None:
        for g in range(n):
            rank = {p: r for r, p in enumerate(parent_order[g])}
            parents[g].sort(key=lambda pe: rank[pe[0]])
    parent_ptr = np.zeros(n + 1, dtype=np.int64)
    parent_ptr[1:] = np.cumsum([len(p) for p in parents])
    level = np.zeros(n, dtype=np.int64)
    for g in range(n):
        if parents[g]:
            level[g] = 1 + max(level[p] for p, _ in parents[g])
    return LatticeGraph(
        shape=shape or (n,),
        n_columns=n_columns,
        child_ptr=child_ptr,
        child_idx=child_idx,
        parent_ptr=parent_ptr,
        parent_idx=np.array([p for ps in parents for p, _ in ps], dtype=np.int64),
        parent_edge=np.array([e for ps in parents for _, e in ps], dtype=np.int64),
        column=np.asarray(column, dtype=np.int64),
        level=level,
    )


@st.composite
def any_dag(draw: st.DrawFn) -> tuple[list[list[int]], list[int], int, list[list[int]] | None]:
    """Random DAGs in topological order (repeated edges too) and, maybe, a parent order."""
    n = draw(st.integers(1, 12))
    children = [draw(st.lists(st.integers(g + 1, n - 1), max_size=4)) if g < n - 1 else [] for g in range(n)]
    column = [draw(st.integers(0, 2)) for _ in range(n)]
    if not draw(st.booleans()):
        return children, column, 3, None
    parents: list[list[int]] = [[] for _ in range(n)]
    for g, cs in enumerate(children):
        for c in cs:
            parents[c].append(g)
    # Every parent (once or twice), shuffled, plus grains that are not parents or not grains at
    # all (both ignored).
    order = [draw(st.permutations(ps + draw(st.lists(st.sampled_from(ps), max_size=2)) if ps else []))
             + draw(st.lists(st.integers(-2, n + 1), max_size=2)) for ps in parents]  # fmt: skip
    return children, column, 3, order


@settings(max_examples=150, deadline=None)
@given(dag=any_dag())
def test_from_children_equals_the_plain_builder_on_random_dags(dag) -> None:  # type: ignore[no-untyped-def]
    children, column, n_columns, order = dag
    g = LatticeGraph.from_children(children, column, n_columns, parent_order=order)
    expected = plain_from_children(children, column, n_columns, parent_order=order)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(g, name), getattr(expected, name), err_msg=name)


def padded(lists: list[list[int]]) -> np.ndarray:
    """The lists as one 2-D int array, each row padded with -1 (from_children's array form)."""
    out = np.full((len(lists), max(map(len, lists), default=0)), -1, dtype=np.int64)
    for g, row in enumerate(lists):
        out[g, : len(row)] = row
    return out


@settings(max_examples=100, deadline=None)
@given(dag=any_dag())
def test_from_children_reads_padded_arrays_as_the_lists(dag) -> None:  # type: ignore[no-untyped-def]
    children, column, n_columns, order = dag
    g = LatticeGraph.from_children(
        padded(children), column, n_columns, parent_order=None if order is None else padded(order)
    )
    expected = plain_from_children(children, column, n_columns, parent_order=order)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(g, name), getattr(expected, name), err_msg=name)


@pytest.mark.parametrize(
    "bad",
    [np.array([2, 2, -1]), np.array([[2.0], [2.0], [-1.0]])],
    ids=["1-d", "floats"],
)
def test_from_children_names_an_array_of_the_wrong_form(bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"children as an array must be 2-D integers .*N=3.*got shape"):
        LatticeGraph.from_children(bad, [0, 1, 0], 2)
    kids = np.array([[2], [2], [-1]])
    with pytest.raises(ValueError, match=r"parent_order as an array must be 2-D integers .*N=3"):
        LatticeGraph.from_children(kids, [0, 1, 0], 2, parent_order=bad)


@pytest.mark.parametrize(
    ("entry", "shown"),
    [(1.5, "1.5 (float)"), ("2", "'2' (str)"), (None, "None (NoneType)"),
     (2**64, f"{2**64} (int)"), ([2], "[2] (list)")],
)  # fmt: skip
def test_from_children_names_a_list_entry_that_is_no_grain_index(entry: object, shown: str) -> None:
    """Cast to int64, 1.5 and "2" would have become grain indices unnoticed."""
    with pytest.raises(ValueError, match=rf"^children holds {re.escape(shown)}: its entries must be grain"):
        LatticeGraph.from_children([[entry], [2], []], [0, 1, 0], 2)
    with pytest.raises(ValueError, match=rf"^parent_order holds {re.escape(shown)}: its entries must be"):
        LatticeGraph.from_children([[2], [2], []], [0, 1, 0], 2, parent_order=[[], [], [0, entry]])
    ok = LatticeGraph.from_children([[np.int32(2)], (2,), []], [0, 1, 0], 2, parent_order=[[], [], [1, 0]])
    assert ok.child_idx.tolist() == [2, 2] and ok.parent_idx.tolist() == [1, 0]


@settings(max_examples=60, deadline=None)
@given(dag=layered_children(max_levels=6, max_width=6))
def test_from_children_equals_the_plain_builder_on_layered_dags(dag) -> None:  # type: ignore[no-untyped-def]
    children, column, n_columns = dag
    g = LatticeGraph.from_children(children, column, n_columns)
    expected = plain_from_children(children, column, n_columns)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(g, name), getattr(expected, name), err_msg=name)


def test_from_children_names_a_parent_missing_from_the_parent_order() -> None:
    with pytest.raises(ValueError, match=r"parent_order\[2\] does not list parent 0"):
        LatticeGraph.from_children([[2], [2], []], [0, 1, 0], 2, parent_order=[[], [], [1]])
    with pytest.raises(ValueError, match="parent_order has 2 lists: it needs one per grain, N=3"):
        LatticeGraph.from_children([[2], [2], []], [0, 1, 0], 2, parent_order=[[], []])
    with pytest.raises(ValueError, match=r"children\[1\] contains 5: .* below N=3"):
        LatticeGraph.from_children([[2], [5], []], [0, 1, 0], 2)


def plain_graph_is_consistent(a: dict[str, np.ndarray], n_columns: int) -> bool:
    """The graph's rules, loop by loop (the oracle of LatticeGraph's one-pass check)."""
    n, e = len(a["column"]), len(a["child_idx"])
    for ptr in ("child_ptr", "parent_ptr"):
        p = a[ptr].tolist()
        if len(p) != n + 1 or p[0] != 0 or p[-1] != e or any(x > y for x, y in itertools.pairwise(p)):
            return False
    if len(a["parent_idx"]) != e or len(a["parent_edge"]) != e or len(a["level"]) != n:
        return False
    edges = {}  # edge -> (parent, child), from the child lists
    for g in range(n):
        for k in range(a["child_ptr"][g], a["child_ptr"][g + 1]):
            if not g < a["child_idx"][k] < n:
                return False
            edges[k] = (g, int(a["child_idx"][k]))
    slots = []  # (edge, parent, child), from the parent lists
    for c in range(n):
        for j in range(a["parent_ptr"][c], a["parent_ptr"][c + 1]):
            slots.append((int(a["parent_edge"][j]), int(a["parent_idx"][j]), c))
    if sorted(s[0] for s in slots) != list(range(e)):
        return False
    if any(edges[k] != (p, c) for k, p, c in slots):
        return False
    for c in range(n):
        parents = [int(p) for p in a["parent_idx"][a["parent_ptr"][c] : a["parent_ptr"][c + 1]]]
        if a["level"][c] != (1 + max(a["level"][p] for p in parents) if parents else 0):
            return False
    return all(0 <= x < n_columns for x in a["column"].tolist())


@settings(max_examples=300, deadline=None)
@given(dag=any_dag(), data=st.data())
def test_a_graph_with_one_entry_changed_is_refused_exactly_when_it_breaks_the_rules(dag, data) -> None:  # type: ignore[no-untyped-def]
    """The kernels index with these arrays unchecked: an out-of-range child or column was a segfault."""
    children, column, n_columns, order = dag
    g = LatticeGraph.from_children(children, column, n_columns, parent_order=order)
    arrays = {name: getattr(g, name).copy() for name in ARRAYS}
    name = data.draw(st.sampled_from([k for k in ARRAYS if arrays[k].size]))
    i = data.draw(st.integers(0, arrays[name].size - 1))
    arrays[name][i] = data.draw(st.integers(-2, g.n_grains + g.n_edges + 1))
    if plain_graph_is_consistent(arrays, n_columns):
        changed = LatticeGraph(shape=g.shape, n_columns=n_columns, **arrays)
        np.testing.assert_array_equal(getattr(changed, name), arrays[name])
    else:
        with pytest.raises(ValueError, match=r"^LatticeGraph [a-z_]+\[\d+\] = -?\d+: "):
            LatticeGraph(shape=g.shape, n_columns=n_columns, **arrays)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"column": [0, 1, 0, 1, 0, 7]}, r"column\[5\] = 7: piston segments are 0 \.\. n_columns-1 = 1"),
        ({"column": [0, -1, 0, 1, 0, 1]}, r"column\[1\] = -1"),
        ({"column": [0.0, 1.0, 0.0, 1.0, 0.0, 1.0]}, r"LatticeGraph column: an array of dtype float64"),
        ({"column": [[0, 1, 0, 1, 0, 1]]}, r"column: an array of dtype int64 and shape \(1, 6\)"),
        ({"n_columns": 0}, r"n_columns=0 is not allowed: it must be an integer >= 1"),
        ({"n_columns": 2.5}, r"n_columns=2\.5 is not allowed"),
        ({"n_columns": True}, r"n_columns=True is not allowed"),
        ({"shape": (2, 2)}, r"shape=\(2, 2\) is not allowed: .* product is the number of grains N = 6"),
        ({"shape": (3, 2.0)}, r"shape=\(3, 2\.0\) is not allowed"),
        ({"level": [0, 0, 1, 1, 2]}, r"level has 5 entries; it needs 6"),
        ({"child_idx": [2, 3, 2, 3, 4, 9, 4, 5]}, r"child_idx\[5\] = 9: a child must be numbered above"),
        ({"child_ptr": [0, 2, 4, 6, 8, 8, 9]}, r"child_ptr\[6\] = 9: CSR offsets must rise from 0 to E = 8"),
    ],
)
def test_a_graph_that_breaks_the_rules_is_refused_naming_the_entry(change: dict, message: str) -> None:
    g = LatticeGraph.from_children([[2, 3], [2, 3], [4, 5], [4, 5], [], []], [0, 1, 0, 1, 0, 1], 2)
    fields = {name: getattr(g, name) for name in ARRAYS}
    with pytest.raises(ValueError, match=message):
        LatticeGraph(**{"shape": g.shape, "n_columns": 2, **fields, **change})


def test_from_children_needs_one_column_per_grain() -> None:
    with pytest.raises(ValueError, match=r"column has shape \(4,\); it needs one entry per grain, shape \(3"):
        LatticeGraph.from_children([[2], [2], []], [0, 1, 0, 1], 2)
    with pytest.raises(ValueError, match=r"column has shape \(\)"):
        LatticeGraph.from_children([[2], [2], []], 0, 2)


@pytest.mark.parametrize(
    ("children", "message"),
    [
        (None, r"children=None is not allowed: it must be a list of lists of grain indices or a 2-D"),
        (5, r"children=5 is not allowed"),
        ([1, []], r"children\[0\] is 1 \(int\): each entry must be a list of grain indices"),
        (np.array([[2**64 - 1], [1]], dtype=np.uint64), rf"children holds {2**64 - 1}: .* below N=2"),
    ],
)
def test_from_children_names_children_of_the_wrong_form(children: object, message: str) -> None:
    """Before: a bare TypeError from len(), or 2**64 - 1 read as grain -1."""
    with pytest.raises(ValueError, match=message):
        LatticeGraph.from_children(children, [0, 0], 1)  # type: ignore[arg-type]
