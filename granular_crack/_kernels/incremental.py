"""Incremental kernels: after a sweep, recompute only the grains whose inputs changed.

A sweep changes two kinds of input: ``f`` of each cracked grain's column
(which loads that column's top grains) and the shares of each cracked
grain's parents (which load those parents' children). Those grains are
marked dirty and recomputed in grain (topological) order; a grain's children
are marked only when its new value differs from its old one. Every grain is
recomputed with exactly the expression of :func:`full.propagate`, from
parents that are already up to date, so the field stays bit-identical to a
full recomputation: the update stops where rounding has absorbed the change.
(A rerouted share is a dipole that dies out a few random-walk widths below
its source; ``f -> alpha f`` is a 1 - alpha change of a whole column's load
that reaches the bottom, in a cone about 8 random-walk widths across.)

Two update kernels: :func:`recompute_rows` for the rotated square lattice
(one dirty arc per row, a vectorised loop) and :func:`recompute` for any
other lattice (dirty flags and per-segment ranges, in grain order).

Thresholds are checked only on recomputed intact grains whose stress went
up (an unchanged or lower grain was below threshold in the previous sweep,
unless a one-grain sweep of the ``sequential`` or ``random`` schedule left it
at threshold: those are kept and tested again, :func:`keep_pending`).
The loading step reads the largest intact ``stress / threshold`` from a
two-level max structure (blocks of ``2**BLOCK_SHIFT`` grains, superblocks of
``2**SUPER_SHIFT`` blocks); blocks touched in an avalanche are marked stale
and rescanned once, just before the next loading. Ties go to the lowest
grain, as in the full kernel's ``r > peak`` scan.
"""

from __future__ import annotations

import types
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from granular_crack._kernels import aot, full
from granular_crack._kernels.compilation import tolerate_cache_failures
from granular_crack._kernels.full import (
    BLOCK_SHIFT,
    LOST_BELOW,
    PARALLEL,
    RENORMALISE_BY,
    SUPER_SHIFT,
    close_avalanche,
    open_avalanche,
    pick,
    propagate,
    renormalise,
    reroute,
    stop_code,
    top_block,
)
from granular_crack._kernels.hookcall import call_crack_hook, call_load_hook

# Kernel return codes: 0..3 index trace.STOP_REASONS.
NEED_VARIATES = -1  # refill the variate buffer (state_i[I_NEED] of them) and call again
NEED_LOAD = -4  # a plain-Python loading protocol's turn: set state_f[0], state_i[I_TRIGGER], the changes
NEED_CRACK = -5  # a plain-Python crack() on candidates[:state_i[I_M]] (marked cracked); then the changes
NEED_TEST = -7  # a plain-Python at_threshold() and select(): put the grains that crack in candidates
NEED_TRACE = -8  # the record is full (a rule that heals grains): grow inputs.record and call again
BAD_WRITE = -9  # a component wrote a threshold outside the range below, or a bad force or share
#: scene.THRESHOLD_RANGE (a test keeps them equal): beyond it float64 loads overflow or underflow.
THRESHOLD_LOW, THRESHOLD_HIGH = 1e-300, 1e300
#: A column force or a share must be in [0, F_HIGH]: finite and not negative (NaN fails both tests).
F_HIGH = float(np.finfo(np.float64).max)
BAD_LOAD = -6  # a load hook returned a trigger that is not an intact grain (state_i[I_BAD]) or a bad scale
CHECK_STRESS = -2  # debug check: stress of grain state_i[I_BAD] differs (state_f[1] kept, [2] fresh)
CHECK_BLOCK = -3  # debug check: block max of block state_i[I_BAD] is wrong (state_f[1], [2])

# Layout of the integer state vector, kept between kernel calls.
(
    I_T,
    I_PHASE,
    I_TRIGGER,
    I_POS,
    I_CRACKED,
    I_SIZE,
    I_SWEEPS,
    I_NEED,
    I_M,
    I_NSTALE,
    I_RECOMPUTED,
    I_ALL_SWEEPS,
    I_BAD,
    I_RESCANNED,
    I_SCANNED,
    I_LAST_FULL,
    I_CH_STRESS,
    I_CH_CRACKED,
    I_BAND,
    I_LO,
    I_HI,
    I_NO_INV,
    I_BAD_WRITE,
) = range(23)
N_STATE_I = 23
# Float state: scale, the two values a failed check reports, the scale the run resumed from,
# and a lower bound of every ``thresholds[g] * limit_factor`` (0 until the first call sets it).
N_STATE_F = 5
F_LIM = 4
# Phases: between avalanches; candidates of the next sweep collected, not yet cracked.
PH_LOAD, PH_APPLY = 0, 1
# Waiting for a plain-Python load(), crack() or at_threshold(): the kernel resumes in these phases.
PH_PY_LOAD, PH_PY_CRACK, PH_PY_TEST = 2, 3, 4
# full.open_avalanche, close_avalanche and stop_code read this layout through full's names.
assert (I_T, I_PHASE, I_TRIGGER, I_CRACKED, I_SIZE, I_SWEEPS, PH_LOAD) == (
    full.I_T, full.I_PHASE, full.I_TRIGGER, full.I_CRACKED, full.I_SIZE, full.I_SWEEPS, full.PH_LOAD,
)  # fmt: skip

# Which paths a copy of the kernels compiles (see :func:`_copy`): numba drops a branch on a
# global constant before typing, so a copy without a path never compiles its code. This
# module's own ``run`` and ``recompute_rows`` compile every path; the copies ``RUNS[...]``
# one row update each (``RUNS["switch"]`` both) and no plain-Python events.
ROWS = "both"  # the row update compiled: "square", "band", "both" (chosen per call), "none", or
# "switch" (the square and band copies, recompute_rows_square and recompute_rows_band, chosen per call)
EXTRAS = True  # plain-Python loading and crack events, and the check_every debug check

SEG_SHIFT = 6
NO_GRAIN = np.iinfo(np.int64).max

# A float32 field underflows below ~1e-38: its piston is renormalised far sooner.
RENORMALISE_BY_32 = 2.0**32
RENORMALISE_BELOW_32 = 2.0**-32
# ... and its precision is lost below float32's smallest normal number (see engine.state.LOST_BELOW).
LOST_BELOW_32 = float(np.finfo(np.float32).tiny)
# First-sweep candidates are searched in blocks whose max ratio reaches
# peak * (1 - tie_tol) * (1 - MARGIN): far wider than the few ulps by which
# ``scale * stress >= threshold * (1 - tie_tol)`` can differ from it.
MARGIN = 1e-9
TINY = 1e-290


def uniform_inverse(thresholds: np.ndarray) -> float:
    """``1 / t`` if every threshold is the same power of two ``t`` (then exact), else 0."""
    if thresholds.shape[0] == 0:
        return 0.0
    t = float(thresholds[0])
    mantissa, exponent = np.frexp(t)
    if mantissa != 0.5 or abs(int(exponent)) > 1000 or not (thresholds == t).all():
        return 0.0
    return 1.0 / t


def n_blocks(n: int) -> int:
    """Number of blocks of ``n`` grains."""
    return (n + (1 << BLOCK_SHIFT) - 1) >> BLOCK_SHIFT


def n_segments(n: int) -> int:
    """Number of dirty-tracking segments of ``n`` grains."""
    return (n + (1 << SEG_SHIFT) - 1) >> SEG_SHIFT


def n_supers(n: int) -> int:
    """Number of superblocks of ``n`` grains."""
    nb = n_blocks(n)
    return (nb + (1 << SUPER_SHIFT) - 1) >> SUPER_SHIFT


class Blocks(NamedTuple):
    """The max structure of ``stress / threshold`` over a pile's intact grains (:func:`blocks`)."""

    bmax: np.ndarray  # (n_blocks,) float64: max ratio per block of 2**BLOCK_SHIFT grains
    smax: np.ndarray  # (n_supers,) float64: max of bmax per superblock of 2**SUPER_SHIFT blocks
    bstale: np.ndarray  # (n_blocks,) uint8: block listed in ``stale``, to be rescanned


def blocks(stress: np.ndarray, thresholds: np.ndarray, cracked: np.ndarray, inv: float) -> Blocks:
    """The max structure of a pile's field, built (``inv`` as in :func:`block_max`)."""
    nb = n_blocks(stress.shape[0])
    out = Blocks(
        np.zeros(nb, dtype=np.float64), np.zeros(n_supers(stress.shape[0]), dtype=np.float64),
        np.zeros(nb, dtype=np.uint8),
    )  # fmt: skip
    args = (stress, thresholds, cracked, out.bmax, out.smax, out.bstale, inv)
    aot.pick("build_blocks", build_blocks, args)(*args)
    return out


class Work(NamedTuple):
    """The kernel's own work tables for one run (:func:`work`), part of :class:`Inputs`."""

    candidates: np.ndarray  # (N,) int64: grains at threshold found, in grain order
    dirty: np.ndarray  # (N,) uint8: the graph update's marks
    seg_lo: np.ndarray  # (n_segments,) int64: lowest marked grain per segment (NO_GRAIN: none)
    seg_hi: np.ndarray  # (n_segments,) int64: highest marked grain per segment (-1: none)
    bounds: np.ndarray  # (2,) int64: the range of segments holding marks
    bmax: np.ndarray  # Blocks.bmax
    smax: np.ndarray  # Blocks.smax
    bstale: np.ndarray  # Blocks.bstale
    stale: np.ndarray  # (n_blocks,) int64: the blocks to rescan
    sstale: np.ndarray  # (n_supers,) uint8: superblocks to refresh
    scratch: np.ndarray  # (N,) of the field's dtype, or (0,): the debug check's recomputation
    row_lo: np.ndarray  # (N // width,) int64: first changed grain per row (row updates)
    row_n: np.ndarray  # (N // width,) int64: number of changed grains per row
    tmp: np.ndarray  # (width,) of the field's dtype: one row's new stresses
    stress_bits: np.ndarray  # the field viewed as integers of its width (refresh_blocks)
    peek: np.ndarray  # (1,) of the field's dtype, and ...
    peek_bits: np.ndarray  # ... viewed as an integer (refresh_blocks)
    pending: np.ndarray  # (N,) int64, or (0,) for the parallel update order (keep_pending)
    flag: np.ndarray  # (N,) uint8, likewise
    tmin: np.ndarray  # (n_blocks,) float64: at most every threshold of the block (lowered on writes)
    tmax: np.ndarray  # (n_blocks,) float64: at least every threshold of the block (raised on writes)
    binexact: np.ndarray  # (n_blocks,) uint8: bmax is only an upper bound (refresh_blocks, resolve_top)


