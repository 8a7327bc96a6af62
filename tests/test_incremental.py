"""The incremental numba kernel against the reference backend, and its debug check."""

from __future__ import annotations

import attrs
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granular_crack._kernels import incremental
from granular_crack.components import build
from granular_crack.engine import initial_state, numba_backend, reference, simulate
from granular_crack.engine.trace import Limits
from granular_crack.lattice import ROTATED_SQUARE, Lattice, LatticeGraph, RotatedSquareLattice, RowStencil
from granular_crack.scene import Scene


def _run(scene: Scene, backend: str, **options: object) -> tuple[object, np.ndarray, np.ndarray]:
    """Run ``scene`` on one engine; return the trace, the crack times and the final field."""
    components = build(scene)
    state, stream = initial_state(scene, components)
    limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
    if backend == "reference":
        trace = reference.run(state, stream, components.crack, components.loading, limits)
    else:
        trace = numba_backend.run(state, stream, components.crack, components.loading, limits, **options)
    return trace, state.crack_time.copy(), state.stress.copy()


def _assert_same(scene: Scene, a: tuple, b: tuple) -> None:
    (ta, ca, sa), (tb, cb, sb) = a, b
    where = f"scene {scene!r}"
    assert ta.stop_reason == tb.stop_reason, where
    np.testing.assert_array_equal(ta.sizes, tb.sizes, err_msg=where)
    np.testing.assert_array_equal(ta.sweeps, tb.sweeps, err_msg=where)
    np.testing.assert_array_equal(ta.trigger, tb.trigger, err_msg=where)
    np.testing.assert_array_equal(ca, cb, err_msg=where)
    np.testing.assert_array_equal(ta.force, tb.force, err_msg=where)
    np.testing.assert_array_equal(ta.force_after, tb.force_after, err_msg=where)
    # Stronger than required: the kept field is the full recomputation, bit for bit.
    np.testing.assert_array_equal(sa, sb, err_msg=where)


def _random_scenes(count: int, seed: int = 20261212) -> list[Scene]:
    rng = np.random.default_rng(seed)
    scenes = []
    for j in range(count):
        width = int(rng.integers(3, 41))
        height = int(rng.integers(1, 41))
        alpha = float(rng.choice([0.0, 1.0, rng.random(), rng.random(), 0.9]))
        beta = float(rng.choice([0.0, 1.0, rng.random(), rng.random(), 0.25]))
        limit = None if width * height <= 400 else int(rng.integers(50, 300))
        scenes.append(Scene(width=width, height=height, alpha=alpha, beta=beta, seed=j, max_avalanches=limit))
    return scenes


EDGE_SCENES = [
    Scene(width=3, height=1, alpha=0.5, beta=0.5, seed=1),
    Scene(width=3, height=2, alpha=0.0, beta=1.0, seed=2),
    Scene(width=3, height=40, alpha=1e-3, beta=0.25, seed=3),  # f renormalised many times
    Scene(width=40, height=40, alpha=0.9, beta=0.0, seed=4, max_avalanches=200),  # ties
    # Stresses within ~1e-12 of each other: grains just inside tie_tol of the trigger.
    Scene(width=40, height=40, alpha=0.9, beta=1e-12, seed=1, max_avalanches=300),
    Scene(width=40, height=40, alpha=1.0, beta=0.25, seed=5, max_avalanches=100),
    Scene(width=40, height=40, alpha=0.0, beta=0.25, seed=6, max_avalanches=300),
    Scene(width=40, height=3, alpha=0.9, beta=1.0, seed=7),
    Scene(width=5, height=40, alpha=0.5, beta=0.0, seed=8),
    Scene(width=40, height=40, alpha=0.9, beta=0.25, seed=9, max_cracked_fraction=0.05),
    # Thresholds that are not a power of two (the division path) and one that is.
    Scene(width=30, height=30, alpha=0.8, beta=0.5, seed=10, threshold=0.7),
    Scene(width=30, height=30, alpha=0.8, beta=0.5, seed=10, threshold=4.0, tie_tol=1e-3),
    Scene(width=30, height=30, alpha=0.8, beta=0.5, seed=10, tie_tol=0.0),
]


