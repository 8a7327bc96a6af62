"""The reference backend: plain NumPy, the whole field recomputed after every sweep.

Written to be read, and the oracle every faster backend is tested against.
It runs any components, compiled or not, through their Python methods.
"""

from __future__ import annotations

import contextlib
import itertools
from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

from granular_crack.crack.base import (
    CrackRule,
    checked_forces_and_shares,
    checked_grains,
    checked_mask,
    checked_scale_kept,
    checked_selection,
    checked_thresholds,
    selecting,
    wrote_the_pile,
)
from granular_crack.engine.state import (
    LOST_BELOW,
    RECORDED,
    RENORMALISE_BELOW,
    RENORMALISE_BY,
    PileState,
    Recorded,
    RecordedState,
    column_mean,
    forces_lost,
    renormalise,
)
from granular_crack.engine.stream import VariateStream
from granular_crack.engine.trace import Limits, Trace
from granular_crack.errors import ComponentError
from granular_crack.lattice.base import LatticeGraph
from granular_crack.loading.base import LoadingProtocol, checked_scale, checked_trigger


class LevelPlan:
    """Per-level gather tables of a lattice, for vectorised propagation.

    For level ``l``: ``grains[l]`` ``(n_l,)``, and ``parents[l]``,
    ``edges[l]``, ``valid[l]``, each ``(n_l, P)`` with ``P`` the largest number
    of parents, padded where a grain has fewer.

    Parameters
    ----------
    graph : LatticeGraph
        The lattice.
    """

    def __init__(self, graph: LatticeGraph) -> None:
        self.graph = graph
        order = np.argsort(graph.level, kind="stable")
        bounds = np.searchsorted(graph.level[order], np.arange(graph.level.max() + 2))
        counts = np.diff(graph.parent_ptr)
        width = int(counts.max()) if len(counts) else 0
        self.grains: list[NDArray[np.int64]] = []
        self.parents: list[NDArray[np.int64]] = []
        self.edges: list[NDArray[np.int64]] = []
        self.valid: list[NDArray[np.bool_]] = []
        for lo, hi in itertools.pairwise(bounds):
            grains = order[lo:hi]
            slot = np.arange(width)
            valid = slot[None, :] < counts[grains][:, None]
            pos = np.where(valid, graph.parent_ptr[grains][:, None] + slot[None, :], 0)
            self.grains.append(grains)
            self.parents.append(graph.parent_idx[pos] if graph.n_edges else pos)
            self.edges.append(graph.parent_edge[pos] if graph.n_edges else pos)
            self.valid.append(valid)

    def propagate(self, f: NDArray[np.float64], share: NDArray[np.float64]) -> NDArray[np.float64]:
        """The stress field from piston forces ``f`` and edge shares.

        Parameters
        ----------
        f : ndarray of float64, shape (L,)
            Force on each column's top grain.
        share : ndarray of float64, shape (E,)
            Share of its parent's load per edge.

        Returns
        -------
        ndarray of float64, shape (N,)
            The stress of every grain.
        """
        g = self.graph
        stress = np.empty(g.n_grains, dtype=np.float64)
        top = self.grains[0]
        stress[top] = f[g.column[top]]
        for grains, parents, edges, valid in zip(
            self.grains[1:], self.parents[1:], self.edges[1:], self.valid[1:], strict=True
        ):
            total = np.zeros(len(grains))
            for j in range(parents.shape[1]):
                total = total + np.where(valid[:, j], share[edges[:, j]] * stress[parents[:, j]], 0.0)
            stress[grains] = total
        return stress


