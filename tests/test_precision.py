"""Tiny ``alpha``: float64's range and the ``precision_limit`` stop (docs/model.md, "Stopping").

``f -> alpha f`` makes a column cracked ``k`` times more than another carry
``alpha^k`` times its force; below ``1e-308`` of the others float64 cannot hold
it. The oracle is the same run in decimal arithmetic (40 digits, exponents down
to ``1e-999999``), which no ``alpha > 0`` underflows. Shares and redraws do not
depend on the forces, so the oracle takes them from the plain-Python crack
consequences (``engine.state.crack_threshold``, the reference backend's) and
carries only ``f`` and the field in decimals.
"""

from __future__ import annotations

import warnings
from decimal import Context, Decimal, localcontext

import attrs
import numpy as np
import pytest
from numpy.typing import NDArray

import granular_crack as gc
from granular_crack.components import build
from granular_crack.engine import PrecisionLimitWarning
from granular_crack.engine.driver import initial_state
from granular_crack.engine.state import crack_threshold

TIE_TOL = Decimal(float("1e-12"))  # the threshold rule's default tie_tol, exactly the float the rule holds


def exact_run(scene: gc.Scene) -> tuple[list[int], NDArray[np.int64], str]:
    """``(sizes, crack_time, stop_reason)`` of ``scene`` in decimals (threshold rule, extremal loading).

    ``crack_time`` ``(N,)``: the avalanche each grain cracked in, 0 if none.
    """
    state, stream = initial_state(scene, build(scene))
    g = state.graph
    order = np.argsort(g.level, kind="stable").tolist()
    alpha = Decimal(scene.alpha)  # the exact binary value of the float
    thresholds = [Decimal(x) for x in state.thresholds.tolist()]
    f = [Decimal(1)] * g.n_columns
    sizes: list[int] = []
    crack_time = np.zeros(g.n_grains, dtype=np.int64)

    def ratios() -> list[Decimal | None]:
        share = [Decimal(x) for x in state.share.tolist()]
        stress: list[Decimal] = [Decimal(0)] * g.n_grains
        for u in order:
            lo, hi = int(g.parent_ptr[u]), int(g.parent_ptr[u + 1])
            if lo == hi:
                stress[u] = f[int(g.column[u])]
            else:
                stress[u] = sum(
                    (share[int(g.parent_edge[j])] * stress[int(g.parent_idx[j])] for j in range(lo, hi)),
                    Decimal(0),
                )
        return [None if state.cracked[u] else stress[u] / thresholds[u] for u in range(g.n_grains)]

    with localcontext(Context(prec=40, Emin=-999999, Emax=999999)):
        while True:
            if state.cracked.all():
                return sizes, crack_time, "all_cracked"
            r = ratios()
            peak = max(x for x in r if x is not None)
            if peak == 0:
                return sizes, crack_time, "no_load"
            trigger = r.index(peak)
            bound = peak * (1 - TIE_TOL)  # scale * stress >= threshold (1 - tie_tol), scale = 1 / peak
            at = {u for u, x in enumerate(r) if x is not None and x >= bound} | {trigger}
            size = 0
            while at:
                grains = np.array(sorted(at), dtype=np.int64)
                state.cracked[grains] = True
                crack_time[grains] = len(sizes) + 1
                crack_threshold(state, grains, scene.alpha, stream)
                for u in grains.tolist():
                    f[int(g.column[u])] *= alpha
                size += len(grains)
                r = ratios()
                at = {u for u, x in enumerate(r) if x is not None and x >= bound}
            sizes.append(size)


def run(scene: gc.Scene, backend: str) -> gc.Result:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PrecisionLimitWarning)
        return gc.simulate(scene, backend=backend)


