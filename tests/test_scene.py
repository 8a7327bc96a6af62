"""Bad scene values are refused with a message naming the parameter, the value and the range."""

from __future__ import annotations

import re

import attrs
import pytest

import granular_crack as gc

GOOD = dict(width=10, height=10, alpha=0.9, beta=0.25, seed=1)

BAD = [
    ("width", 2, "integer >= 3"),
    ("width", 0, "integer >= 3"),
    ("width", 10.0, "integer >= 3"),
    ("width", True, "integer >= 3"),
    ("height", 0, "integer >= 1"),
    ("height", -5, "integer >= 1"),
    ("alpha", -0.1, r"\[0.0, 1.0\]"),
    ("alpha", 1.5, r"\[0.0, 1.0\]"),
    ("alpha", float("nan"), r"\[0.0, 1.0\]"),
    ("alpha", "0.5", r"\[0.0, 1.0\]"),
    ("beta", 1.0000001, r"\[0.0, 1.0\]"),
    ("beta", float("inf"), r"\[0.0, 1.0\]"),
    ("threshold", 0.0, r"finite number in \[1e-300, 1e\+300\]"),
    ("threshold", 1e-301, r"finite number in \[1e-300, 1e\+300\]"),
    ("threshold", 1e301, r"finite number in \[1e-300, 1e\+300\]"),
    ("threshold", -1.0, r"finite number in \[1e-300, 1e\+300\]"),
    ("threshold", float("inf"), r"finite number in \[1e-300, 1e\+300\]"),
    ("tie_tol", -1e-12, r"\[0.0, 0.001\]"),
    ("tie_tol", 0.5, r"\[0.0, 0.001\]"),
    ("seed", -1, r"integer in \[0, 9223372036854775807\]"),
    ("seed", 1.5, r"integer in \[0, 9223372036854775807\]"),
    ("seed", 2**64, r"integer in \[0, 9223372036854775807\]"),
    ("max_avalanches", 0, "integer >= 1"),
    ("max_cracked_fraction", 0.0, r"\(0.0, 1.0\]"),
    ("max_cracked_fraction", 1.2, r"\(0.0, 1.0\]"),
    ("backend", "cuda", "numba, reference"),
    ("record", "summary", "list of distinct, non-empty names"),
    ("record", ["summary", "summary"], "list of distinct, non-empty names"),
    ("record", [""], "list of distinct, non-empty names"),
]


@pytest.mark.parametrize(("name", "value", "allowed"), BAD, ids=[f"{n}={v!r}" for n, v, _ in BAD])
def test_bad_values_name_parameter_value_and_range(name: str, value: object, allowed: str) -> None:
    with pytest.raises(ValueError, match="^" + re.escape(f"{name}={value!r} is not allowed")) as err:
        gc.Scene(**{**GOOD, name: value})
    assert re.search(allowed, str(err.value)), str(err.value)


def test_good_extremes_are_accepted() -> None:
    for alpha in (0.0, 1.0):
        for beta in (0.0, 1.0):
            gc.Scene(width=3, height=1, alpha=alpha, beta=beta, max_cracked_fraction=1.0, tie_tol=0.0)


def test_scenes_are_frozen_and_evolve() -> None:
    s = gc.Scene(**GOOD)
    with pytest.raises(attrs.exceptions.FrozenInstanceError):
        s.alpha = 0.1  # type: ignore[misc]
    t = attrs.evolve(s, alpha=0.1)
    assert t.alpha == 0.1 and s.alpha == 0.9
    with pytest.raises(ValueError, match="alpha"):
        attrs.evolve(s, alpha=2.0)


def test_unknown_backend_at_simulate_time() -> None:
    with pytest.raises(ValueError, match="backend='gpu'"):
        gc.simulate(gc.Scene(**GOOD), backend="gpu")


def test_numpy_scalars_are_accepted_as_python_numbers() -> None:
    import numpy as np

    s = gc.Scene(width=np.int64(10), height=np.int32(4), alpha=np.float64(0.5), beta=1, seed=np.uint16(7))
    assert (s.width, s.height, s.alpha, s.beta, s.seed) == (10, 4, 0.5, 1.0, 7)
    assert type(s.width) is int and type(s.alpha) is float and type(s.beta) is float
    with pytest.raises(ValueError, match="width=True is not allowed"):
        gc.Scene(**{**GOOD, "width": True})
    with pytest.raises(ValueError, match="is not allowed: width must be an integer"):
        gc.Scene(**{**GOOD, "width": np.float64(10.0)})


def test_numpy_scalars_are_accepted_as_component_parameters() -> None:
    """Before, np.float32 and np.int64 were refused with "alpha=np.int64(1) is not allowed: alpha
    must be a finite number in [0.0, 1.0]", in *_params and on component objects alike."""
    import numpy as np

    from granular_crack.crack import ThresholdCrackRule
    from granular_crack.scenefile import scene_from_toml, scene_to_toml

    pytest.importorskip("granular_crack_qlaws")  # the "beta" q law
    for value, python in ((np.float32(2.0), 2.0), (np.int64(3), 3)):
        scene = gc.Scene(**GOOD, q_distribution="beta", q_params={"a": value})
        assert scene.q_params["a"] == python and type(scene.q_params["a"]) is type(python)
        assert scene_from_toml(scene_to_toml(scene)) == scene  # a scene file writes Python numbers
        assert gc.simulate(attrs.evolve(scene, max_avalanches=5)).n_avalanches == 5
    rule = ThresholdCrackRule(alpha=np.int64(1), threshold=np.float32(2.0))
    assert rule.kernel_parameters() == (1.0, 1e-12)
    with pytest.raises(ValueError, match=r"alpha=np.float32\(2.0\) is not allowed: alpha must be"):
        ThresholdCrackRule(alpha=np.float32(2.0))
    with pytest.raises(ValueError, match=r"alpha=np.True_ is not allowed"):
        ThresholdCrackRule(alpha=np.True_)
