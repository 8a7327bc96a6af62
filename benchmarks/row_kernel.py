"""Cost per grain of the row update alone, on whole rows where every grain changes.

    .venv/bin/python benchmarks/row_kernel.py [--widths 200 500 1000]

Both row modes: ``square`` (the rotated square lattice's vectorised loop)
and ``band`` (any lattice of rows that declares its stencil, a pass per parent slot).

Calls ``incremental.recompute_rows`` on an L x L pile of the paper's scene
with row 0 wholly dirty and every ``f`` scaled, so that the whole field is
recomputed row by row: the arithmetic and memory traffic of the vectorised
loops without the per-row overhead of short arcs. docs/performance.md
compares it with the time per grain of a real run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from granular_crack._kernels import incremental
from granular_crack.components import build
from granular_crack.engine import initial_state, numba_backend
from granular_crack.scene import Scene


def ns_per_grain(width: int, band: bool, passes_per_grain: float = 2e8) -> tuple[float, int]:
    scene = Scene(width=width, height=width, alpha=0.9, beta=0.25, seed=1)
    components = build(scene)
    state, _ = initial_state(scene, components)
    g = state.graph
    n = g.n_grains
    has = np.diff(g.child_ptr) > 0
    q = np.zeros(n)
    q[has] = state.share[g.child_ptr[:-1][has]]
    f = state.f.copy()
    stress = np.empty(n)
    numba_backend.initial_field(g, f, state.share, stress)
    row_lo = np.zeros(width, dtype=np.int64)
    row_n = np.zeros(width, dtype=np.int64)
    bounds = np.zeros(2, dtype=np.int64)
    bstale = np.zeros(incremental.n_blocks(n), dtype=np.uint8)
    stale = np.empty(incremental.n_blocks(n), dtype=np.int64)
    state_i = np.zeros(incremental.N_STATE_I, dtype=np.int64)
    candidates = np.empty(n, dtype=np.int64)
    tmp = np.empty(width)
    limit = 1.0 - scene.tie_tol
    assert g.stencil is not None
    reach = g.stencil.layout() if band else g.stencil.reach()
    in_share, _ = numba_backend.band_shares(g, state.share)  # by parent slot (band mode)

    def once(factor: float) -> None:
        f[:] *= factor  # every column changes, so every grain of every row does
        row_lo[0], row_n[0] = 0, width
        bounds[:] = 0
        bstale[:] = 0
        state_i[incremental.I_NSTALE] = 0
        incremental.recompute_rows(
            width, f, q, stress, state.thresholds, state.cracked, 1e-9, limit,
            row_lo, row_n, bounds, bstale, stale, state_i, candidates, tmp, limit, 0.0, 1.0,
            band, reach, g.parent_ptr, g.parent_idx, g.column, in_share,
        )  # fmt: skip

    once(0.9)  # compile
    passes = max(3, int(passes_per_grain // n))
    start = time.perf_counter()
    for k in range(passes):
        once(0.9 if k % 2 else 1 / 0.9)
    return (time.perf_counter() - start) / passes / n * 1e9, passes


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument(
        "--widths", type=int, nargs="+", default=[200, 500, 1000], help="pile sides L (L x L piles)"
    )
    args = parser.parse_args()
    for band in (False, True):
        for width in args.widths:
            ns, passes = ns_per_grain(width, band)
            mode = "band" if band else "square"
            print(f"{mode:6} L = {width}: {ns:.2f} ns per grain ({passes} passes over the whole field)")


if __name__ == "__main__":
    main()
