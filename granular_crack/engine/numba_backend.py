"""The compiled backend: the run loop in a numba kernel, refilled with variates from Python."""

from __future__ import annotations

import numpy as np

from granular_crack._kernels import full
from granular_crack.crack.base import CrackRule
from granular_crack.engine.state import PileState
from granular_crack.engine.stream import VariateStream
from granular_crack.engine.trace import STOP_REASONS, Limits, Trace
from granular_crack.loading.base import LoadingProtocol


def supports(crack: CrackRule, loading: LoadingProtocol) -> str:
    """Why the compiled kernels cannot run these components, or ``""`` if they can."""
    if crack.kernel_parameters() is None:
        return f"crack rule {crack.name!r} has no compiled path (kernel_parameters() is None)"
    if not loading.compiled:
        return f"loading protocol {loading.name!r} has no compiled path"
    return ""


def run(
    state: PileState,
    stream: VariateStream,
    crack: CrackRule,
    loading: LoadingProtocol,
    limits: Limits,
) -> Trace:
    """Run avalanches in the compiled kernel until a stop rule fires."""
    why = supports(crack, loading)
    if why:
        raise ValueError(f"backend='numba' cannot run this scene: {why}; use backend='reference'")
    params = crack.kernel_parameters()
    assert params is not None
    alpha, tie_tol = params
    g = state.graph
    n = g.n_grains
    trace = Trace.empty(limits.capacity(n))
    max_av, max_frac = limits.kernel_args(n)
    full.propagate(g.parent_ptr, g.parent_idx, g.parent_edge, g.column, state.f, state.share, state.stress)
    state_i = np.zeros(full.N_STATE_I, dtype=np.int64)
    state_i[full.I_CRACKED] = int(state.cracked.sum())
    state_f = np.zeros(1, dtype=np.float64)
    candidates = np.empty(n, dtype=np.int64)
    stream.ensure(1)
    while True:
        state_i[full.I_POS] = stream.pos
        code = full.run(
            g.child_ptr, g.child_idx, g.parent_ptr, g.parent_idx, g.parent_edge, g.column,
            state.f, state.share, state.stress, state.thresholds, state.cracked, state.crack_time,
            alpha, tie_tol, max_av, max_frac,
            stream.buffer, state_i, state_f,
            trace.force, trace.force_after, trace.sizes, trace.sweeps, trace.cracked_fraction,
            trace.trigger, candidates,
        )  # fmt: skip
        stream.pos = int(state_i[full.I_POS])
        if code != full.NEED_VARIATES:
            break
        stream.ensure(int(state_i[full.I_NEED]))
    state.scale = float(state_f[0])
    return trace.finish(int(state_i[full.I_T]), STOP_REASONS[code])
