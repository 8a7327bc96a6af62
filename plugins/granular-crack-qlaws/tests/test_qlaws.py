"""granular-crack-qlaws: registration, the laws' moments, conformance and whole runs."""

from __future__ import annotations

import numpy as np
import pytest
from granular_crack_qlaws import BetaQ, TriangularQ, TwoPointQ
from hypothesis import given, settings
from hypothesis import strategies as st

import granular_crack as gc
from granular_crack.registry import Registry
from granular_crack.testing import check_scene, check_transfer_rule, scenes

LAWS = {"beta": {"a": 2.0}, "two-point": {}, "triangular": {}}


def test_the_entry_point_registers_the_three_laws() -> None:
    registry = Registry(load_entry_points=True)
    entries = {e.name: e for e in registry.entries("q_distribution")}
    for name, cls in (("beta", BetaQ), ("two-point", TwoPointQ), ("triangular", TriangularQ)):
        assert entries[name].cls is cls
        assert entries[name].distribution == "granular-crack-qlaws"
        assert entries[name].source.entry_point == "qlaws = granular_crack_qlaws.plugin"


def test_beta_law_has_mean_half_and_variance_one_over_4_2a_plus_1() -> None:
    q = BetaQ(a=2.0).sample(np.random.default_rng(1), 200_000)
    assert q.mean() == pytest.approx(0.5, abs=3e-3)
    assert q.var() == pytest.approx(1 / 20, rel=2e-2)


def test_two_point_law_takes_exactly_the_two_values() -> None:
    q = TwoPointQ(beta=0.25).sample(np.random.default_rng(1), 10_000)
    assert set(np.unique(q)) == {0.375, 0.625}
    assert abs((q == 0.375).mean() - 0.5) < 0.02


def test_triangular_law_lies_in_the_range_with_variance_beta_squared_over_24() -> None:
    q = TriangularQ(beta=0.5).sample(np.random.default_rng(1), 200_000)
    assert q.min() >= 0.25 and q.max() <= 0.75
    assert q.var() == pytest.approx(0.25 / 24, rel=2e-2)


def test_beta_law_rejects_a_non_positive_shape_naming_it() -> None:
    scene = gc.Scene(width=5, height=5, alpha=0.5, beta=0.2, q_distribution="beta", q_params={"a": -1.0})
    with pytest.raises(ValueError, match=r"q distribution 'beta': a=-1.0 is not allowed: a must be"):
        gc.simulate(scene)
    with pytest.raises(ValueError, match=r"has no parameter 'b'; its parameters are: a"):
        gc.simulate(
            gc.Scene(width=5, height=5, alpha=0.5, beta=0.2, q_distribution="beta", q_params={"b": 1})
        )


@pytest.mark.parametrize("name", sorted(LAWS))
def test_each_law_conforms(name: str) -> None:
    scene = gc.Scene(
        width=12, height=12, alpha=0.9, beta=0.25, seed=4, max_avalanches=60,
        q_distribution=name, q_params=LAWS[name],
    )  # fmt: skip
    report = check_scene(scene)
    assert "python and compiled paths agree" in report.passed
    assert not report.skipped


@settings(max_examples=15, deadline=None)
@given(
    data=st.data(),
    name=st.sampled_from(sorted(LAWS)),
)
def test_each_law_conforms_on_random_scenes(data: st.DataObject, name: str) -> None:
    scene = data.draw(scenes(q_distribution=name, q_params=LAWS[name]))
    check_scene(scene)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_samples_are_deterministic_and_in_range(name: str) -> None:
    registry = Registry(load_entry_points=True)
    scene = gc.Scene(width=5, height=5, alpha=0.5, beta=1.0, q_distribution=name, q_params=LAWS[name])
    check_transfer_rule(registry.get("q_distribution", name).from_scene(scene, registry), seed=7)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_a_scene_with_each_law_runs_to_its_stop_rule_on_the_default_engine(name: str) -> None:
    scene = gc.Scene(
        width=40, height=40, alpha=0.9, beta=0.25, seed=1, max_avalanches=300,
        q_distribution=name, q_params=LAWS[name],
    )  # fmt: skip
    result = gc.simulate(scene)
    assert result.backend == "numba"
    assert result.stop_reason == "max_avalanches"
    assert result.n_avalanches == 300


def test_a_bad_law_parameter_in_a_scene_file_names_its_line(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The law rejects a = -1 only when it is built; the error still names q_params and its line."""
    from click.testing import CliRunner

    from granular_crack.cli import main

    path = tmp_path / "pile.toml"
    path.write_text('width = 10\nheight = 10\nalpha = 0.9\nbeta = 0.25\n'
                    'q_distribution = "beta"\nq_params.a = -1\n')  # fmt: skip
    res = CliRunner().invoke(main, ["scene", "check", str(path)])
    assert res.exit_code == 1
    assert f"{path}:6: q_params: q distribution 'beta': a=-1 is not allowed" in res.output