@pytest.mark.parametrize("scene", EDGE_SCENES + _random_scenes(30), ids=repr)
def test_incremental_kernels_equal_reference(scene: Scene) -> None:
    expected = _run(scene, "reference")
    _assert_same(scene, _run(scene, "numba"), expected)
    # The band and generic graph kernels (used for other lattices of rows and for any DAG).
    _assert_same(scene, _run(scene, "numba", update="band"), expected)
    _assert_same(scene, _run(scene, "numba", update="graph"), expected)


@pytest.mark.parametrize("update", ["square", "band", "graph"])
def test_full_kernel_equals_incremental(update: str) -> None:
    scene = Scene(width=60, height=50, alpha=0.8, beta=0.4, seed=11, max_avalanches=400)
    _assert_same(scene, _run(scene, "numba", kernel="full"), _run(scene, "numba", update=update))


@pytest.mark.parametrize("update", ["square", "band", "graph"])
def test_incremental_recomputes_less_than_the_whole_field(update: str) -> None:
    scene = Scene(width=100, height=100, alpha=0.9, beta=0.25, seed=1, max_avalanches=300)
    counters: dict[str, int] = {}
    trace, _, _ = _run(scene, "numba", update=update, counters=counters)
    assert counters["sweeps"] == trace.sweeps.sum()
    assert 0 < counters["recomputed"] < 0.6 * counters["sweeps"] * scene.n_grains


def test_check_every_passes_on_a_correct_run() -> None:
    scene = Scene(width=30, height=30, alpha=0.7, beta=0.5, seed=3, check_every=1)
    result = simulate(scene)
    plain = simulate(Scene(width=30, height=30, alpha=0.7, beta=0.5, seed=3))
    np.testing.assert_array_equal(result.crack_time, plain.crack_time)
    assert result.stop_reason == "all_cracked"


@pytest.mark.parametrize("update", ["square", "band", "graph"])
def test_check_every_catches_a_corrupted_field(monkeypatch: pytest.MonkeyPatch, update: str) -> None:
    """A field that is off by one ulp in one grain, far from any crack, must be reported."""
    exact_field = numba_backend.initial_field

    def corrupted(graph, f, share, stress) -> None:  # type: ignore[no-untyped-def]
        exact_field(graph, f, share, stress)
        stress[-1] = np.nextafter(stress[-1], np.inf)

    monkeypatch.setattr(numba_backend, "initial_field", corrupted)
    scene = Scene(width=40, height=40, alpha=1.0, beta=0.25, seed=2, max_avalanches=5, check_every=1)
    components = build(scene)
    state, stream = initial_state(scene, components)
    limits = Limits(scene.max_avalanches, None)
    with pytest.raises(RuntimeError, match=f"grain {scene.n_grains - 1} has stress"):
        numba_backend.run(
            state, stream, components.crack, components.loading, limits, check_every=1, update=update
        )
    # Without the check nothing compares: the corrupted run goes to its end, unnoticed (the
    # ulp changes none of its avalanches; measured), so the error above is the check's doing.
    state, stream = initial_state(scene, components)
    trace = numba_backend.run(state, stream, components.crack, components.loading, limits, update=update)
    monkeypatch.setattr(numba_backend, "initial_field", exact_field)
    state, stream = initial_state(scene, components)
    clean = numba_backend.run(state, stream, components.crack, components.loading, limits, update=update)
    assert trace.stop_reason == "max_avalanches" and trace.force.shape == (scene.max_avalanches,)
    np.testing.assert_array_equal(trace.sizes, clean.sizes)


def test_check_every_is_validated() -> None:
    with pytest.raises(ValueError, match="check_every"):
        Scene(width=10, height=10, alpha=0.5, beta=0.5, check_every=0)
    with pytest.raises(ValueError, match="check_every"):
        Scene(width=10, height=10, alpha=0.5, beta=0.5, check_every=2.5)  # type: ignore[arg-type]


