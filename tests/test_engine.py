"""The engine end to end: determinism, backends agree, termination at the extremes."""

from __future__ import annotations

import attrs
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import granular_crack as gc

STOP_REASONS = {"all_cracked", "max_cracked_fraction", "max_avalanches", "no_load", "precision_limit"}


def check_consistent(r: gc.Result) -> None:
    """What must hold of any result, whatever the scene."""
    assert r.stop_reason in STOP_REASONS
    t = r.n_avalanches
    for name in ("force", "force_after", "cracked_fraction"):
        assert np.isfinite(getattr(r, name)).all(), name
    assert r.crack_time.shape == (r.scene.height, r.scene.width)
    assert (r.sizes >= 1).all() and (r.sweeps >= 1).all()
    assert r.sizes.sum() == np.count_nonzero(r.crack_time)
    assert r.crack_time.min() >= 0 and r.crack_time.max() <= t
    np.testing.assert_array_equal(np.bincount(r.crack_time.ravel(), minlength=t + 1)[1:], r.sizes)
    n = r.scene.n_grains
    np.testing.assert_allclose(r.cracked_fraction, np.cumsum(r.sizes) / n)
    assert (r.force >= 0).all() and (r.force_after <= r.force * (1 + 1e-12)).all()
    if r.stop_reason == "all_cracked":
        assert (r.crack_time > 0).all()
    if r.stop_reason == "max_avalanches":
        assert t == r.scene.max_avalanches


scenes = st.builds(
    gc.Scene,
    width=st.integers(3, 40),
    height=st.integers(1, 40),
    alpha=st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0.0, 1.0)),
    beta=st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0.0, 1.0)),
    seed=st.integers(0, 2**63 - 1),  # the largest seed a scene allows
    max_avalanches=st.one_of(st.none(), st.integers(1, 150)),
    max_cracked_fraction=st.one_of(st.none(), st.floats(0.05, 1.0)),
)


@settings(max_examples=80)
@given(scenes)
def test_reference_and_numba_agree(scene: gc.Scene) -> None:
    if scene.max_avalanches is None and scene.max_cracked_fraction is None and scene.n_grains > 400:
        scene = attrs.evolve(scene, max_avalanches=150)
    ref = gc.simulate(scene, backend="reference")
    fast = gc.simulate(scene, backend="numba")
    check_consistent(ref)
    assert fast.stop_reason == ref.stop_reason
    np.testing.assert_array_equal(fast.crack_time, ref.crack_time)
    np.testing.assert_array_equal(fast.sizes, ref.sizes)
    np.testing.assert_array_equal(fast.sweeps, ref.sweeps)
    np.testing.assert_array_equal(fast.trigger, ref.trigger)
    for name in ("force", "force_after", "cracked_fraction"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)