@pytest.mark.parametrize("backend", ["numba", "reference"])
@pytest.mark.parametrize(("alpha", "seed"), [(5e-324, 5), (1e-300, 1), (1e-300, 2), (1e-100, 3), (1e-40, 4)])
def test_tiny_alpha_is_exact_up_to_its_stop(alpha: float, seed: int, backend: str) -> None:
    scene = gc.Scene(width=9, height=9, alpha=alpha, beta=1.0, seed=seed)
    r = run(scene, backend)
    sizes, crack_time, reason = exact_run(scene)
    assert reason == "all_cracked"  # in exact arithmetic every grain cracks
    if alpha <= 1e-300:  # two cracks in one column put its force out of float64's range
        assert r.stop_reason == "precision_limit", "a run cut short by float64 must not claim no_load"
    assert r.stop_reason in ("precision_limit", "all_cracked")
    t = len(r.sizes)
    assert t < len(sizes) if r.stop_reason == "precision_limit" else t == len(sizes)
    np.testing.assert_array_equal(r.sizes, sizes[:t])
    # The grains cracked so far, each in the same avalanche (triggers may differ on float ties).
    np.testing.assert_array_equal(r.crack_time.ravel(), np.where(crack_time <= t, crack_time, 0))


@pytest.mark.parametrize(("alpha", "beta"), [(1e-3, 1.0), (0.5, 1.0), (1e-12, 0.25), (0.0, 1.0)])
def test_alpha_in_range_gives_the_exact_run(alpha: float, beta: float) -> None:
    scene = gc.Scene(width=9, height=9, alpha=alpha, beta=beta, seed=7)
    sizes, crack_time, reason = exact_run(scene)
    for backend in ("numba", "reference"):
        r = run(scene, backend)
        assert r.stop_reason == reason  # alpha = 0: a true no_load, not precision_limit
        np.testing.assert_array_equal(r.sizes, sizes)
        np.testing.assert_array_equal(r.crack_time.ravel(), crack_time)


def test_precision_limit_warns_once_with_the_nu_it_stopped_at() -> None:
    scene = gc.Scene(width=9, height=9, alpha=1e-300, beta=1.0, seed=1)
    with pytest.warns(PrecisionLimitWarning, match=r"precision_limit at nu=0\.\d+.*larger alpha") as rec:
        r = gc.simulate(scene)
    assert len([w for w in rec if issubclass(w.category, PrecisionLimitWarning)]) == 1
    assert f"nu={r.cracked_fraction[-1]:.4g}" in str(rec[0].message)


def test_precision_limit_survives_save_and_load(tmp_path) -> None:  # type: ignore[no-untyped-def]
    r = run(gc.Scene(width=9, height=9, alpha=1e-300, beta=1.0, seed=1), "numba")
    path = tmp_path / "r.h5"
    gc.save(r, path)
    assert gc.load(path).stop_reason == "precision_limit"


def test_float32_on_three_parents_stays_exact_and_resumes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """On three-children the float32 field had drifted from its full recomputation after the first
    sweep (the recomputation summed three parents in float64, the band rows in float32): check_every
    failed and a resumed run differed. Now every kernel sums in the field's precision."""
    pytest.importorskip("granular_crack_geometry")
    from granular_crack.engine.checkpoint import Checkpointed

    scene = gc.Scene(width=30, height=30, alpha=0.9, beta=0.3, seed=2, lattice="three-children",
                     precision="float32")  # fmt: skip
    whole = gc.simulate(attrs.evolve(scene, check_every=1))
    assert whole.stop_reason == "all_cracked" and whole.n_avalanches > 20
    run = Checkpointed(scene)
    while not run.done:
        run.advance(7)
        run = Checkpointed.restore(run.save(tmp_path / "c.ckpt"), scene)
    resumed = run.result()
    np.testing.assert_array_equal(resumed.crack_time, whole.crack_time)
    np.testing.assert_array_equal(resumed.force, whole.force)
    # float32 is its own model, near the float64 one: here the same avalanches
    exact = gc.simulate(attrs.evolve(scene, precision="float64"))
    np.testing.assert_array_equal(whole.sizes, exact.sizes)
    np.testing.assert_allclose(whole.force, exact.force, rtol=1e-5)