class Lattice(NamedTuple):
    """The lattice (``lattice.base.LatticeGraph``'s arrays, int64) and its parentless grains."""

    child_ptr: np.ndarray  # (N + 1,)
    child_idx: np.ndarray  # (E,)
    parent_ptr: np.ndarray  # (N + 1,)
    parent_idx: np.ndarray  # (E,)
    parent_edge: np.ndarray  # (E,)
    column: np.ndarray  # (N,)
    top_ptr: np.ndarray  # (L + 1,): the parentless grains of each column, CSR over columns
    top_idx: np.ndarray  # (n_top,)


class Field(NamedTuple):
    """The pile the kernel changes in place: the run's own arrays."""

    f: np.ndarray  # (L,) float64: piston force per column, reduced units
    share: np.ndarray  # (E,) float64 or float32: share of its parent's load per edge
    stress: np.ndarray  # (N,) float64 or float32: reduced stress
    thresholds: np.ndarray  # (N,) float64
    cracked: np.ndarray  # (N,) bool
    crack_time: np.ndarray  # (N,) int64, or (0,) without a crack map


class Settings(NamedTuple):
    """The run's numbers: the rule's, the limits, the knobs and the update's (see :func:`run`)."""

    alpha: float
    tie_tol: float
    max_avalanches: int
    max_fraction: float
    check_every: int
    tolerance: float
    recompute_every: int
    thr_ref: float
    force_step: float
    width: int
    inv: float
    one: Any  # 1.0 in the field's dtype
    renorm_below: float
    renorm_by: float
    band: bool
    reach: np.ndarray  # int64: the band stencil's layout (recompute_rows)
    schedule: int
    key: np.uint64
    py_load: bool
    py_crack: bool
    py_test: bool  # a plain-Python at_threshold() and select() choose each sweep's grains (NEED_TEST)
    exact_blocks: bool  # a compiled load hook reads every block's max: refresh_blocks keeps all exact


class Progress(NamedTuple):
    """Where the run stands: the variates it reads and its counters (``I_*``, ``F_*`` slots)."""

    variates: np.ndarray  # (B,) float64: the transfer rule's variates
    state_i: np.ndarray  # (N_STATE_I,) int64
    state_f: np.ndarray  # (N_STATE_F,) float64


class Record(NamedTuple):
    """Per-avalanche outputs (``engine.trace.Trace``'s arrays), written at ``state_i[I_T]``."""

    force: np.ndarray
    force_after: np.ndarray
    sizes: np.ndarray
    sweeps: np.ndarray
    cracked_fraction: np.ndarray
    trigger: np.ndarray


class Shares(NamedTuple):
    """The shares in the layouts the row and graph updates read (see :func:`run`)."""

    q: np.ndarray  # (N,) or (0,): each grain's share to its left child (square rows)
    in_share: np.ndarray  # by parent slot (band rows) or in parent-list order (graph)
    edge_pos: np.ndarray  # (E,) int64: in_share[edge_pos[e]] is share[e]
    edge_parent: np.ndarray  # (E,) int64: each edge's parent


class Changes(NamedTuple):
    """What a plain-Python component wrote since the last call (int64 indices, see :func:`run`)."""

    cols: np.ndarray
    edges: np.ndarray
    grains: np.ndarray
    cracked: np.ndarray


class Hooks(NamedTuple):
    """The compiled components' hooks: addresses (0: none), parameters, and their ``Pile``/``Log``."""

    crack_hook: int
    crack_params: np.ndarray
    load_hook: int
    load_params: np.ndarray
    pile: Any  # granular_crack.hooks.Pile
    log: Any  # granular_crack.hooks.Log


class Inputs(NamedTuple):
    """Everything :func:`run` takes, as one bundle."""

    lattice: Lattice
    field: Field
    settings: Settings
    progress: Progress
    record: Record
    work: Work
    shares: Shares
    changes: Changes
    hooks: Hooks


def work(
    stress: np.ndarray, thresholds: np.ndarray, cracked: np.ndarray, inv: float, check: bool,
    width: int, one_by_one: bool,
) -> Work:  # fmt: skip
    """The work tables of a run on this field, its max structure built.

    Parameters
    ----------
    stress : ndarray of float64 or float32, shape (N,)
        The field the kernel keeps (its dtype is the scratch's).
    thresholds : ndarray of float64, shape (N,)
        The grains' thresholds.
    cracked : ndarray of bool, shape (N,)
        The cracked grains.
    inv : float
        As in :func:`block_max`.
    check : bool
        Whether the run checks its field (``check_every``): the scratch gets ``N`` entries.
    width : int
        The width of the lattice's rows, or 0 (the graph update: no row tables).
    one_by_one : bool
        Whether the update order cracks one grain per sweep (``sequential``, ``random``).

    Returns
    -------
    Work
        The tables.
    """
    n = stress.shape[0]
    n_seg = n_segments(n)
    n_rows = n // width if width else 0
    pend = n if one_by_one else 0
    # Integer views of the field's own width, for the vectorised block maxima.
    bits = np.int32 if stress.dtype == np.float32 else np.int64
    peek = np.zeros(1, dtype=stress.dtype)
    b = blocks(stress, thresholds, cracked, inv)
    tmin, tmax = block_threshold_bounds(thresholds)
    return Work(
        np.empty(n, dtype=np.int64), np.zeros(n, dtype=np.uint8),
        np.full(n_seg, NO_GRAIN, dtype=np.int64), np.full(n_seg, -1, dtype=np.int64),
        np.array([NO_GRAIN, -1], dtype=np.int64), b.bmax, b.smax, b.bstale,
        np.empty(b.bmax.shape[0], dtype=np.int64), np.zeros(n_supers(n), dtype=np.uint8),
        np.empty(n if check else 0, dtype=stress.dtype),
        np.zeros(n_rows, dtype=np.int64), np.zeros(n_rows, dtype=np.int64),
        np.empty(width, dtype=stress.dtype), stress.view(bits), peek, peek.view(bits),
        np.empty(pend, dtype=np.int64), np.zeros(pend, dtype=np.uint8), tmin, tmax,
        np.zeros(b.bmax.shape[0], dtype=np.uint8),
    )  # fmt: skip