@pytest.mark.parametrize("backend", ["reference", "numba"])
def test_the_same_scene_twice_gives_the_same_run(backend: str) -> None:
    scene = gc.Scene(width=30, height=25, alpha=0.7, beta=0.4, seed=11, max_avalanches=200)
    a, b = gc.simulate(scene, backend=backend), gc.simulate(scene, backend=backend)
    for name in ("force", "force_after", "sizes", "sweeps", "cracked_fraction", "trigger", "crack_time"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    c = gc.simulate(attrs.evolve(scene, seed=12), backend=backend)
    assert not np.array_equal(a.crack_time, c.crack_time)


@pytest.mark.parametrize("backend", ["reference", "numba"])
@pytest.mark.parametrize("alpha", [0.0, 1.0, 0.5])
@pytest.mark.parametrize("beta", [0.0, 1.0, 0.3])
@pytest.mark.parametrize(("width", "height"), [(3, 1), (3, 7), (12, 1), (9, 10)])
def test_every_extreme_run_terminates_cleanly(
    backend: str, alpha: float, beta: float, width: int, height: int
) -> None:
    scene = gc.Scene(width=width, height=height, alpha=alpha, beta=beta, seed=5)
    r = gc.simulate(scene, backend=backend)
    check_consistent(r)
    assert r.stop_reason in {"all_cracked", "no_load"}
    if alpha == 0.0:
        # once every column has cracked, no force reaches an intact grain
        assert r.stop_reason == "no_load" or (r.crack_time > 0).all()


def test_beta_zero_cracks_everything_in_one_sweep() -> None:
    r = gc.simulate(gc.Scene(width=8, height=6, alpha=0.9, beta=0.0))
    np.testing.assert_array_equal(r.sizes, [48])
    np.testing.assert_array_equal(r.sweeps, [1])
    assert r.stop_reason == "all_cracked"


def test_alpha_zero_stops_when_no_intact_grain_is_loaded() -> None:
    r = gc.simulate(gc.Scene(width=20, height=20, alpha=0.0, beta=0.5, seed=3))
    assert r.stop_reason == "no_load"
    assert (r.crack_time == 0).any()


def test_height_one_is_a_row_of_top_grains() -> None:
    r = gc.simulate(gc.Scene(width=5, height=1, alpha=0.5, beta=0.5))
    # f = 1 everywhere: one avalanche of 5 tied grains
    np.testing.assert_array_equal(r.sizes, [5])
    np.testing.assert_allclose(r.force, [1.0])


@pytest.mark.parametrize("backend", ["reference", "numba"])
def test_stop_rules(backend: str) -> None:
    base = gc.Scene(width=20, height=20, alpha=0.9, beta=0.25, seed=2, backend=backend)
    r = gc.simulate(attrs.evolve(base, max_avalanches=17))
    assert r.stop_reason == "max_avalanches" and r.n_avalanches == 17
    r = gc.simulate(attrs.evolve(base, max_cracked_fraction=0.5))
    assert r.stop_reason == "max_cracked_fraction"
    assert r.cracked_fraction[-1] >= 0.5 > r.cracked_fraction[-2]
    r = gc.simulate(base)
    assert r.stop_reason == "all_cracked" and r.cracked_fraction[-1] == 1.0


def test_stress_field_before_any_crack() -> None:
    scene = gc.Scene(width=13, height=9, alpha=0.9, beta=0.7, seed=4)
    w = gc.stress_field(scene)
    assert w.shape == (9, 13)
    np.testing.assert_allclose(w.sum(axis=1), 13.0, rtol=1e-13)
    np.testing.assert_array_equal(w[0], 1.0)
    # the first avalanche starts at the largest stress of this very field
    r = gc.simulate(attrs.evolve(scene, max_avalanches=1))
    np.testing.assert_allclose(r.force[0], 1.0 / w.max(), rtol=1e-14)
    assert r.trigger[0] == np.argmax(w)


def test_uniform_q_stays_inside_its_interval() -> None:
    w = gc.stress_field(gc.Scene(width=3, height=2, alpha=0.5, beta=0.0))
    np.testing.assert_array_equal(w, 1.0)


def test_the_papers_headline_figure() -> None:
    """200 x 200, alpha 0.9, beta 0.25: F fluctuates around F_av ~ 0.55 from t = 1000 to 5000,
    after a transient where it drops and rises again."""
    scene = gc.Scene(width=200, height=200, alpha=0.9, beta=0.25, seed=1, max_avalanches=5000)
    r = gc.simulate(scene)
    check_consistent(r)
    f_av = r.force[1000:5000].mean()
    assert 0.52 <= f_av <= 0.60
    # The transient: a drop below anything the stationary regime reaches
    # (50-avalanche running means; measured 0.467 against 0.503 at seed 1),
    # from a start above the plateau.
    smooth = np.convolve(r.force, np.ones(50) / 50, mode="valid")
    assert smooth[:500].min() < smooth[1000:].min() - 0.02
    assert r.force[:20].mean() > f_av


def test_a_subclass_that_overrides_the_rule_runs_its_override() -> None:
    """The kernel implements the paper's rule; an override must run as written (in Python, at its events)."""
    import warnings

    from granular_crack.crack import ThresholdCrackRule
    from granular_crack.engine import BackendFallbackWarning
    from granular_crack.loading import ExtremalLoading

    class NoReroute(ThresholdCrackRule):
        def crack(self, state, grains, stream):  # type: ignore[no-untyped-def]
            for g in grains.tolist():
                state.f[state.graph.column[g]] *= self.alpha

    class OtherThresholds(ThresholdCrackRule):
        def thresholds(self, graph, rng):  # type: ignore[no-untyped-def]
            return np.full(graph.n_grains, 2.0)

    class Loud(ExtremalLoading):
        def load(self, state):  # type: ignore[no-untyped-def]
            return super().load(state)

    assert NoReroute(alpha=0.9).kernel_parameters() is None
    assert OtherThresholds(alpha=0.9).kernel_parameters() == (0.9, 1e-12)
    assert ThresholdCrackRule(alpha=0.9).kernel_parameters() == (0.9, 1e-12)
    assert not Loud().compiled and ExtremalLoading().compiled

    from granular_crack.components import Components
    from granular_crack.engine import choose_backend
    from granular_crack.lattice import RotatedSquareLattice
    from granular_crack.transfer import QModel, UniformQ

    scene = gc.Scene(width=10, height=10, alpha=0.9, beta=0.3, max_avalanches=40)
    parts = dict(lattice=RotatedSquareLattice(width=10, height=10), transfer=QModel(UniformQ(beta=0.3)))
    with warnings.catch_warnings():
        warnings.simplefilter("error", BackendFallbackWarning)
        chosen = choose_backend(
            scene, Components(crack=NoReroute(alpha=0.9), loading=ExtremalLoading(), **parts)
        )
    assert chosen[0] == "numba"
    from granular_crack.engine import initial_state

    runs = []
    for backend in ("numba", "reference"):
        comps = Components(crack=NoReroute(alpha=0.9), loading=Loud(), **parts)
        state, stream = initial_state(scene, comps)
        runner = chosen[1] if backend == "numba" else choose_backend(scene, comps, "reference")[1]
        from granular_crack.engine.trace import Limits

        runner(state, stream, comps.crack, comps.loading, Limits(40, None))
        runs.append(state.crack_time.copy())
        # The override ran: no share moved.
        assert np.array_equal(state.share, initial_state(scene, comps)[0].share)
    np.testing.assert_array_equal(runs[0], runs[1])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        chosen = choose_backend(
            scene, Components(crack=OtherThresholds(alpha=0.9), loading=ExtremalLoading(), **parts)
        )
    assert chosen[0] == "numba"


@pytest.mark.parametrize("beta", [1e-6, 0.25, 0.5, 1.0])
def test_initial_q_lies_in_the_papers_interval(beta: float) -> None:
    from granular_crack.components import build
    from granular_crack.engine import initial_state

    scene = gc.Scene(width=50, height=40, alpha=0.9, beta=beta, seed=8)
    state, _ = initial_state(scene, build(scene))
    q = state.share[0::2]
    lo, hi = (1 - beta) / 2, (1 + beta) / 2
    assert q.min() >= lo and q.max() < hi
    # uniform: the sample fills the interval (2000 draws: the gaps at the ends are tiny)
    assert q.min() - lo < 0.01 * beta and hi - q.max() < 0.01 * beta
    assert abs(q.mean() - 0.5) < 0.03 * beta


@pytest.mark.parametrize(
    "option", [{"tolerance": 1e-6}, {"precision": "float32"}, {"force_step": 0.01}], ids=str
)
def test_the_reference_backend_refuses_numba_only_options(option: dict) -> None:
    scene = gc.Scene(width=10, height=10, alpha=0.9, beta=0.3, max_avalanches=5, **option)
    ((name, value),) = option.items()
    with pytest.raises(ValueError, match=rf"{name}={value!r} is implemented by the numba backend only"):
        gc.simulate(scene, backend="reference")
    assert gc.simulate(scene).n_avalanches == 5


@pytest.mark.parametrize("backend", ["numba", "reference"])
def test_a_scene_without_a_crack_map_runs_the_same_and_stores_none(backend: str, tmp_path) -> None:  # type: ignore[no-untyped-def]
    from granular_crack.io import load, save

    scene = gc.Scene(width=30, height=20, alpha=0.9, beta=0.3, seed=2, max_avalanches=120, backend=backend)
    full = gc.simulate(scene)
    light = gc.simulate(attrs.evolve(scene, crack_map=False))
    assert light.crack_time.size == 0 and full.crack_time.shape == (20, 30)
    for name in ("force", "force_after", "sizes", "sweeps", "cracked_fraction", "trigger"):
        np.testing.assert_array_equal(getattr(light, name), getattr(full, name), err_msg=name)
    back = load(save(light, tmp_path / "light.h5"))
    assert back.crack_time.size == 0 and not back.scene.crack_map
    np.testing.assert_array_equal(back.force, full.force)
    with pytest.raises(ValueError, match="crack_map=1 is not allowed: crack_map must be true or false"):
        attrs.evolve(scene, crack_map=1)