def test_row_kernel_is_used_for_the_rotated_square_lattice_only() -> None:
    graph = build(Scene(width=7, height=5, alpha=0.5, beta=0.5)).lattice.graph()
    assert numba_backend.rotated_square_width(graph) == 7
    from granular_crack.lattice.base import LatticeGraph

    chain = LatticeGraph.from_children([[1], [2], []], column=[0, 0, 0], n_columns=1)
    assert numba_backend.rotated_square_width(chain) == 0


def test_splits_other_than_q_and_one_minus_q_leave_the_square_rows() -> None:
    """The square rows store one q per grain; a split that is not exactly (q, 1 - q) must not use them
    (it runs on the band rows, which read every share), and ``update='square'`` is refused."""
    scene = Scene(width=20, height=20, alpha=0.8, beta=0.5, seed=12, max_avalanches=200)
    runs = []
    for backend in ("numba", "reference"):
        components = build(scene)
        state, stream = initial_state(scene, components)
        state.share[1 : 2 * scene.width : 2] *= 1.0 + 1e-6  # right shares of row 0 not 1 - q
        limits = Limits(scene.max_avalanches, None)
        engine = numba_backend.run if backend == "numba" else reference.run
        trace = engine(state, stream, components.crack, components.loading, limits)
        runs.append((trace, state.crack_time.copy(), state.stress.copy()))
    _assert_same(scene, runs[0], runs[1])
    state.share[1 : 2 * scene.width : 2] *= 1.0 + 1e-6
    with pytest.raises(ValueError, match="update='square' needs"):
        numba_backend.run(state, stream, components.crack, components.loading, limits, update="square")


_BLOCK_VALUES = st.one_of(
    st.floats(min_value=0.0, max_value=1e300),
    st.sampled_from([0.0, -0.0, 5e-324, 1.0, np.nextafter(1.0, 2.0), 1e-300, np.inf]),
    st.floats(max_value=-1e-300, min_value=-1e300),  # never in a field; must lose to 0 all the same
)


