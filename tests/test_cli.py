"""The command line runs a scene and prints its summary."""

from __future__ import annotations

import json

from click.testing import CliRunner

import granular_crack as gc
from granular_crack.cli import main


def test_run_prints_a_summary() -> None:
    args = ["run", "--width", "30", "--height", "30", "--alpha", "0.9", "--beta", "0.25",
            "--seed", "1", "--avalanches", "60"]  # fmt: skip
    out = CliRunner().invoke(main, args)
    assert out.exit_code == 0, out.output
    for field in ("avalanches", "cracked nu", "mean force", "stop reason", "wall time"):
        assert field in out.output
    assert "max_avalanches" in out.output


def test_run_json_matches_the_library() -> None:
    out = CliRunner().invoke(
        main, ["run", "--width", "20", "--height", "15", "--avalanches", "100", "--json"]
    )
    assert out.exit_code == 0, out.output
    summary = json.loads(out.output.strip().splitlines()[-1])
    r = gc.simulate(gc.Scene(width=20, height=15, alpha=0.9, beta=0.25, seed=1, max_avalanches=100))
    assert summary["avalanches"] == r.n_avalanches
    lo, hi = r.stationary_window()
    assert summary["mean_force_window"] == [lo, hi]
    assert summary["mean_force"] == float(r.force[lo - 1 : hi].mean())
    assert summary["seed"] == 1


def test_bad_values_are_usage_errors() -> None:
    out = CliRunner().invoke(main, ["run", "--alpha", "1.5"])
    assert out.exit_code == 2
    assert "alpha=1.5" in out.output