def block_threshold_bounds(thresholds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(tmin, tmax)``, shape ``(n_blocks,)``: each block's lowest and highest threshold."""
    n = thresholds.shape[0]
    if n == 0:
        return np.zeros(0), np.zeros(0)
    starts = np.arange(0, n, 1 << BLOCK_SHIFT)
    t = np.asarray(thresholds, dtype=np.float64)
    return np.minimum.reduceat(t, starts), np.maximum.reduceat(t, starts)


def counters(start: int, n_cracked: int, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """``(state_i, state_f)`` of a run resumed after ``start`` avalanches (0: a fresh run).

    ``n_cracked`` grains are cracked already and ``scale`` is the pile's
    last scale (``state_f[3]``, which the first loading step starts from).
    """
    state_i = np.zeros(N_STATE_I, dtype=np.int64)
    state_i[I_T] = start
    state_i[I_CRACKED] = n_cracked
    state_f = np.zeros(N_STATE_F, dtype=np.float64)
    state_f[3] = scale
    return state_i, state_f


@njit(cache=True, nogil=True, inline="always")
def block_max(b, stress, thresholds, cracked, inv):
    """Largest ``stress / threshold`` over the intact grains of block ``b`` (0 if none).

    ``inv > 0`` says every threshold is the same power of two ``1 / inv``, so
    that ``stress * inv`` is exactly ``stress / threshold`` and no division is needed.
    """
    lo = b << BLOCK_SHIFT
    hi = min(lo + (1 << BLOCK_SHIFT), stress.shape[0])
    m = 0.0
    if lo < 0:
        return m
    if inv > 0.0:
        for k in range(hi - lo):
            r = 0.0 if cracked[lo + k] else stress[lo + k] * inv
            m = r if r > m else m
        return m
    for k in range(hi - lo):
        if not cracked[lo + k]:
            r = stress[lo + k] / thresholds[lo + k]
            if r > m:
                m = r
    return m


@njit(cache=True, nogil=True, inline="always")
def super_max(s, bmax):
    lo = s << SUPER_SHIFT
    hi = min(lo + (1 << SUPER_SHIFT), bmax.shape[0])
    m = 0.0
    for b in range(lo, hi):
        if bmax[b] > m:
            m = bmax[b]
    return m


@njit(cache=True, nogil=True)
def build_blocks(stress, thresholds, cracked, bmax, smax, bstale, inv):
    """Rebuild the whole max structure from the field."""
    for b in range(bmax.shape[0]):
        bmax[b] = block_max(b, stress, thresholds, cracked, inv)
        bstale[b] = 0
    for s in range(smax.shape[0]):
        smax[s] = super_max(s, bmax)


# error_model="numpy": thresholds are positive, and without numba's zero-division check
# (error_model "python") the division of the per-grain path vectorises.
@njit(cache=True, nogil=True, error_model="numpy")
def refresh_blocks(
    stress, thresholds, cracked, bmax, smax, bstale, stale, n_stale, sstale, inv, stress_bits, peek,
    peek_bits, tmin, tmax, binexact, exact,
):  # fmt: skip
    """Rescan the ``n_stale`` blocks listed in ``stale`` and their superblocks.

    The same maxima as :func:`block_max`, written out for speed: an inlined
    helper taking arrays still costs atomic refcount updates per call, here
    per block; and a float max does not vectorise (numba's ``r if r > m
    else m`` is a dependency chain of scalar compares, 4 cycles a grain).
    With uniform thresholds (``inv > 0``) the max is taken over the bit
    patterns instead: ``stress_bits`` is ``stress`` viewed as signed integers
    of its width, and integer maxima vectorise. Non-negative floats (the
    field is never negative) order as their bits do; negative ones, -0.0
    included, have negative bits and lose to the starting 0 in both forms, so
    the two agree for every value but NaN. ``max(stress) * inv`` equals
    ``max(stress * inv)`` because rounding a product is monotone. ``peek``
    (one element, the field's dtype) and ``peek_bits`` (its integer view)
    turn the bits back into a float.

    With thresholds per grain (``inv == 0``) a block's exact max would take a
    division per grain, and reading the thresholds, which the update has not
    brought into cache: most of what such a run costs more than the
    built-in one. The block keeps instead its largest stress divided by
    ``tmin[b]``, at most every threshold of the block: an upper bound of
    every ratio in it, bit for bit, as rounding is monotone, and exact where
    ``tmin[b] == tmax[b]`` (every threshold of the block the same). A bound
    is flagged in ``binexact``; :func:`resolve_top` makes the blocks that
    reach the largest value exact before a loading step reads it. With
    ``exact`` (a load hook that reads every block's max), and where ``tmin``
    is not positive and finite, every grain is divided instead.
    """
    n = stress.shape[0]
    ratio = np.empty(1 << BLOCK_SHIFT, dtype=np.float64)
    ratio_bits = ratio.view(np.int64)
    for i in range(n_stale):
        b = stale[i]
        lo = b << BLOCK_SHIFT
        hi = min(lo + (1 << BLOCK_SHIFT), n)
        m = 0.0
        inexact = 0
        if lo >= 0:
            low = tmin[b]
            if inv > 0.0 or (not exact and low > 0.0 and low < np.inf):
                mb = 0
                for k in range(hi - lo):
                    x = stress_bits[lo + k]
                    r = 0 if cracked[lo + k] else x
                    mb = r if r > mb else mb
                peek_bits[0] = mb
                if inv > 0.0:
                    m = peek[0] * inv
                else:
                    m = peek[0] / low
                    inexact = 0 if low == tmax[b] else 1
            else:
                # The ratios into a buffer (a vectorised division), then their maximum over
                # the bits, as above: ratios are never negative.
                for k in range(hi - lo):
                    x = stress[lo + k] / thresholds[lo + k]  # loaded unconditionally: a select, no branch
                    ratio[k] = 0.0 if cracked[lo + k] else x
                mb = 0
                for k in range(hi - lo):
                    x = ratio_bits[k]
                    mb = x if x > mb else mb
                ratio_bits[0] = mb
                m = ratio[0]
        bmax[b] = m
        binexact[b] = inexact
        bstale[b] = 0
        sstale[b >> SUPER_SHIFT] = 1
    n_b = bmax.shape[0]
    for i in range(n_stale):
        s = stale[i] >> SUPER_SHIFT
        if sstale[s]:
            lo = s << SUPER_SHIFT
            hi = min(lo + (1 << SUPER_SHIFT), n_b)
            m = 0.0
            if lo >= 0:
                for k in range(hi - lo):
                    v = bmax[lo + k]
                    m = v if v > m else m
            smax[s] = m
            sstale[s] = 0


@njit(cache=True, nogil=True)
def _exact_block(b, stress, thresholds, cracked, bmax, smax, binexact):
    """Rescan block ``b`` by division (its exact max) and refresh its superblock's max."""
    bmax[b] = block_max(b, stress, thresholds, cracked, 0.0)
    binexact[b] = 0
    s = b >> SUPER_SHIFT
    smax[s] = super_max(s, bmax)


@njit(cache=True, nogil=True)
def resolve_top(stress, thresholds, cracked, bmax, smax, binexact):
    """Make the max structure exact where a loading step reads it: the lowest block holding its largest value.

    Until that block's value is exact, it is rescanned (:func:`_exact_block`)
    and the search starts again: afterwards the largest ``bmax`` is the
    largest intact ratio of the pile, and the lowest block holding it holds
    its lowest grain (every other block's bound is at least its own max).
    What :func:`granular_crack.hooks.most_loaded` reads.
    """
    while True:
        _, b = top_block(bmax, smax)
        if b < 0 or not binexact[b]:
            return
        _exact_block(b, stress, thresholds, cracked, bmax, smax, binexact)


@njit(cache=True, nogil=True, inline="always")
def _mark(c, dirty, seg_lo, seg_hi, bounds):
    """Mark grain ``c`` dirty; ``bounds`` is the range of segments holding dirty grains."""
    if dirty[c]:
        return
    dirty[c] = 1
    s = c >> SEG_SHIFT
    if c < seg_lo[s]:
        seg_lo[s] = c
    if c > seg_hi[s]:
        seg_hi[s] = c
    if s < bounds[0]:
        bounds[0] = s
    if s > bounds[1]:
        bounds[1] = s


@njit(cache=True, nogil=True)
def recompute(
    child_ptr, child_idx, parent_ptr, parent_idx, column,
    f, in_share, stress, thresholds, cracked,
    scale, limit_factor, dirty, seg_lo, seg_hi, bounds, bstale, stale, state_i, candidates, drop, lim_u,
):  # fmt: skip
    """Recompute the dirty grains in grain order; return how many candidates were found.

    Grain order is topological, so a grain is recomputed after all its
    dirty parents; dirty grains are kept as flags plus, per segment of
    ``2**SEG_SHIFT`` grains, the range that holds them, so the scan touches
    little more than the dirty grains. ``in_share[j]`` is the share of
    parent ``parent_idx[j]`` that goes to its child: ``share[parent_edge[j]]``
    kept in parent-list order, one indirection less per parent. Candidates
    (intact grains whose stress rose to threshold) go to ``candidates`` in
    grain order; blocks of changed grains are appended to ``stale``. ``drop > 0`` (the approximate
    ``tolerance`` setting) keeps and propagates only changes larger than
    ``drop``; 0 is exact. ``lim_u`` is at most every grain's
    ``thresholds[g] * limit_factor``, cracked or not (:func:`lowest_limit`,
    :func:`thresholds_written`): a grain whose
    stress stays below it is no candidate, known without reading its
    threshold or flag (two arrays less to stream through the cache).
    """
    m = 0
    n_stale = state_i[I_NSTALE]
    count = 0
    s = bounds[0]
    s_last = bounds[1]
    while s <= s_last:
        i = seg_lo[s]
        while i <= seg_hi[s]:
            # Unsigned indices (u, j, e, uc): numba adds no wraparound selects for them.
            u = np.uint64(i)
            if dirty[u]:
                dirty[u] = 0
                a = np.uint64(parent_ptr[u])
                b = np.uint64(parent_ptr[u + np.uint64(1)])
                if a == b:
                    new = f[np.uint64(column[u])]
                else:
                    # From the first term, in the field's precision (see full.propagate).
                    total = in_share[a] * stress[np.uint64(parent_idx[a])]
                    for j in range(a + np.uint64(1), b):
                        total = total + in_share[j] * stress[np.uint64(parent_idx[j])]
                    new = total
                count += 1
                old = stress[u]
                if drop > 0.0 and abs(new - old) <= drop:
                    new = old
                stress[u] = new
                if new != old:
                    blk = i >> BLOCK_SHIFT
                    if not bstale[blk]:
                        bstale[blk] = 1
                        stale[n_stale] = blk
                        n_stale += 1
                    if (
                        new > old
                        and scale * new >= lim_u
                        and not cracked[u]
                        and scale * new >= thresholds[u] * limit_factor
                    ):
                        candidates[m] = i
                        m += 1
                    for e in range(np.uint64(child_ptr[u]), np.uint64(child_ptr[u + np.uint64(1)])):
                        c = child_idx[e]
                        uc = np.uint64(c)
                        if not dirty[uc]:
                            dirty[uc] = 1
                            cs = c >> SEG_SHIFT
                            if c < seg_lo[cs]:
                                seg_lo[cs] = c
                            if c > seg_hi[cs]:
                                seg_hi[cs] = c
                            if cs > s_last:
                                s_last = cs
            i += 1
        seg_lo[s] = NO_GRAIN
        seg_hi[s] = -1
        s += 1
    bounds[0] = NO_GRAIN
    bounds[1] = -1
    state_i[I_NSTALE] = n_stale
    state_i[I_RECOMPUTED] += count
    return m


@njit(cache=True, nogil=True, inline="always")
def arc_union(lo1, n1, lo2, n2, width):
    """The shortest arc of a ring of ``width`` cells covering arcs ``(lo1, n1)`` and ``(lo2, n2)``.

    An arc ``(lo, n)`` is the cells ``lo, lo+1, ..., lo+n-1`` modulo ``width``.
    """
    if n1 == 0:
        return lo2, n2
    if n2 == 0:
        return lo1, n1
    d = lo2 - lo1
    if d < 0:
        d += width
    len_a = max(n1, d + n2)
    d = lo1 - lo2
    if d < 0:
        d += width
    len_b = max(n2, d + n1)
    if len_a <= len_b:
        lo, n = lo1, len_a
    else:
        lo, n = lo2, len_b
    if n >= width:
        return 0, width
    return lo, n


@njit(cache=True, nogil=True, inline="always")
def mark_row(g, width, row_lo, row_n, bounds):
    """Mark grain ``g`` of a row lattice dirty: widen its row's dirty arc to cover it."""
    i = g // width
    row_lo[i], row_n[i] = arc_union(row_lo[i], row_n[i], g - i * width, 1, width)
    if i < bounds[0]:
        bounds[0] = i
    if i > bounds[1]:
        bounds[1] = i


@njit(cache=True, nogil=True, inline="always")
def rotate(a, lo, mid, hi):
    """Move ``a[mid:hi]`` before ``a[lo:mid]``, in place (three reversals)."""
    for lo_, hi_ in ((lo, mid), (mid, hi), (lo, hi)):
        x, y = lo_, hi_ - 1
        while x < y:
            a[x], a[y] = a[y], a[x]
            x += 1
            y -= 1


@njit(cache=True, nogil=True)
def recompute_rows(
    width, f, q, stress, thresholds, cracked,
    scale, limit_factor, row_lo, row_n, bounds, bstale, stale, state_i, candidates, tmp, lim_u, drop,
    one, band, reach, parent_ptr, parent_idx, column, in_share,
):  # fmt: skip
    """:func:`recompute` for the rotated square lattice, a row's dirty cells as one arc.

    Row by row: the row's dirty arc is computed in a tight loop (the same
    arithmetic as :func:`full.propagate`), then compared with the kept
    values; the arc of changed cells widens the next row's dirty arc by its
    children. ``q[p]`` is the share of grain ``p``'s load that goes to its
    left child; its right child gets ``1.0 - q[p]``, which is exactly the
    stored share (the wrapper checks that every split is ``(q, 1.0 - q)``, and
    the crack rule's reroute keeps it so). Reading one ``q`` per parent from
    the row above, instead of two shares per grain, halves that memory traffic.
    ``one`` is 1 in the field's precision, so that ``one - q`` is rounded as
    the stored share is (float32 runs). ``lim_u`` is at most every
    ``thresholds[g] * limit_factor`` (their minimum or less): a stressed cell
    below it is below its own threshold, so the thresholds are read only for
    the rows where some cell reaches it. ``drop > 0`` (the
    approximate ``tolerance`` setting): the changed arc is bounded by changes
    larger than ``drop``, so smaller ones at its edges are not kept; 0 is exact.

    ``band`` (the band kernel, for any other lattice of rows that declares
    its stencil): grain ``i * width + k`` is cell ``k`` of row ``i`` and its
    parents lie in row ``i - 1``; ``q`` and ``one`` are unused. ``reach`` is
    then the stencil's layout (:meth:`RowStencil.layout`: ``reach[4]`` is
    ``P``, ``reach[5 + o]`` how many parents a cell has below a row of parity
    ``o``, ``reach[7 + P o + j]`` the offset of the ``j``-th). ``in_share[j *
    N + g]`` is the share grain ``g`` gets from its ``j``-th parent
    (``numba_backend.band_shares``). The cells whose parents all sit at those
    offsets inside the row above are computed in vectorised passes, one per
    parent, reading ``stress`` and ``in_share`` as contiguous runs; the cells
    at the row's ends (and the top row) from the graph (``parent_ptr``,
    ``parent_idx``, ``column``). Both use the expression of
    :func:`full.propagate`. In both modes the children of cells
    ``first .. last`` of a row of parity ``o`` lie within cells
    ``first - reach[2 o] .. last + reach[2 o + 1]`` of the next row (for the
    rotated square lattice 1, 0 and 0, 1).
    """
    m = 0
    n_stale = state_i[I_NSTALE]
    count = 0
    i = bounds[0]
    last_row = bounds[1]
    n_rows = row_n.shape[0]
    n_all = np.uint64(stress.shape[0])
    pm = reach[4] if band else 0
    while i <= last_row:
        n_arc = row_n[i]
        if n_arc == 0:
            i += 1
            continue
        lo = row_lo[i]
        row_n[i] = 0
        base = i * width
        o = i & 1
        count += n_arc
        end = lo + n_arc
        m_row = m  # the row's candidates start here; the wrapped part's (lower cells) at m_mid
        m_mid = m
        for part in range(2):
            if part == 0:
                a, b = lo, min(end, width)
            else:
                if end <= width:
                    break
                a, b = 0, end - width
                m_mid = m
            # New stress of cells a .. b-1 into tmp, as full.propagate computes it.
            # Written out here: an inlined helper taking arrays still costs atomic
            # refcount updates per call. numba wraps negative indices, and where LLVM
            # cannot prove an index >= 0 it vectorises with gathers and scatters, or
            # not at all: offsets are checked >= 0 and loops run from 0.
            if ROWS == "band" or (ROWS == "both" and band):
                if a >= 0 and base >= 0:
                    # Cells whose parents all lie at the stencil's offsets without wrapping
                    # (k_lo .. k_hi - 1) in vectorised passes, one per parent slot, in the
                    # order of full.propagate's sum; the rest (the row's ends, row 0) cell by
                    # cell from the parent lists.
                    k_lo, k_hi = a, a
                    po, off, n_par = 0, 7, 0
                    if i > 0:
                        po = (i - 1) & 1
                        n_par = reach[5 + po]
                        off = 7 + pm * po
                        k_lo = min(max(a, -reach[off]), b)
                        k_hi = max(min(b, width - reach[off + n_par - 1]), k_lo)
                    for part_k in range(2):
                        c_a, c_b = (a, k_lo) if part_k == 0 else (k_hi, b)
                        if c_a < 0:
                            continue
                        # Unsigned indices throughout: no wraparound selects, fewer live registers.
                        for k in range(np.uint64(c_a), np.uint64(c_b)):
                            g = np.uint64(base) + k
                            pa = np.uint64(parent_ptr[g])
                            pb = np.uint64(parent_ptr[g + np.uint64(1)])
                            if pa == pb:
                                tmp[k] = f[np.uint64(column[g])]
                            else:
                                # From the first term, in the field's precision (full.propagate).
                                total = in_share[g] * stress[np.uint64(parent_idx[pa])]
                                for j in range(np.uint64(1), pb - pa):
                                    p = np.uint64(parent_idx[pa + j])
                                    total = total + in_share[j * n_all + g] * stress[p]
                                tmp[k] = total
                    if k_hi > k_lo and k_lo >= 0:
                        t0 = np.uint64(k_lo)
                        for k in range(np.uint64(k_hi - k_lo)):
                            tmp[t0 + k] = 0.0
                        for j in range(n_par):
                            up = base - width + k_lo + reach[off + j]  # >= row i-1's start
                            s0 = j * n_all + base + k_lo
                            if up >= 0 and s0 >= 0:
                                u0 = np.uint64(up)
                                v0 = np.uint64(s0)
                                for k in range(np.uint64(k_hi - k_lo)):
                                    tmp[t0 + k] = tmp[t0 + k] + in_share[v0 + k] * stress[u0 + k]
            elif i == 0:
                if a >= 0:
                    for k in range(b - a):
                        tmp[a + k] = f[a + k]
            else:
                prev = base - width
                # Left-top parent (i-1, k-1+o), right-top (i-1, k+o); the wrap cells apart.
                v_lo = max(a, 1 - o)
                v_hi = min(b, width - o)
                up = prev + v_lo - 1 + o
                if v_hi > v_lo and v_lo >= 0 and up >= 0:
                    # Unsigned indices: numba adds no wraparound, so LLVM emits plain
                    # vector loads. (With signed ones it proved only one of up + k and
                    # up + 1 + k non-negative and gathered the other: paper-500 took 1.6x as long.)
                    t0 = np.uint64(v_lo)
                    u0 = np.uint64(up)
                    u1 = np.uint64(up + 1)
                    for k in range(np.uint64(v_hi - v_lo)):
                        tmp[t0 + k] = (0.0 + (one - q[u0 + k]) * stress[u0 + k]) + q[u1 + k] * stress[u1 + k]
                if a < v_lo:  # k = 0 with o = 0: left-top is (i-1, L-1)
                    total = 0.0 + (one - q[prev + width - 1]) * stress[prev + width - 1]
                    tmp[0] = total + q[prev] * stress[prev]
                if v_hi < b:  # k = L-1 with o = 1: right-top is (i-1, 0)
                    k = width - 1
                    total = 0.0 + (one - q[prev + k]) * stress[prev + k]
                    tmp[k] = total + q[prev] * stress[prev]
            # The changed cells of a cone are contiguous: find the ends, copy between.
            at = base + a
            if a < 0 or at < 0:
                continue
            first = -1
            if drop > 0.0:
                for k in range(b - a):
                    if abs(tmp[a + k] - stress[at + k]) > drop:
                        first = a + k
                        break
            else:
                for k in range(b - a):
                    if tmp[a + k] != stress[at + k]:
                        first = a + k
                        break
            if first < 0:
                continue
            last = first
            if drop > 0.0:
                for k in range(b - 1 - first):
                    if abs(tmp[b - 1 - k] - stress[base + b - 1 - k]) > drop:
                        last = b - 1 - k
                        break
            else:
                for k in range(b - 1 - first):
                    if tmp[b - 1 - k] != stress[base + b - 1 - k]:
                        last = b - 1 - k
                        break
            at = base + first
            if at < 0:  # never; tells LLVM the stores below need no negative-index wraparound
                continue
            n_hit = 0
            # A filter against the lowest limit, not each grain's: one stream less. The cells
            # that pass it are tested against their own thresholds below.
            for k in range(last + 1 - first):
                new = tmp[first + k]
                stress[at + k] = new
                n_hit += scale * new >= lim_u
            if n_hit:
                # lim_u is the lowest limit of every grain: once a component lowers some
                # thresholds it is loose, and most arcs pass it. The arc's candidates are
                # counted first, in a loop LLVM vectorises (``c > cracked``: at threshold and
                # intact), and picked out one by one only where there are some.
                n_true = 0
                u_first = np.uint64(first)
                u_at = np.uint64(at)
                for k in range(np.uint64(last + 1 - first)):
                    c = scale * tmp[u_first + k] >= thresholds[u_at + k] * limit_factor
                    n_true += c > cracked[u_at + k]
                n_hit = n_true
            if n_hit:
                # Unchanged intact grains are below threshold, so no test of "changed" is needed
                # (but for those a one-grain sweep left at threshold: keep_pending skips them).
                for k in range(first, last + 1):
                    g = base + k
                    if scale * tmp[k] >= thresholds[g] * limit_factor and not cracked[g]:
                        candidates[m] = g
                        m += 1
            for blk in range((base + first) >> BLOCK_SHIFT, ((base + last) >> BLOCK_SHIFT) + 1):
                if not bstale[blk]:
                    bstale[blk] = 1
                    stale[n_stale] = blk
                    n_stale += 1
            if i + 1 < n_rows:
                left = reach[2 * o]
                c_lo = first - left  # >= 1 - width: reach is below the width
                if c_lo < 0:
                    c_lo += width
                row_lo[i + 1], row_n[i + 1] = arc_union(
                    row_lo[i + 1],
                    row_n[i + 1],
                    c_lo,
                    min(last - first + 1 + left + reach[2 * o + 1], width),
                    width,
                )
                if i + 1 > last_row:
                    last_row = i + 1
        if m_row < m_mid < m:
            # Rows are visited in order, but a wrapped arc's second part holds the row's lower
            # cells: move its candidates before the first part's, so that all stay sorted.
            rotate(candidates, m_row, m_mid, m)
        i += 1
    bounds[0] = NO_GRAIN
    bounds[1] = -1
    state_i[I_NSTALE] = n_stale
    state_i[I_RECOMPUTED] += count
    return m


@njit(cache=True, nogil=True, inline="always")
def set_pending(pending, candidates, lo, hi, m):
    """``pending[:m - (hi - lo)]``: the grains of ``candidates[:m]`` but ``candidates[lo:hi]``, in order.

    Element by element: numba compiles an array slice assignment with a
    shape-mismatch error message whose string formatting alone took 6 s of
    a 56 s cold compilation (numba 0.68, measured with its compile events).
    """
    for c in range(lo):
        pending[c] = candidates[c]
    for c in range(hi, m):
        pending[lo + c - hi] = candidates[c]


@njit(cache=True, nogil=True)
def keep_pending(candidates, m, pending, n_pend, flag, stress, thresholds, cracked, scale, limit_factor):
    """Merge into the sorted ``candidates[:m]`` the grains of ``pending[:n_pend]`` still at threshold.

    Return the new count; ``candidates`` stays sorted (``pending`` is sorted
    too: :func:`set_pending` takes it from sorted candidates), so no sort
    is compiled on this path. ``pending`` holds the grains that were at
    threshold but did not crack in the last sweep (``sequential`` and
    ``random`` schedules); it is overwritten. A recomputation finds only
    grains whose stress changed, so those that did not stay candidates
    through here; ``flag`` (``(N,)``, all 0, left so) skips those found twice.
    A pending grain that a plain-Python ``crack()`` marked cracked is dropped.
    """
    for c in range(m):
        flag[candidates[c]] = 1
    k = 0
    for c in range(n_pend):
        g = pending[c]
        if not flag[g] and not cracked[g] and scale * stress[g] >= thresholds[g] * limit_factor:
            pending[k] = g
            k += 1
    for c in range(m):
        flag[candidates[c]] = 0
    # Merge from the back, so that candidates[:m] is read before it is overwritten.
    i = m - 1
    j = k - 1
    for w in range(m + k - 1, -1, -1):
        if j < 0:
            break
        if i >= 0 and candidates[i] > pending[j]:
            candidates[w] = candidates[i]
            i -= 1
        else:
            candidates[w] = pending[j]
            j -= 1
    return m + k


@njit(cache=True, nogil=True)
def check_field(parent_ptr, parent_idx, parent_edge, column, f, share, stress, thresholds, cracked,
                bmax, bstale, scratch, state_i, state_f, inv, binexact):  # fmt: skip
    """Compare the kept field and block maxima with a fresh computation; 0 or a CHECK_ code."""
    propagate(parent_ptr, parent_idx, parent_edge, column, f, share, scratch)
    for g in range(stress.shape[0]):
        if scratch[g] != stress[g]:
            state_i[I_BAD] = g
            state_f[1] = stress[g]
            state_f[2] = scratch[g]
            return CHECK_STRESS
    for b in range(bmax.shape[0]):
        if not bstale[b]:
            m = block_max(b, stress, thresholds, cracked, inv)
            if m > bmax[b] if binexact[b] else m != bmax[b]:  # a bound must be one
                state_i[I_BAD] = b
                state_f[1] = bmax[b]
                state_f[2] = m
                return CHECK_BLOCK
    return 0


@njit(cache=True, nogil=True)
def run(inputs):  # type: ignore[no-untyped-def]
    """Run avalanches until a stop, a refill, a plain-Python component's turn or a failed check.

    ``inputs`` is one :class:`Inputs`; the names below are its fields' fields.
    The same avalanches, bit for bit, as :func:`full.run`. Resumable: all
    progress lives in the arrays and in ``state_i`` / ``state_f``
    (``state_f[0]`` is the scale). On entry the field and the max structure
    must be current (see :func:`build_blocks`). ``top_ptr``/``top_idx`` list
    the parentless grains of each column (CSR over columns).
    ``width > 0`` says the lattice is made of rows of that width (grain
    ``i * width + k``, parents in the row above): the row kernel
    :func:`recompute_rows` runs, for the rotated square lattice with ``q``
    kept equal to each grain's share to its left child, for any other
    (``band``) from its declared stencil's layout ``reach`` (as in
    :func:`recompute_rows`); otherwise the generic :func:`recompute` with
    ``dirty``/``seg_lo``/``seg_hi``. The band and generic kernels read
    ``in_share`` (by parent slot, see :func:`recompute_rows`, or in
    parent-list order, see :func:`recompute`), kept equal to ``share``
    through ``edge_pos`` (``in_share[edge_pos[e]]`` is ``share[e]``).
    ``inv`` is as in :func:`block_max`; ``stress_bits``, ``peek`` and
    ``peek_bits`` as in :func:`refresh_blocks`.
    After an avalanche ``f`` is renormalised by :func:`full.renormalise`:
    entries below the field's smallest normal number become 0, then ``f`` is
    multiplied by ``renorm_by`` while its largest entry is below
    ``renorm_below`` (``RENORMALISE_*``, the same in every float64 backend).
    ``check_every > 0`` compares the field with a full recomputation every
    that many sweeps (``scratch`` is its buffer).
    Approximate settings: ``tolerance > 0`` drops changes of the true stress
    up to ``tolerance * thr_ref``; ``recompute_every > 0`` recomputes the whole
    field at the end of the first avalanche after each that many sweeps.
    ``force_step > 0`` replaces the extremal loading by finite force steps:
    from the second avalanche on, the scale grows from its last value by
    factors ``1 + force_step`` until the most loaded grain reaches threshold,
    overshooting it, so that several grains start the avalanche together.
    ``schedule`` and ``key`` are the update order, as in :func:`full.run`;
    ``pending`` and ``flag`` (``(N,)`` each, empty for ``PARALLEL``) keep the
    grains at threshold that a sweep of one grain leaves (:func:`keep_pending`).

    Plain-Python components (``py_load``, ``py_crack``, ``py_test``): before
    each loading step the kernel returns ``NEED_LOAD``, before each sweep
    ``NEED_TEST`` (the caller puts the grains that crack in ``candidates``),
    and after marking a sweep's
    candidates cracked ``NEED_CRACK``; the caller runs the component and
    calls again with the entries it wrote: columns of ``f`` (``ch_cols``),
    edges of ``share`` (``ch_edges``, ``edge_parent[e]`` the edge's parent),
    grains of ``thresholds`` and ``cracked`` (``ch_grains``, ``ch_cracked``),
    and ``state_i[I_CH_STRESS]``, ``state_i[I_CH_CRACKED]`` for writes to
    the stress or cracked flags (see :func:`apply_changes`). ``state_i[I_BAND]``
    set: the square rows have met a split that is not ``(q, 1 - q)`` and run
    as band rows from then on (``in_share`` is then kept too).

    ``alpha`` is read by the stop rule only (:func:`full.stop_code`'s
    precision test); the crack consequences are the crack hook's.
    Compiled components: ``crack_hook`` and ``load_hook`` are the addresses
    of their hooks (``granular_crack.hooks``), called with ``crack_params`` /
    ``load_params``, ``pile`` (a ``hooks.Pile`` of these very arrays) and
    ``log`` (a ``hooks.Log``, empty between calls); what a hook noted is
    updated as a plain-Python component's changes are. A threshold written by
    either ends the uniform-threshold shortcut (``inv``) for as long as
    ``state_i`` lives (``state_i[I_NO_INV]``, :func:`thresholds_written`).
    A load hook's trigger that is not an intact grain, or a scale that is
    not positive and finite, returns ``BAD_LOAD``.
    """
    child_ptr, child_idx, parent_ptr, parent_idx, parent_edge, column, top_ptr, top_idx = inputs.lattice
    f, share, stress, thresholds, cracked, crack_time = inputs.field
    (
        alpha, tie_tol, max_avalanches, max_fraction, check_every, tolerance, recompute_every, thr_ref,
        force_step, width, inv, one, renorm_below, renorm_by, band, reach, schedule, key, py_load,
        py_crack, py_test, exact_blocks,
    ) = inputs.settings  # fmt: skip
    variates, state_i, state_f = inputs.progress
    out_force, out_force_after, out_sizes, out_sweeps, out_nu, out_trigger = inputs.record
    (
        candidates, dirty, seg_lo, seg_hi, bounds, bmax, smax, bstale, stale, sstale, scratch,
        row_lo, row_n, tmp, stress_bits, peek, peek_bits, pending, flag, tmin, tmax, binexact,
    ) = inputs.work  # fmt: skip
    q, in_share, edge_pos, edge_parent = inputs.shares
    ch_cols, ch_edges, ch_grains, ch_cracked = inputs.changes
    crack_hook, crack_params, load_hook, load_params, pile, log = inputs.hooks
    n = stress.shape[0]
    keep_map = crack_time.shape[0] > 0
    limit_factor = 1.0 - tie_tol
    if state_i[I_NO_INV]:
        inv = 0.0
    if state_f[F_LIM] <= 0.0:
        state_f[F_LIM] = lowest_limit(thresholds, limit_factor)
    lim_u = state_f[F_LIM]  # lowered where thresholds are written: thresholds_written
    while True:
        if state_i[I_PHASE] == PH_LOAD:
            t = state_i[I_T]
            code = stop_code(state_i[I_CRACKED], n, t, max_fraction, max_avalanches, f, alpha)
            if code >= 0:
                return code
            if t >= out_force.shape[0]:  # more avalanches than grains (healing): no write past the end
                return NEED_TRACE
            refresh_blocks(
                stress, thresholds, cracked, bmax, smax, bstale, stale, state_i[I_NSTALE], sstale, inv,
                stress_bits, peek, peek_bits, tmin, tmax, binexact, exact_blocks,
            )  # fmt: skip
            state_i[I_RESCANNED] += state_i[I_NSTALE]
            state_i[I_NSTALE] = 0
            if not exact_blocks:  # most_loaded() reads the top alone; exact blocks need nothing
                resolve_top(stress, thresholds, cracked, bmax, smax, binexact)
            if py_load:
                state_i[I_PHASE] = PH_PY_LOAD
                return NEED_LOAD
            # The last avalanche's scale, or the one before this call's first avalanche.
            last = state_f[0] if state_f[0] > 0.0 else state_f[3]
            scale, trigger = call_load_hook(load_hook, last, load_params, pile, log)
            if log.n[0] + log.n[1] + log.n[2] > 0:
                # The protocol wrote f, shares or thresholds: bring the field up to them.
                inv, lim_u = _apply_log(
                    log, width, q, in_share, edge_pos, edge_parent, child_ptr, child_idx, top_ptr, top_idx,
                    f, share, cracked, one, dirty, seg_lo, seg_hi, bounds, row_lo, row_n, bstale, stale,
                    state_i, inv, lim_u, thresholds, tmin, tmax, limit_factor, state_f,
                )  # fmt: skip
                _update(width, band or state_i[I_BAND] != 0, f, q, stress, thresholds, cracked, state_f[0],
                        limit_factor, row_lo, row_n, bounds, bstale, stale, state_i, candidates, tmp, one,
                        reach, child_ptr, child_idx, parent_ptr, parent_idx, column, in_share, dirty,
                        seg_lo, seg_hi, lim_u)  # fmt: skip
                _clear_log(log)
                refresh_blocks(
                    stress, thresholds, cracked, bmax, smax, bstale, stale, state_i[I_NSTALE], sstale, inv,
                    stress_bits, peek, peek_bits, tmin, tmax, binexact, exact_blocks,
                )  # fmt: skip
                state_i[I_NSTALE] = 0
            # In the reference backend's order: the hook's (scale, trigger), then what it wrote.
            # -1 is "no load"; any other trigger below 0 is as bad as one beyond the grains.
            if trigger < -1 or (
                trigger >= 0
                and (trigger >= n or cracked[trigger] or not (scale > 0.0 and np.isfinite(scale)))
            ):
                state_i[I_BAD] = trigger
                state_f[1] = scale
                return BAD_LOAD
            if state_i[I_BAD_WRITE]:
                return BAD_WRITE
            if trigger < 0:
                return 3
            if force_step > 0.0 and state_f[0] > 0.0:
                # Finite force steps: the piston goes up from where it is in steps of
                # (1 + force_step) until it reaches the scale the protocol asks for.
                growth = 1.0 + force_step
                k = max(1, int(np.ceil(np.log(scale / state_f[0]) / np.log1p(force_step))))
                stepped = state_f[0] * growth**k
                while stepped < scale:
                    stepped *= growth
                scale = stepped
            t = open_avalanche(t, scale, trigger, f, state_i, state_f, out_force, out_trigger)
            # First sweep: every intact grain at threshold (and the trigger), found through the blocks.
            bound = limit_factor / scale * (1.0 - MARGIN)
            if 1.0 / scale < TINY:
                bound = 0.0
            m = first_sweep(bound, scale, trigger, limit_factor, stress, thresholds, cracked, smax, bmax,
                            candidates, state_i)  # fmt: skip
            # The trigger cracks whatever its stress (the protocol names it), as in the reference backend.
            state_i[I_M] = insert_sorted(candidates, m, trigger)
            state_i[I_PHASE] = PH_APPLY
        elif EXTRAS and state_i[I_PHASE] == PH_PY_LOAD:
            # Back from a plain-Python load(): bring the field up to what it changed.
            scale = state_f[0]
            t = state_i[I_T]
            trigger = state_i[I_TRIGGER]
            apply_changes(
                ch_cols, ch_edges, ch_grains, ch_cracked, width, q, in_share, edge_pos, edge_parent,
                child_ptr, child_idx, top_ptr, top_idx, f, share, cracked, one, dirty, seg_lo, seg_hi,
                bounds, row_lo, row_n, bstale, stale, state_i,
            )  # fmt: skip
            inv, lim_u = thresholds_written(
                ch_grains, inv, lim_u, thresholds, tmin, tmax, limit_factor, state_i, state_f
            )
            if state_i[I_BAD_WRITE]:
                return BAD_WRITE
            band_now = band or state_i[I_BAND] != 0
            if state_i[I_CH_STRESS]:
                # The protocol wrote the field itself: the field is a function of f and the
                # shares, so it is recomputed whole (as the reference backend does after load()).
                clear_marks(width, row_n, dirty, seg_lo, seg_hi, bounds)
                full_update(
                    parent_ptr,
                    parent_idx,
                    parent_edge,
                    column,
                    f,
                    share,
                    stress,
                    thresholds,
                    cracked,
                    bmax,
                    smax,
                    bstale,
                    inv,
                    scale,
                    limit_factor,
                    candidates,
                    state_i,
                )
                binexact[:] = 0
            else:
                _update(width, band_now, f, q, stress, thresholds, cracked, scale, limit_factor, row_lo,
                        row_n, bounds, bstale, stale, state_i, candidates, tmp, one, reach, child_ptr,
                        child_idx, parent_ptr, parent_idx, column, in_share, dirty, seg_lo, seg_hi,
                        lim_u)  # fmt: skip
            refresh_blocks(
                stress, thresholds, cracked, bmax, smax, bstale, stale, state_i[I_NSTALE], sstale, inv,
                stress_bits, peek, peek_bits, tmin, tmax, binexact, exact_blocks,
            )  # fmt: skip
            state_i[I_NSTALE] = 0
            if state_i[I_CH_CRACKED]:
                state_i[I_CRACKED] = count_cracked(cracked)
                state_i[I_CH_CRACKED] = 0
            if trigger < 0:
                state_i[I_PHASE] = PH_LOAD
                return 3
            t = open_avalanche(t, scale, trigger, f, state_i, state_f, out_force, out_trigger)
            bound = limit_factor / scale * (1.0 - MARGIN)
            m = first_sweep(bound, scale, trigger, limit_factor, stress, thresholds, cracked, smax, bmax,
                            candidates, state_i)  # fmt: skip
            state_i[I_M] = insert_sorted(candidates, m, trigger)
            state_i[I_PHASE] = PH_APPLY
        elif EXTRAS and state_i[I_PHASE] == PH_PY_CRACK:
            # Back from a plain-Python crack(): count the sweep, update what it changed.
            scale = state_f[0]
            m = state_i[I_M]
            lo = state_i[I_LO]
            hi = state_i[I_HI]
            state_i[I_CRACKED] += hi - lo
            state_i[I_SIZE] += hi - lo
            state_i[I_SWEEPS] += 1
            state_i[I_ALL_SWEEPS] += 1
            n_pend = m - (hi - lo)  # left at threshold by a one-grain sweep (schedules)
            if n_pend:
                set_pending(pending, candidates, lo, hi, m)
            apply_changes(
                ch_cols, ch_edges, ch_grains, ch_cracked, width, q, in_share, edge_pos, edge_parent,
                child_ptr, child_idx, top_ptr, top_idx, f, share, cracked, one, dirty, seg_lo, seg_hi,
                bounds, row_lo, row_n, bstale, stale, state_i,
            )  # fmt: skip
            if state_i[I_CH_CRACKED]:
                state_i[I_CRACKED] = count_cracked(cracked)
                state_i[I_CH_CRACKED] = 0
            inv, lim_u = thresholds_written(
                ch_grains, inv, lim_u, thresholds, tmin, tmax, limit_factor, state_i, state_f
            )
            if state_i[I_BAD_WRITE]:
                return BAD_WRITE
            if state_i[I_CH_STRESS]:
                # The field was written by a component: it is a function of f and the shares, so
                # it is recomputed whole (as after load(), and in the reference backend), and
                # every grain is searched; the marks are dropped, not recomputed first.
                clear_marks(width, row_n, dirty, seg_lo, seg_hi, bounds)
                m = full_update(
                    parent_ptr, parent_idx, parent_edge, column, f, share, stress, thresholds, cracked,
                    bmax, smax, bstale, inv, scale, limit_factor, candidates, state_i,
                )  # fmt: skip
                binexact[:] = 0
            else:
                band_now = band or state_i[I_BAND] != 0
                m = _update(width, band_now, f, q, stress, thresholds, cracked, scale, limit_factor, row_lo,
                            row_n, bounds, bstale, stale, state_i, candidates, tmp, one, reach, child_ptr,
                            child_idx, parent_ptr, parent_idx, column, in_share, dirty, seg_lo, seg_hi,
                            lim_u)  # fmt: skip
                m = add_threshold_candidates(m, ch_grains, scale, limit_factor, stress, thresholds, cracked,
                                             candidates)  # fmt: skip
                # A grain the component marked intact again (healed) may be at threshold unrecomputed.
                m = add_threshold_candidates(m, ch_cracked, scale, limit_factor, stress, thresholds, cracked,
                                             candidates)  # fmt: skip
                if n_pend:
                    m = keep_pending(candidates, m, pending, n_pend, flag, stress, thresholds, cracked,
                                     scale, limit_factor)  # fmt: skip
            state_i[I_M] = m
            state_i[I_PHASE] = PH_APPLY
            if check_every > 0 and state_i[I_ALL_SWEEPS] % check_every == 0:
                code = check_field(
                    parent_ptr, parent_idx, parent_edge, column, f, share, stress, thresholds, cracked,
                    bmax, bstale, scratch, state_i, state_f, inv, binexact,
                )  # fmt: skip
                if code != 0:
                    return code
            continue

        if EXTRAS and py_test and state_i[I_PHASE] != PH_PY_TEST:
            # A plain-Python threshold test: before each sweep the caller runs at_threshold() and
            # select() on the field as it now is and puts the grains that crack, in select()'s
            # order, into candidates[:state_i[I_M]] (none: the avalanche ends). The kernel's own
            # candidates are not used; every chosen grain cracks (the schedule is parallel). The
            # phase stays PH_PY_TEST until the sweep is done, so that a refill of the variates
            # (NEED_VARIATES) in between resumes this sweep instead of asking for the test again.
            state_i[I_PHASE] = PH_PY_TEST
            return NEED_TEST
        scale = state_f[0]
        t = state_i[I_T]
        m = state_i[I_M]
        if m == 0:
            close_avalanche(t, scale, f, n, state_i, out_sizes, out_sweeps, out_nu, out_force_after)
            full_now = recompute_every > 0 and state_i[I_ALL_SWEEPS] - state_i[I_LAST_FULL] >= recompute_every
            lost_below = LOST_BELOW if renorm_by == RENORMALISE_BY else LOST_BELOW_32
            if renormalise(f, renorm_below, renorm_by, lost_below):
                full_now = True
            if full_now:
                propagate(parent_ptr, parent_idx, parent_edge, column, f, share, stress)
                build_blocks(stress, thresholds, cracked, bmax, smax, bstale, inv)
                binexact[:] = 0
                state_i[I_NSTALE] = 0
                state_i[I_LAST_FULL] = state_i[I_ALL_SWEEPS]
            continue
        # Every update keeps the candidates in grain order (the row and graph updates, the
        # first sweep's scan, insert_sorted, keep_pending's merge): no sort is compiled.
        # The grains candidates[lo:hi] crack in this sweep: all, or one (sequential, random).
        lo, hi = 0, m
        if schedule != PARALLEL and m > 1:
            lo = pick(candidates, m, schedule, stress, thresholds, key, state_i[I_CRACKED])
            hi = lo + 1
        if py_crack:
            n_stale = state_i[I_NSTALE]
            for c in range(lo, hi):
                g = candidates[c]
                cracked[g] = True
                if keep_map:
                    crack_time[g] = t
                blk = g >> BLOCK_SHIFT
                if not bstale[blk]:
                    bstale[blk] = 1
                    stale[n_stale] = blk
                    n_stale += 1
            state_i[I_NSTALE] = n_stale
            state_i[I_LO] = lo
            state_i[I_HI] = hi
            state_i[I_PHASE] = PH_PY_CRACK
            return NEED_CRACK
        need = 0
        for c in range(lo, hi):
            g = candidates[c]
            for j in range(parent_ptr[g], parent_ptr[g + 1]):
                p = parent_idx[j]
                need += child_ptr[p + 1] - child_ptr[p] - 1
        pos = state_i[I_POS]
        if pos + need > variates.shape[0]:
            state_i[I_NEED] = need
            return NEED_VARIATES
        n_stale = state_i[I_NSTALE]
        for c in range(lo, hi):
            g = candidates[c]
            cracked[g] = True
            if keep_map:  # an empty crack_time: the scene keeps no crack map
                crack_time[g] = t
            blk = g >> BLOCK_SHIFT
            if not bstale[blk]:
                bstale[blk] = 1
                stale[n_stale] = blk
                n_stale += 1
        state_i[I_NSTALE] = n_stale
        log.n[3] = pos
        call_crack_hook(crack_hook, candidates[lo:hi], crack_params, pile, log)
        state_i[I_POS] = log.n[3]
        inv, lim_u = _apply_log(
            log, width, q, in_share, edge_pos, edge_parent, child_ptr, child_idx, top_ptr, top_idx,
            f, share, cracked, one, dirty, seg_lo, seg_hi, bounds, row_lo, row_n, bstale, stale, state_i,
            inv, lim_u, thresholds, tmin, tmax, limit_factor, state_f,
        )  # fmt: skip
        if state_i[I_BAD_WRITE]:
            return BAD_WRITE
        state_i[I_CRACKED] += hi - lo
        state_i[I_SIZE] += hi - lo
        state_i[I_SWEEPS] += 1
        n_pend = m - (hi - lo)  # the grains left at threshold, before recompute overwrites candidates
        if n_pend:
            set_pending(pending, candidates, lo, hi, m)
        state_i[I_ALL_SWEEPS] += 1
        drop = tolerance * thr_ref / scale if tolerance > 0.0 else 0.0
        if ROWS == "switch" and state_i[I_BAND] != 0:  # square rows switched: the band copy
            m = recompute_rows_band(
                width, f, q, stress, thresholds, cracked,
                scale, limit_factor, row_lo, row_n, bounds, bstale, stale, state_i, candidates, tmp,
                lim_u, drop, one, True, reach, parent_ptr, parent_idx, column, in_share,
            )  # fmt: skip
        elif ROWS != "none" and (ROWS != "both" or width > 0):
            m = recompute_rows(
                width, f, q, stress, thresholds, cracked,
                scale, limit_factor, row_lo, row_n, bounds, bstale, stale, state_i, candidates, tmp,
                lim_u, drop, one, band or state_i[I_BAND] != 0, reach, parent_ptr, parent_idx, column,
                in_share,
            )  # fmt: skip
        else:
            m = recompute(
                child_ptr, child_idx, parent_ptr, parent_idx, column,
                f, in_share, stress, thresholds, cracked,
                scale, limit_factor, dirty, seg_lo, seg_hi, bounds, bstale, stale, state_i, candidates,
                drop, lim_u,
            )  # fmt: skip
        if log.n[2] > 0:  # weakened grains may now be at threshold without having been recomputed
            m = add_threshold_candidates(m, log.grains[: log.n[2]], scale, limit_factor, stress, thresholds,
                                         cracked, candidates)  # fmt: skip
        _clear_log(log)
        if n_pend:
            m = keep_pending(candidates, m, pending, n_pend, flag, stress, thresholds, cracked, scale,
                             limit_factor)  # fmt: skip
        state_i[I_M] = m
        if EXTRAS and py_test:
            state_i[I_PHASE] = PH_APPLY  # the sweep is done: the next one asks for the test again
        if EXTRAS and check_every > 0 and state_i[I_ALL_SWEEPS] % check_every == 0:
            code = check_field(
                parent_ptr, parent_idx, parent_edge, column, f, share, stress, thresholds, cracked,
                bmax, bstale, scratch, state_i, state_f, inv, binexact,
            )  # fmt: skip
            if code != 0:
                return code


@njit(cache=True, nogil=True)
def insert_sorted(candidates, m, g):
    """Insert grain ``g`` into the sorted ``candidates[:m]`` unless it is there; return the count.

    Bisection, then a shift of the entries above: these lists are short, and
    no sort nor ``np.searchsorted`` is compiled (numba's sort alone took 2.3 s
    of a cold compilation).
    """
    lo, hi = 0, m
    while lo < hi:
        mid = (lo + hi) >> 1
        if candidates[mid] < g:
            lo = mid + 1
        else:
            hi = mid
    if lo < m and candidates[lo] == g:
        return m
    for i in range(m, lo, -1):
        candidates[i] = candidates[i - 1]
    candidates[lo] = g
    return m + 1


@njit(cache=True, nogil=True)
def _apply_log(
    log, width, q, in_share, edge_pos, edge_parent, child_ptr, child_idx, top_ptr, top_idx,
    f, share, cracked, one, dirty, seg_lo, seg_hi, bounds, row_lo, row_n, bstale, stale, state_i, inv, lim_u,
    thresholds, tmin, tmax, limit_factor, state_f,
):  # fmt: skip
    """Mark what a hook noted in ``log`` (:func:`apply_changes`); return ``(inv, lim_u)``.

    Written thresholds update both as :func:`thresholds_written` says.
    """
    ng = log.n[2]
    apply_changes(
        log.cols[: log.n[0]], log.edges[: log.n[1]], log.grains[:ng], log.grains[:0], width, q, in_share,
        edge_pos, edge_parent, child_ptr, child_idx, top_ptr, top_idx, f, share, cracked, one, dirty,
        seg_lo, seg_hi, bounds, row_lo, row_n, bstale, stale, state_i,
    )  # fmt: skip
    return thresholds_written(
        log.grains[:ng], inv, lim_u, thresholds, tmin, tmax, limit_factor, state_i, state_f
    )


@njit(cache=True, nogil=True)
def _clear_log(log):
    """Empty ``log`` for the next hook call (only the flags it set)."""
    for i in range(log.n[0]):
        log.col_seen[log.cols[i]] = 0
    for i in range(log.n[1]):
        log.edge_seen[log.edges[i]] = 0
    for i in range(log.n[2]):
        log.grain_seen[log.grains[i]] = 0
    log.n[0] = 0
    log.n[1] = 0
    log.n[2] = 0


@njit(cache=True, nogil=True)
def first_sweep(
    bound, scale, trigger, limit_factor, stress, thresholds, cracked, smax, bmax, candidates, state_i
):
    """The first sweep's candidates: every intact grain at threshold (and the trigger), from the blocks.

    Only blocks whose max ratio reaches ``bound`` are searched; return how many were found.
    """
    n = stress.shape[0]
    m = 0
    for s in range(smax.shape[0]):
        if smax[s] < bound:
            continue
        for b in range(s << SUPER_SHIFT, min((s + 1) << SUPER_SHIFT, bmax.shape[0])):
            if bmax[b] < bound:
                continue
            state_i[I_SCANNED] += 1
            for g in range(b << BLOCK_SHIFT, min((b + 1) << BLOCK_SHIFT, n)):
                if not cracked[g] and (scale * stress[g] >= thresholds[g] * limit_factor or g == trigger):
                    candidates[m] = g
                    m += 1
    return m


@njit(cache=True, nogil=True)
def lowest_limit(thresholds, limit_factor):
    """``min(thresholds) * limit_factor``: at most every ``thresholds[g] * limit_factor``.

    Rounding a product by a positive number is monotone, so the bound holds
    bit for bit. 1.0 for no grains (nothing is tested then).
    """
    if thresholds.shape[0] == 0:
        return 1.0
    low = thresholds[0]
    for g in range(thresholds.shape[0]):
        low = thresholds[g] if thresholds[g] < low else low
    return low * limit_factor


@njit(cache=True, nogil=True)
def thresholds_written(grains, inv, lim_u, thresholds, tmin, tmax, limit_factor, state_i, state_f):
    """``(inv, lim_u)`` after a component (hook or plain Python) wrote ``thresholds[grains]``.

    Any write ends the uniform-threshold shortcut: ``inv`` becomes 0 from then
    on (``state_i[I_NO_INV]``). ``lim_u`` is lowered to the
    written ``thresholds[grains] * limit_factor`` where they are below it (kept
    in ``state_f``); it is never raised: a threshold that grows leaves it
    valid, only looser. The written grains' blocks' threshold bounds
    ``tmin``, ``tmax`` widen to cover them (:func:`refresh_blocks`).
    A threshold outside ``[THRESHOLD_LOW, THRESHOLD_HIGH]`` or NaN sets
    ``state_i[I_BAD_WRITE]``: the caller returns ``BAD_WRITE`` (the driver
    names the lowest such grain, as the reference backend does).
    """
    if grains.shape[0] == 0:
        return inv, lim_u
    for i in range(grains.shape[0]):
        g = grains[i]
        t = thresholds[g]
        if not (t >= THRESHOLD_LOW and t <= THRESHOLD_HIGH):
            state_i[I_BAD_WRITE] = 1
        v = t * limit_factor
        lim_u = v if v < lim_u else lim_u
        b = g >> BLOCK_SHIFT
        if t != t or t < tmin[b]:  # a NaN stays: the block then divides (not positive and finite)
            tmin[b] = t
        if t > tmax[b]:
            tmax[b] = t
    state_f[F_LIM] = lim_u
    state_i[I_NO_INV] = 1
    return 0.0, lim_u


@njit(cache=True, nogil=True)
def count_cracked(cracked):
    total = 0
    for g in range(cracked.shape[0]):
        total += cracked[g]
    return total


@njit(cache=True, nogil=True)
def _stale(g, bstale, stale, state_i):
    blk = g >> BLOCK_SHIFT
    if not bstale[blk]:
        bstale[blk] = 1
        stale[state_i[I_NSTALE]] = blk
        state_i[I_NSTALE] += 1


@njit(cache=True, nogil=True)
def apply_changes(
    ch_cols, ch_edges, ch_grains, ch_cracked, width, q, in_share, edge_pos, edge_parent,
    child_ptr, child_idx, top_ptr, top_idx, f, share, cracked, one, dirty, seg_lo, seg_hi, bounds,
    row_lo, row_n, bstale, stale, state_i,
):  # fmt: skip
    """Mark what a plain-Python component wrote for the next update.

    A written column of ``f`` dirties its top grains; a written edge ``e``
    its child (and refreshes the kernels' copies ``q``, ``in_share`` of the
    share); a written threshold or cracked flag makes the grain's block
    stale. On square rows a two-child split that is not ``(q, 1 - q)`` bit
    for bit sets ``state_i[I_BAND]``: the rows run as band rows from then on.
    A written force or share that is negative, infinite or NaN sets
    ``state_i[I_BAD_WRITE]``: the caller returns ``BAD_WRITE``, and the
    driver names the entry.
    """
    for i in range(ch_cols.shape[0]):
        k = ch_cols[i]
        if not (f[k] >= 0.0 and f[k] <= F_HIGH):
            state_i[I_BAD_WRITE] = 1
        for j in range(top_ptr[k], top_ptr[k + 1]):
            if width > 0:
                mark_row(top_idx[j], width, row_lo, row_n, bounds)
            else:
                _mark(top_idx[j], dirty, seg_lo, seg_hi, bounds)
    for i in range(ch_edges.shape[0]):
        e = ch_edges[i]
        if not (share[e] >= 0.0 and share[e] <= F_HIGH):
            state_i[I_BAD_WRITE] = 1
        p = edge_parent[e]
        a = child_ptr[p]
        if q.shape[0] > 0:
            q[p] = share[a]
            if child_ptr[p + 1] - a != 2 or share[a + 1] != one - share[a]:
                state_i[I_BAND] = 1
        if in_share.shape[0] > 0:
            in_share[edge_pos[e]] = share[e]
        c = child_idx[e]
        if width > 0:
            mark_row(c, width, row_lo, row_n, bounds)
        else:
            _mark(c, dirty, seg_lo, seg_hi, bounds)
    for i in range(ch_grains.shape[0]):
        _stale(ch_grains[i], bstale, stale, state_i)
    for i in range(ch_cracked.shape[0]):
        _stale(ch_cracked[i], bstale, stale, state_i)


@njit(cache=True, nogil=True)
def _update(width, band, f, q, stress, thresholds, cracked, scale, limit_factor, row_lo, row_n, bounds,
            bstale, stale, state_i, candidates, tmp, one, reach, child_ptr, child_idx, parent_ptr, parent_idx,
            column, in_share, dirty, seg_lo, seg_hi, lim_u):  # fmt: skip
    """Recompute the marked grains (exact: no drop); return the number of candidates found.

    The copies per path (:data:`RUNS`) compile only their own update, as :func:`run` does
    (numba drops the branches on :data:`ROWS` before typing).
    """
    if ROWS == "none" or (ROWS == "both" and width <= 0):
        return recompute(
            child_ptr, child_idx, parent_ptr, parent_idx, column,
            f, in_share, stress, thresholds, cracked,
            scale, limit_factor, dirty, seg_lo, seg_hi, bounds, bstale, stale, state_i, candidates, 0.0,
            lim_u,
        )  # fmt: skip
    if ROWS == "switch" and band:
        return recompute_rows_band(
            width, f, q, stress, thresholds, cracked,
            scale, limit_factor, row_lo, row_n, bounds, bstale, stale, state_i, candidates, tmp,
            lim_u, 0.0, one, True, reach, parent_ptr, parent_idx, column, in_share,
        )  # fmt: skip
    return recompute_rows(
        width, f, q, stress, thresholds, cracked,
        scale, limit_factor, row_lo, row_n, bounds, bstale, stale, state_i, candidates, tmp,
        lim_u, 0.0, one, band, reach, parent_ptr, parent_idx, column, in_share,
    )  # fmt: skip


@njit(cache=True, nogil=True)
def clear_marks(width, row_n, dirty, seg_lo, seg_hi, bounds):
    """Drop the pending marks without recomputing (a component wrote the field itself)."""
    if width > 0:
        for i in range(row_n.shape[0]):
            row_n[i] = 0
    else:
        for g in range(dirty.shape[0]):
            dirty[g] = 0
        for s in range(seg_lo.shape[0]):
            seg_lo[s] = NO_GRAIN
            seg_hi[s] = -1
    bounds[0] = NO_GRAIN
    bounds[1] = -1


@njit(cache=True, nogil=True)
def full_update(parent_ptr, parent_idx, parent_edge, column, f, share, stress, thresholds, cracked, bmax,
                smax, bstale, inv, scale, limit_factor, candidates, state_i):  # fmt: skip
    """Recompute the whole field and max structure; return the candidates (intact grains at threshold)."""
    propagate(parent_ptr, parent_idx, parent_edge, column, f, share, stress)
    build_blocks(stress, thresholds, cracked, bmax, smax, bstale, inv)
    state_i[I_NSTALE] = 0
    state_i[I_CH_STRESS] = 0
    m = 0
    for g in range(stress.shape[0]):
        if not cracked[g] and scale * stress[g] >= thresholds[g] * limit_factor:
            candidates[m] = g
            m += 1
    return m


@njit(cache=True, nogil=True)
def add_threshold_candidates(m, ch_grains, scale, limit_factor, stress, thresholds, cracked, candidates):
    """Add to the sorted ``candidates[:m]`` the grains of ``ch_grains`` now at threshold.

    ``ch_grains`` are those whose thresholds (or cracked flags) were
    written; return the new count, the candidates sorted, without duplicates.
    """
    for i in range(ch_grains.shape[0]):
        g = ch_grains[i]
        if not cracked[g] and scale * stress[g] >= thresholds[g] * limit_factor:
            m = insert_sorted(candidates, m, g)
    return m


@njit(cache=True, nogil=True)
def threshold_crack_need(grains, parent_ptr, parent_idx, child_ptr):
    """``(variates, links)`` of :func:`threshold_crack` for ``grains``.

    The most variates it can take (every parent redrawn), and the number of
    (grain, parent) links; their sum bounds the edges it writes.
    """
    need = 0
    links = 0
    for c in range(grains.shape[0]):
        g = grains[c]
        for j in range(parent_ptr[g], parent_ptr[g + 1]):
            p = parent_idx[j]
            need += child_ptr[p + 1] - child_ptr[p] - 1
            links += 1
    return need, links


@njit(cache=True, nogil=True)
def threshold_crack(grains, alpha, child_ptr, child_idx, parent_ptr, parent_idx, parent_edge, column, f,
                    share, cracked, variates, pos, cols, edges):  # fmt: skip
    """The paper's crack consequences for ``grains``: ``f -> alpha f``, reroute.

    The compiled twin of ``engine.state.crack_threshold`` (the same order of
    operations and of variates as the kernels' own sweep). Writes the columns
    of ``f`` it changed into ``cols`` (one per grain) and the edges of
    ``share`` into ``edges``; returns ``(new pos, number of edges)``.
    """
    n_edges = 0
    for c in range(grains.shape[0]):
        g = grains[c]
        k = column[g]
        f[k] *= alpha
        cols[c] = k
        for j in range(parent_ptr[g], parent_ptr[g + 1]):
            p = parent_idx[j]
            pos = reroute(p, parent_edge[j], g, child_ptr, child_idx, share, cracked, variates, pos)
            for e in range(child_ptr[p], child_ptr[p + 1]):
                edges[n_edges] = e
                n_edges += 1
    return pos, n_edges


@njit(cache=True, nogil=True)
def threshold_crack_logged(grains, alpha, child_ptr, child_idx, parent_ptr, parent_idx, parent_edge, column,
                           f, share, cracked, variates, pos):  # fmt: skip
    """:func:`threshold_crack` in one call, for a plain-Python rule's ``super().crack()``.

    Returns ``(pos, n_edges, cols, edges)``: the new ``pos``, and the columns
    and the first ``n_edges`` edges written, as :func:`threshold_crack` leaves
    them. Where fewer variates are left after ``pos`` than it can take
    (:func:`threshold_crack_need`), it changes nothing and returns
    ``(-1, need, ...)``: the caller refills the stream and calls again.
    """
    need, links = threshold_crack_need(grains, parent_ptr, parent_idx, child_ptr)
    cols = np.empty(grains.shape[0], dtype=np.int64)
    edges = np.empty(need + links, dtype=np.int64)
    if variates.shape[0] - pos < need:
        return -1, need, cols, edges
    pos, n_edges = threshold_crack(grains, alpha, child_ptr, child_idx, parent_ptr, parent_idx, parent_edge,
                                   column, f, share, cracked, variates, pos, cols, edges)  # fmt: skip
    return pos, n_edges, cols, edges


def with_globals(py: Any, name: str | None = None, **constants: Any) -> Any:
    """The Python function ``py`` again, named ``name``, whose globals ``constants`` replace."""
    name = name or py.__name__
    func = types.FunctionType(py.__code__, {**py.__globals__, **constants}, name, py.__defaults__)
    func.__qualname__ = name
    func.__doc__ = f"``{py.__name__}`` compiled with {constants}."
    return func


def _copy(kernel: Any, name: str, **constants: Any) -> Any:
    """A copy of the njit ``kernel`` named ``name``, whose globals ``constants`` replace.

    The copy has the kernel's code, so it runs the same arithmetic; its
    constants (:data:`ROWS`, :data:`EXTRAS`, or a kernel it calls) choose
    which branches numba compiles. Its own name gives it its own entries in
    numba's on-disk cache (they are named after the function's qualified name).
    """
    return njit(cache=True, nogil=True)(with_globals(kernel.py_func, name, **constants))


recompute_rows_square = _copy(recompute_rows, "recompute_rows_square", ROWS="square")
recompute_rows_band = _copy(recompute_rows, "recompute_rows_band", ROWS="band")
_UPDATES = {
    "square": _copy(_update, "_update_square", ROWS="square", recompute_rows=recompute_rows_square),
    "band": _copy(_update, "_update_band", ROWS="band", recompute_rows=recompute_rows_band),
    "graph": _copy(_update, "_update_graph", ROWS="none"),
}
#: :func:`run` per update, compiling only that path and no plain-Python events nor the check
#: (``run`` itself has them all): a run compiles, or loads from numba's cache, what it takes.
RUNS = {
    path: _copy(run, f"run_{path}", ROWS=rows, EXTRAS=False, _update=_UPDATES[path], **rows_update)
    for path, rows, rows_update in (
        ("square", "square", {"recompute_rows": recompute_rows_square}),
        ("band", "band", {"recompute_rows": recompute_rows_band}),
        ("graph", "none", {}),
    )
}
#: Square rows that may switch to band rows (a component's own hook can write any split): the
#: square copy of the row update until a split is not (q, 1 - q), the band copy after (two
#: functions, each compiled as in its own path's copy), no plain-Python events nor the check.
_UPDATES["switch"] = _copy(_update, "_update_switch", ROWS="switch", recompute_rows=recompute_rows_square)
RUNS["switch"] = _copy(
    run,
    "run_switch",
    ROWS="switch",
    EXTRAS=False,
    _update=_UPDATES["switch"],
    recompute_rows=recompute_rows_square,
)

# A first run on a full disk compiles the kernels in memory instead of failing (compilation.py).
tolerate_cache_failures(globals())