@settings(max_examples=80)
@given(
    values=st.lists(_BLOCK_VALUES, min_size=1, max_size=200),
    data=st.data(),
    dtype=st.sampled_from([np.float64, np.float32]),
    threshold=st.sampled_from([1.0, 0.25, 4.0, 0.7, None, "blocks"]),
)
def test_block_rescan_equals_a_plain_maximum(values, data, dtype, threshold) -> None:  # type: ignore[no-untyped-def]
    """refresh_blocks against NumPy: exact maxima with uniform thresholds (bit patterns, one product),
    upper bounds with thresholds per grain, which resolve_top makes exact where the largest is, and
    exact everywhere when asked (a load hook that reads every block)."""
    with np.errstate(over="ignore"):
        stress = np.array(values, dtype=dtype)
    n = stress.shape[0]
    size = 1 << incremental.BLOCK_SHIFT
    cracked = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    if threshold is None:  # thresholds that differ per grain
        thresholds = np.array(data.draw(st.lists(st.floats(0.1, 10.0), min_size=n, max_size=n)))
    elif threshold == "blocks":  # one threshold per block, not a power of two: exact, by division
        per_block = data.draw(st.lists(st.floats(0.1, 10.0), min_size=n, max_size=n))
        thresholds = np.array(per_block)[np.arange(n) // size]
    else:
        thresholds = np.full(n, threshold)
    inv = incremental.uniform_inverse(thresholds)
    nb, ns = incremental.n_blocks(n), incremental.n_supers(n)
    bmax, smax = np.full(nb, -1.0), np.full(ns, -1.0)
    bstale = np.ones(nb, dtype=np.uint8)
    stale = np.arange(nb, dtype=np.int64)
    bits = np.int32 if dtype is np.float32 else np.int64
    peek = np.zeros(1, dtype=dtype)
    tmin, tmax = incremental.block_threshold_bounds(thresholds)
    binexact = np.full(nb, 7, dtype=np.uint8)
    incremental.refresh_blocks(
        stress, thresholds, cracked, bmax, smax, bstale, stale, nb, np.zeros(ns, dtype=np.uint8), inv,
        stress.view(bits), peek, peek.view(bits), tmin, tmax, binexact, False,
    )  # fmt: skip
    with np.errstate(over="ignore"):
        ratio = np.where(cracked, 0.0, stress.astype(np.float64) / thresholds)
    expected = np.array([max(0.0, float(ratio[b * size : (b + 1) * size].max())) for b in range(nb)])
    assert not bstale.any()
    exact = binexact == 0
    assert set(binexact.tolist()) <= {0, 1}
    np.testing.assert_array_equal(bmax[exact], expected[exact])
    assert (bmax[~exact] >= expected[~exact]).all()  # bounds, and only with thresholds per grain
    if threshold is not None:
        assert exact.all()

    def supers_hold_their_blocks() -> None:
        for s in range(ns):
            assert smax[s] == max(
                0.0, bmax[s << incremental.SUPER_SHIFT : (s + 1) << incremental.SUPER_SHIFT].max()
            )

    supers_hold_their_blocks()
    incremental.resolve_top(stress, thresholds, cracked, bmax, smax, binexact)
    supers_hold_their_blocks()
    if bmax.max() > 0.0:  # what most_loaded() reads: the lowest block holding the largest value
        top = int(np.flatnonzero(bmax == bmax.max())[0])
        assert binexact[top] == 0 and bmax[top] == expected.max()
        assert top == int(np.flatnonzero(ratio == expected.max())[0]) // size  # its lowest grain's block
    # For a load hook that reads every block: all exact, by division.
    bstale[:], binexact[:] = 1, 7
    incremental.refresh_blocks(
        stress, thresholds, cracked, bmax, smax, bstale, stale, nb, np.zeros(ns, dtype=np.uint8), inv,
        stress.view(bits), peek, peek.view(bits), tmin, tmax, binexact, True,
    )  # fmt: skip
    np.testing.assert_array_equal(bmax, expected)
    assert not binexact.any()
    supers_hold_their_blocks()


def test_written_thresholds_widen_the_blocks_bounds_and_a_nan_stays() -> None:
    """thresholds_written keeps tmin / tmax bounds of every threshold of a block: lowered and raised
    by writes, and a NaN (not positive and finite: the block is then divided) is not replaced by a
    later finite write, which could leave tmin above a threshold not written since."""
    thresholds = np.array([1.0, 1.0, 0.3, 1.0] + [1.0] * 60)
    tmin, tmax = incremental.block_threshold_bounds(thresholds)
    assert tmin.tolist() == [0.3, 1.0] and tmax.tolist() == [1.0, 1.0]
    state_i, state_f = incremental.counters(0, 0, 1.0)

    def write(grain: int, value: float) -> None:
        thresholds[grain] = value
        grains = np.array([grain], dtype=np.int64)
        incremental.thresholds_written(grains, 1.0, 1.0, thresholds, tmin, tmax, 1.0, state_i, state_f)

    write(3, 0.2)
    write(40, 2.0)
    assert tmin.tolist() == [0.2, 1.0] and tmax.tolist() == [1.0, 2.0]
    write(0, np.nan)
    write(1, 0.5)  # finite, above grain 3's 0.2: tmin must not become 0.5
    assert np.isnan(tmin[0]) and tmin[1] == 1.0


def test_update_modes_are_validated() -> None:
    scene = Scene(width=10, height=10, alpha=0.5, beta=0.5, seed=1, max_avalanches=5)
    components = build(scene)
    state, stream = initial_state(scene, components)
    limits = Limits(5, None)
    with pytest.raises(ValueError, match="update='rows' is not allowed: update must be one of auto, square"):
        numba_backend.run(state, stream, components.crack, components.loading, limits, update="rows")
    assert numba_backend.band_reach(components.lattice.graph()).tolist() == [1, 0, 0, 1]


def test_band_reach_refuses_graphs_that_are_not_rows_of_cells() -> None:
    # Grain 0 loads grains 1 and 2 of the same "row" of a 1 x 3 shape: not a lattice of rows.
    graph = LatticeGraph.from_children([[1, 2], [], []], column=[0, 0, 0], n_columns=1, shape=(1, 3))
    assert numba_backend.band_reach(graph) is None
    # No shape at all (a DAG).
    assert numba_backend.band_reach(LatticeGraph.from_children([[1], []], column=[0, 0], n_columns=1)) is None


def test_row_updates_follow_the_declaration_not_the_arrays() -> None:
    """The paper's arrays without the declared stencil run on the graph update; with it, on the rows."""
    declared = RotatedSquareLattice(width=6, height=5).graph()
    assert declared.stencil == ROTATED_SQUARE
    assert numba_backend.rotated_square_width(declared) == 6
    fields = ("child_ptr", "child_idx", "parent_ptr", "parent_idx", "parent_edge", "column", "level")
    plain = LatticeGraph(shape=declared.shape, n_columns=6, **{k: getattr(declared, k) for k in fields})
    assert numba_backend.rotated_square_width(plain) == 0
    assert numba_backend.band_reach(plain) is None
    share = np.full(plain.n_edges, 0.5)
    has = np.diff(plain.child_ptr) > 0
    left = plain.child_ptr[:-1][has]
    assert numba_backend._choose_update("auto", plain, share, left, np.float64(1.0))[0] == 0
    assert numba_backend._choose_update("auto", declared, share, left, np.float64(1.0))[:2] == (6, False)
    with pytest.raises(ValueError, match="update='band' needs a lattice of rows that declares its stencil"):
        numba_backend._choose_update("band", plain, share, left, np.float64(1.0))
    # Another stencil on the same rows is a band lattice, not the square one.
    walls = LatticeGraph.from_rows(5, 6, RowStencil(even=(-1, 0), odd=(0, 1), periodic=False))
    assert numba_backend.rotated_square_width(walls) == 0
    assert numba_backend.band_reach(walls).tolist() == [1, 0, 0, 1]


@attrs.frozen(eq=False)
class _GivenGraph(Lattice):
    """A lattice that is just the graph it was given (any DAG, no stencil)."""

    name = "given-graph"
    scene_parameters = ()
    fixed: LatticeGraph

    def graph(self) -> LatticeGraph:
        return self.fixed


@st.composite
def _random_dag(draw: st.DrawFn) -> LatticeGraph:
    """Any DAG in topological order: edges may skip levels, grains may have no children."""
    n = draw(st.integers(2, 30))
    children = [sorted(set(draw(st.lists(st.integers(g + 1, n - 1), max_size=3)))) if g < n - 1 else []
                for g in range(n)]  # fmt: skip
    n_columns = draw(st.integers(1, 4))
    column = [draw(st.integers(0, n_columns - 1)) for _ in range(n)]
    return LatticeGraph.from_children(children, column=column, n_columns=n_columns)


_OFFSETS = st.lists(st.integers(-2, 2), min_size=1, max_size=4, unique=True).map(sorted)


@settings(max_examples=40, deadline=None)
@given(
    even=_OFFSETS, odd=_OFFSETS, periodic=st.booleans(), width=st.integers(5, 12),
    height=st.integers(2, 10), seed=st.integers(0, 2**31),
)  # fmt: skip
def test_float32_fields_stay_their_own_full_recomputation(
    even: list[int], odd: list[int], periodic: bool, width: int, height: int, seed: int
) -> None:
    """Rows of up to four parents a cell: every kernel sums a grain's parents in the field's
    precision and in parent-list order, so check_every (a float32 full recomputation) never
    differs. Before, the full recomputation summed in float64 and the band rows' vectorised passes
    in float32: three parents or more drifted (three-children)."""
    stencil = RowStencil(even=tuple(even), odd=tuple(odd), periodic=periodic)
    graph = LatticeGraph.from_rows(height, width, stencil)
    scene = Scene(width=3, height=1, alpha=0.9, beta=0.25, seed=seed, max_avalanches=60)
    components = attrs.evolve(build(scene), lattice=_GivenGraph(graph))
    for update in ("band", "graph"):
        state, stream = initial_state(scene, components)
        trace = numba_backend.run(state, stream, components.crack, components.loading, Limits(60, None),
                                  update=update, check_every=1, precision="float32")  # fmt: skip
        assert trace.stop_reason
        assert np.isfinite(state.stress).all()


@settings(max_examples=40, deadline=None)
@given(
    graph=_random_dag(),
    alpha=st.sampled_from([0.0, 0.5, 0.9, 1.0]),
    beta=st.sampled_from([0.0, 0.25, 1.0]),
    seed=st.integers(0, 2**31),
)
def test_graph_update_equals_reference_on_random_dags(graph: LatticeGraph, alpha: float, beta: float,
                                                      seed: int) -> None:  # fmt: skip
    scene = Scene(width=3, height=1, alpha=alpha, beta=beta, seed=seed, max_avalanches=60)
    components = attrs.evolve(build(scene), lattice=_GivenGraph(graph))
    runs = []
    for backend, update in (("reference", None), ("numba", "auto"), ("numba", "graph")):
        state, stream = initial_state(scene, components)
        limits = Limits(scene.max_avalanches, None)
        if backend == "reference":
            trace = reference.run(state, stream, components.crack, components.loading, limits)
        else:
            trace = numba_backend.run(state, stream, components.crack, components.loading, limits,
                                      update=update, check_every=1)  # fmt: skip
        runs.append((trace, state.crack_time.copy(), state.stress.copy()))
    _assert_same(scene, runs[1], runs[0])
    _assert_same(scene, runs[2], runs[0])


@given(
    candidates=st.sets(st.integers(0, 63)),
    pending=st.sets(st.integers(0, 63)),
    at_threshold=st.lists(st.booleans(), min_size=64, max_size=64),
    cracked=st.sets(st.integers(0, 63)),
)
def test_keep_pending_merges_the_pending_grains_still_at_threshold_in_grain_order(
    candidates: set[int], pending: set[int], at_threshold: list[bool], cracked: set[int]
) -> None:
    # The kernel merges instead of sorting (no sort compiled on the paths that need none);
    # the oracle: the union, sorted, of the candidates and the pending grains at threshold
    # that are intact (a plain-Python crack() may have marked a pending grain cracked).
    n = 64
    candidates = candidates - cracked
    stress = np.where(at_threshold, 1.0, 0.5)
    cand = np.zeros(n, dtype=np.int64)
    cand[: len(candidates)] = sorted(candidates)
    pend = np.zeros(n, dtype=np.int64)
    pend[: len(pending)] = sorted(pending)
    flag = np.zeros(n, dtype=np.uint8)
    is_cracked = np.zeros(n, dtype=np.bool_)
    is_cracked[list(cracked)] = True
    m = incremental.keep_pending(
        cand, len(candidates), pend, len(pending), flag, stress, np.ones(n), is_cracked, 1.0, 1.0
    )
    expected = sorted(candidates | {g for g in pending if at_threshold[g] and g not in cracked})
    assert cand[:m].tolist() == expected
    assert not flag.any()


@given(
    st.lists(st.integers(-(2**63), 2**63 - 1), max_size=12),
    st.integers(0, 12),
    st.integers(0, 12),
    st.integers(0, 12),
)
def test_rotate_moves_the_second_run_before_the_first(values: list[int], i: int, j: int, k: int) -> None:
    lo, mid, hi = sorted(min(x, len(values)) for x in (i, j, k))
    a = np.array(values, dtype=np.int64)
    incremental.rotate(a, lo, mid, hi)
    assert a.tolist() == values[:lo] + values[mid:hi] + values[lo:mid] + values[hi:]


def test_the_kernels_threshold_range_is_the_scenes() -> None:
    from granular_crack.scene import THRESHOLD_RANGE

    assert (incremental.THRESHOLD_LOW, incremental.THRESHOLD_HIGH) == THRESHOLD_RANGE