def run(
    state: PileState,
    stream: VariateStream,
    crack: CrackRule,
    loading: LoadingProtocol,
    limits: Limits,
    *,
    start: int = 0,
    trace: Trace | None = None,
    info: dict[str, str] | None = None,
) -> Trace:
    """Run avalanches until a stop rule fires.

    Parameters
    ----------
    state : PileState
        The pile, changed in place.
    stream : VariateStream
        The transfer rule's variates.
    crack : CrackRule
        The crack rule.
    loading : LoadingProtocol
        The loading protocol.
    limits : Limits
        The stop rule.
    start : int, optional
        Avalanches already done (their rows in ``trace``, which a resumed run
        passes in); numbering goes on from ``start + 1``.
    trace : Trace or None, optional
        The trace to go on filling; default a new one.
    info : dict of str to str or None, optional
        If given, gets ``"update"``, the field update used (``"full"``).

    Returns
    -------
    Trace
        The per-avalanche trace.
    """
    if info is not None:
        info["update"] = "full"
    plan = LevelPlan(state.graph)
    n = state.graph.n_grains
    trace = Trace.empty(limits.capacity(n)) if trace is None else trace
    _set_stress(state, plan.propagate(state.f, state.share))
    t = start
    while True:
        reason = limits.reason(t, int(state.cracked.sum()), n)
        # A compiled rule's range test runs here too, the kernels' stop rule (full.stop_code) with
        # the alpha they read: a load_lost() of its own is asked at the end, as on the compiled engine.
        if not reason and crack.compiled_crack and forces_lost(state.f, float(getattr(crack, "alpha", 1.0))):
            reason = "precision_limit"
        if reason:
            break
        trigger = checked_trigger(loading, loading.load(state), state.cracked)
        if trigger >= 0:
            state.scale = checked_scale(loading, state.scale)
        # Then what it wrote, as the kernels check it; every entry: this backend cannot see which.
        checked_forces_and_shares(f"loading protocol {loading.name!r}: load()", state.f, state.share)
        checked_thresholds(f"loading protocol {loading.name!r}: load()", state.thresholds, None)
        # The field is a function of f and the shares: a protocol that changed f (or wrote the
        # field itself) gets it recomputed, so every sweep reads the field of the state it left.
        _set_stress(state, plan.propagate(state.f, state.share))
        if trigger < 0:
            reason = "no_load"
            break
        t += 1
        force = state.scale * column_mean(state.f)
        scale = state.scale
        with _reading_only(crack, state, stream) as view:
            at = checked_mask(crack, crack.at_threshold(view), n)
        checked_scale_kept(crack, "at_threshold", scale, view.scale)
        size = sweeps = 0
        # The trigger is at threshold by construction, rounding aside: it cracks in the first sweep.
        at_threshold = checked_grains(crack, at, state.cracked, trigger)
        while at_threshold.size:
            with _reading_only(crack, state, stream) as view, selecting(crack):
                chosen = crack.select(view, at_threshold, stream)
            grains = checked_selection(crack, chosen, at_threshold)
            checked_scale_kept(crack, "select", scale, view.scale)
            state.cracked[grains] = True
            if state.crack_time.size:  # empty: the scene keeps no crack map
                state.crack_time[grains] = t
            crack.crack(state, grains, stream)
            checked_scale_kept(crack, "crack", scale, state.scale)
            checked_forces_and_shares(f"crack rule {crack.name!r}: crack()", state.f, state.share)
            checked_thresholds(f"crack rule {crack.name!r}: crack()", state.thresholds, None)
            size += len(grains)
            sweeps += 1
            _set_stress(state, plan.propagate(state.f, state.share))
            with _reading_only(crack, state, stream) as view:
                at = checked_mask(crack, crack.at_threshold(view), n)
            checked_scale_kept(crack, "at_threshold", scale, view.scale)
            at_threshold = checked_grains(crack, at, state.cracked)
        force_after = state.scale * column_mean(state.f)
        trace.record(
            t, force=force, force_after=force_after, sizes=size, sweeps=sweeps,
            cracked_fraction=state.cracked.sum() / n, trigger=trigger,
        )  # fmt: skip
        if renormalise(state.f, RENORMALISE_BELOW, RENORMALISE_BY, LOST_BELOW):
            _set_stress(state, plan.propagate(state.f, state.share))
    return trace.finish(t, reason)


def _set_stress(state: PileState, stress: NDArray[np.float64]) -> None:
    """Replace the state's field by the one just recomputed (no copy, unlike a component's assignment)."""
    object.__setattr__(state, "stress", stress)


def stress_field(
    graph: LatticeGraph, f: NDArray[np.float64], share: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The stress field of ``f`` and ``share`` on ``graph``.

    Parameters
    ----------
    graph : LatticeGraph
        The lattice.
    f : ndarray of float64, shape (L,)
        Force on each column's top grain.
    share : ndarray of float64, shape (E,)
        Share of its parent's load per edge.

    Returns
    -------
    ndarray of float64, shape (N,)
        The stress of every grain.
    """
    return LevelPlan(graph).propagate(f, share)


@contextlib.contextmanager
def _reading_only(crack: CrackRule, state: PileState, stream: VariateStream) -> Iterator[RecordedState]:
    """A view of the pile for a rule's ``at_threshold()`` or ``select()``, the writes to it refused after.

    The view is the compiled engine's own kind (:class:`RecordedState`: the
    state's arrays, which note the entries written), so that both backends see
    the same writes, an assignment of an array to itself being none, and raise
    the same :func:`~granular_crack.crack.base.wrote_the_pile` naming the array.
    A change made around the recording (``np.asarray(state.f)[0] = 1``), which
    the compiled engine cannot see, is found by comparing the arrays with
    copies taken before. Before, this backend let the test write, then refused
    by read-only flags and identity with other messages.
    """
    # And what the compiled engine cannot see (a write through np.asarray(state.f) or a plain
    # view), by comparison: this backend is where such a test is caught, naming the array.
    before = {name: getattr(state, name).copy() for name in RECORDED}
    view = RecordedState(state, stream)
    yield view
    for name in RECORDED:
        array = getattr(view, name)
        if isinstance(array, Recorded) and array.written():
            raise wrote_the_pile(crack, name)
    for name, kept in before.items():
        now = getattr(state, name)
        if not np.array_equal(now, kept, equal_nan=now.dtype.kind == "f"):
            raise ComponentError(
                f"crack rule {crack.name!r}: at_threshold() or select() changed the pile's {name} "
                f"without writing through state.{name} (through np.asarray or a plain view of it, which "
                "the compiled engine does not see); the threshold test only reads the pile"
            )
