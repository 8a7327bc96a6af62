"""The rotated square lattice against MODEL.md's neighbour rules, written out by hand."""

import numpy as np
import pytest

from granular_crack.lattice import LatticeGraph, RotatedSquareLattice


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
