"""Start-up: the CLI tells compiling apart from running, and says when it compiles."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numba
import pytest
from click.testing import CliRunner

from granular_crack._kernels.compilation import kernel_time
from granular_crack.cli import main

TINY = ["run", "--width", "5", "--height", "4", "--avalanches", "3", "--quiet"]


def test_kernel_time_announces_a_compilation_once_and_not_a_compiled_call() -> None:
    @numba.njit
    def add_one(x: float) -> float:
        return x + 1.0

    told: list[str] = []
    with kernel_time(lambda: told.append("compiling")) as first:
        assert add_one(1.0) == 2.0
        assert add_one(2.0) == 3.0  # the same types: compiled once
    assert told == ["compiling"]
    assert first.compiled == [
        "test_kernel_time_announces_a_compilation_once_and_not_a_compiled_call.<locals>.add_one"
    ]
    assert first.seconds > 0.0
    with kernel_time(lambda: told.append("again")) as second:
        add_one(3.0)
    assert told == ["compiling"] and second.compiled == [] and second.seconds == 0.0


def test_the_summary_reports_the_kernels_apart_from_the_run() -> None:
    res = CliRunner().invoke(main, TINY)
    assert res.exit_code == 0, res.output
    line = next(x for x in res.output.splitlines() if x.startswith("wall time"))
    assert "compiling the kernels" in line or "loading the compiled kernels" in line
    res = CliRunner().invoke(main, [*TINY, "--backend", "reference"])
    line = next(x for x in res.output.splitlines() if x.startswith("wall time"))
    assert "kernels" not in line  # the reference backend compiles nothing


@pytest.mark.slow
def test_a_first_run_says_it_is_compiling_and_a_second_does_not(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    cli = [sys.executable, "-m", "granular_crack.cli", *TINY]
    first = subprocess.run(cli, env=env, capture_output=True, text=True, check=True, cwd=tmp_path)
    assert first.stderr.count("compiling the numba kernels") == 1, first.stderr
    assert "compiling the kernels (cached for later runs)" in first.stdout
    second = subprocess.run(cli, env=env, capture_output=True, text=True, check=True, cwd=tmp_path)
    assert "compiling" not in second.stderr + second.stdout, second.stderr
    assert "loading the compiled kernels" in second.stdout
