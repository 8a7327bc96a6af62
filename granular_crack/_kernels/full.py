"""Full-recomputation kernels: the whole stress field after every sweep.

The straightforward compiled engine, and the baseline the incremental one
is measured against. Same arithmetic, in the same order, as the reference
backend, so both give the same field bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from granular_crack._kernels.compilation import tolerate_cache_failures

# Kernel return codes: 0..3 index trace.STOP_REASONS; NEED_VARIATES asks the
# caller to refill the variate buffer (state_i[I_NEED] of them) and call again.
NEED_VARIATES = -1

# Layout of the integer state vector, kept between kernel calls.
I_T, I_PHASE, I_TRIGGER, I_POS, I_CRACKED, I_SIZE, I_SWEEPS, I_NEED = range(8)
N_STATE_I = 8
# Phases: between avalanches, first sweep pending (trigger included), later sweep pending.
PH_LOAD, PH_FIRST, PH_SWEEP = 0, 1, 2

# f is renormalised by an exact power of two (see engine/state.py, the one definition).
from granular_crack.engine.state import LOST_BELOW, RENORMALISE_BELOW, RENORMALISE_BY  # noqa: E402

# The incremental kernel's max structure of stress / threshold: a max per block of 2**BLOCK_SHIFT
# grains and per superblock of 2**SUPER_SHIFT blocks (incremental.refresh_blocks keeps it,
# hooks.most_loaded reads it). Defined here, which both import.
BLOCK_SHIFT = 5
SUPER_SHIFT = 6


@njit(cache=True, nogil=True)
def top_block(bmax, smax):
    """``(peak, b)``: the largest block max and the lowest block holding it; ``(0.0, -1)`` if none > 0.

    The one search of the max structure's top, so that ``incremental.resolve_top``
    makes exact the very block that ``hooks.most_loaded`` then reads.
    """
    peak = 0.0
    sb = -1
    for s in range(smax.shape[0]):
        if smax[s] > peak:
            peak = smax[s]
            sb = s
    if sb < 0:
        return 0.0, -1
    b = sb << SUPER_SHIFT
    while bmax[b] != peak:
        b += 1
    return peak, b


@njit(cache=True, nogil=True)
def propagate(parent_ptr, parent_idx, parent_edge, column, f, share, stress):
    """Fill ``stress (N,)`` from ``f (L,)`` and ``share (E,)``; grains in topological order."""
    for g in range(stress.shape[0]):
        a = parent_ptr[g]
        b = parent_ptr[g + 1]
        if a == b:
            stress[g] = f[column[g]]
        else:
            # From the first term, not from 0.0 (a float64 literal): the sum is then kept in the
            # field's precision, as the band rows' vectorised passes keep it, so that a float32
            # field of three or more parents is the same however it was computed.
            total = share[parent_edge[a]] * stress[parent_idx[a]]
            for j in range(a + 1, b):
                total = total + share[parent_edge[j]] * stress[parent_idx[j]]
            stress[g] = total


@njit(cache=True, nogil=True, inline="always")
def stop_code(n_cracked, n, t, max_fraction, max_avalanches, f, alpha):
    """The stop rule before avalanche ``t + 1``: an index of trace.STOP_REASONS, or -1 to go on.

    ``precision_limit`` (4): with ``0 < alpha < 1`` no column force is 0 in
    exact arithmetic, so an ``f`` below ``LOST_BELOW`` is one that fell out of
    float64's range and was dropped (:func:`renormalise`); what follows would
    not be the model's run. The same test as ``ThresholdCrackRule.load_lost``.
    """
    if n_cracked == n:
        return 0
    if n_cracked / n >= max_fraction:
        return 1
    if t >= max_avalanches:
        return 2
    if 0.0 < alpha < 1.0:
        for k in range(f.shape[0]):
            if f[k] < LOST_BELOW:
                return 4
    return -1


@njit(cache=True, nogil=True)
def close_avalanche(t, scale, f, n, state_i, out_sizes, out_sweeps, out_nu, out_force_after):
    """Record the end of avalanche ``t`` and set the phase to loading.

    Once per avalanche, so a call (not inlined) costs nothing that matters.
    """
    out_sizes[t - 1] = state_i[I_SIZE]
    out_sweeps[t - 1] = state_i[I_SWEEPS]
    out_nu[t - 1] = state_i[I_CRACKED] / n
    out_force_after[t - 1] = scale * column_mean(f)
    state_i[I_PHASE] = PH_LOAD


@njit(cache=True, nogil=True)
def renormalise(f, below, by, lost_below):
    """Keep the piston ``f`` in range after an avalanche; True if it changed (recompute the field).

    The compiled twin of ``engine.state.renormalise``: entries in
    ``(0, lost_below)`` become 0, then ``f`` is multiplied by ``by`` while its
    largest entry is below ``below``. Once per avalanche, O(L).
    """
    changed = False
    peak = 0.0
    for k in range(f.shape[0]):
        if 0.0 < f[k] < lost_below:
            f[k] = 0.0
            changed = True
        peak = max(peak, f[k])
    while 0.0 < peak < below:
        for k in range(f.shape[0]):
            f[k] *= by
        peak *= by
        changed = True
    return changed


@njit(cache=True, nogil=True)
def open_avalanche(t, scale, trigger, f, state_i, state_f, out_force, out_trigger):
    """Start avalanche ``t + 1`` at ``scale`` from ``trigger``: record its force; return ``t + 1``.

    The twin of :func:`close_avalanche`; once per avalanche, so a call costs nothing that matters.
    """
    state_f[0] = scale
    t += 1
    state_i[I_T] = t
    out_force[t - 1] = scale * column_mean(f)
    out_trigger[t - 1] = trigger
    state_i[I_TRIGGER] = trigger
    state_i[I_SIZE] = 0
    state_i[I_SWEEPS] = 0
    return t


@njit(cache=True, nogil=True)
def column_mean(f):
    total = 0.0
    for k in range(f.shape[0]):
        total += f[k]
    return total / f.shape[0]


@njit(cache=True, nogil=True)
def reroute(parent, edge, grain, child_ptr, child_idx, share, cracked, variates, pos):
    """Move ``grain``'s share of ``parent`` to its other intact children; return new ``pos``.

    The twin of ``granular_crack.crack.threshold.reroute``.
    """
    a = child_ptr[parent]
    b = child_ptr[parent + 1]
    n_other = 0
    total = 0.0
    last = -1
    for e in range(a, b):
        c = child_idx[e]
        if c != grain and not cracked[c]:
            n_other += 1
            total += share[e]
            last = e
    if n_other == 0:
        rem = 1.0
        for e in range(a, b - 1):
            share[e] = rem * variates[pos]
            # A float32 share can round above rem (a variate within 2**-24 of 1): rem stays >= 0,
            # so no later share is negative. In float64 rem * v <= rem, and this never acts.
            rem = max(rem - share[e], 0.0)
            pos += 1
        share[b - 1] = rem
        return pos
    moved = share[edge]
    share[edge] = 0.0
    for e in range(a, b):
        c = child_idx[e]
        if e != last and c != grain and not cracked[c]:
            if total > 0.0:
                share[e] += moved * share[e] / total
            else:
                share[e] += moved / n_other
    rest = 0.0
    for e in range(a, b):
        if e != last:
            rest += share[e]
    # Rounding can make the others sum past 1 by an ulp (three or more children): a share is
    # never negative (the check on written shares refuses one), so the last then takes 0.
    last_share = 1.0 - rest
    share[last] = last_share if last_share > 0.0 else 0.0
    return pos


# Update orders: indices of granular_crack.crack.threshold.SCHEDULES.
PARALLEL, SEQUENTIAL, RANDOM = 0, 1, 2


@njit(cache=True, nogil=True)
def choice_index(key, counter, m):
    """``splitmix64(key, counter) mod m``: the twin of ``crack.threshold.choice_index``.

    ``key`` is a ``uint64``; every operand is unsigned so that numba wraps modulo 2**64.
    """
    z = key + (np.uint64(counter) + np.uint64(1)) * np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return np.int64((z ^ (z >> np.uint64(31))) % np.uint64(m))


@njit(cache=True, nogil=True)
def pick(candidates, m, schedule, stress, thresholds, key, n_cracked):
    """Index in ``candidates[:m]`` (ascending, ``m >= 2``) of the one grain that cracks.

    ``SEQUENTIAL``: the largest ``stress / threshold``, the first on a tie;
    ``RANDOM``: :func:`choice_index` of the grains cracked so far (the twin of
    ``ThresholdCrackRule.select``).
    """
    if schedule == RANDOM:
        return choice_index(key, n_cracked, m)
    best = 0
    top = stress[candidates[0]] / thresholds[candidates[0]]
    for c in range(1, m):
        r = stress[candidates[c]] / thresholds[candidates[c]]
        if r > top:
            top = r
            best = c
    return best


@njit(cache=True, nogil=True)
def run(
    child_ptr,
    child_idx,
    parent_ptr,
    parent_idx,
    parent_edge,
    column,
    f,
    share,
    stress,
    thresholds,
    cracked,
    crack_time,
    alpha,
    tie_tol,
    max_avalanches,
    max_fraction,
    variates,
    state_i,
    state_f,
    out_force,
    out_force_after,
    out_sizes,
    out_sweeps,
    out_nu,
    out_trigger,
    candidates,
    schedule,
    key,
):
    """Run avalanches (extremal loading, threshold crack rule) until a stop or a refill.

    ``schedule`` (``PARALLEL``, ``SEQUENTIAL`` or ``RANDOM``) and ``key``
    (``uint64``, the random schedule's :func:`choice_index` key) are the update order.

    Resumable: all progress lives in the arrays and in ``state_i`` /
    ``state_f`` (``state_f[0]`` is the scale), so after ``NEED_VARIATES`` the
    caller refills ``variates``, resets ``state_i[I_POS]`` and calls again.
    """
    n = stress.shape[0]
    keep_map = crack_time.shape[0] > 0
    limit_factor = 1.0 - tie_tol
    while True:
        if state_i[I_PHASE] == PH_LOAD:
            t = state_i[I_T]
            code = stop_code(state_i[I_CRACKED], n, t, max_fraction, max_avalanches, f, alpha)
            if code >= 0:
                return code
            peak = 0.0
            trigger = -1
            for g in range(n):
                if not cracked[g]:
                    r = stress[g] / thresholds[g]
                    if r > peak:
                        peak = r
                        trigger = g
            if trigger < 0:
                return 3
            scale = 1.0 / peak
            if not np.isfinite(scale):
                return 3
            t = open_avalanche(t, scale, trigger, f, state_i, state_f, out_force, out_trigger)
            state_i[I_PHASE] = PH_FIRST

        scale = state_f[0]
        t = state_i[I_T]
        first = state_i[I_PHASE] == PH_FIRST
        trigger = state_i[I_TRIGGER]
        m = 0
        need = 0
        for g in range(n):
            if not cracked[g] and (
                scale * stress[g] >= thresholds[g] * limit_factor or (first and g == trigger)
            ):
                candidates[m] = g
                m += 1
                for j in range(parent_ptr[g], parent_ptr[g + 1]):
                    p = parent_idx[j]
                    need += child_ptr[p + 1] - child_ptr[p] - 1
        if m == 0:
            close_avalanche(t, scale, f, n, state_i, out_sizes, out_sweeps, out_nu, out_force_after)
            if renormalise(f, RENORMALISE_BELOW, RENORMALISE_BY, LOST_BELOW):
                propagate(parent_ptr, parent_idx, parent_edge, column, f, share, stress)
            continue
        if schedule != PARALLEL and m > 1:  # one grain cracks; the next scan finds the others again
            g = candidates[pick(candidates, m, schedule, stress, thresholds, key, state_i[I_CRACKED])]
            candidates[0] = g
            m = 1
            need = 0
            for j in range(parent_ptr[g], parent_ptr[g + 1]):
                p = parent_idx[j]
                need += child_ptr[p + 1] - child_ptr[p] - 1
        pos = state_i[I_POS]
        if pos + need > variates.shape[0]:
            state_i[I_NEED] = need
            return NEED_VARIATES
        for c in range(m):
            g = candidates[c]
            cracked[g] = True
            if keep_map:  # an empty crack_time: the scene keeps no crack map
                crack_time[g] = t
        for c in range(m):
            g = candidates[c]
            f[column[g]] *= alpha
            for j in range(parent_ptr[g], parent_ptr[g + 1]):
                pos = reroute(
                    parent_idx[j], parent_edge[j], g, child_ptr, child_idx, share, cracked, variates, pos
                )
        state_i[I_POS] = pos
        state_i[I_CRACKED] += m
        state_i[I_SIZE] += m
        state_i[I_SWEEPS] += 1
        state_i[I_PHASE] = PH_SWEEP
        propagate(parent_ptr, parent_idx, parent_edge, column, f, share, stress)


# A first run on a full disk compiles the kernels in memory instead of failing (compilation.py).
tolerate_cache_failures(globals())
