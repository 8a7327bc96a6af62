"""Start-up: the CLI tells compiling apart from running, and says when it compiles."""

from __future__ import annotations

import json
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


# Libraries a simulation has no use for (the analysis, plotting, data and I/O extras).
HEAVY = ("scipy", "matplotlib", "pandas", "xarray", "dask", "h5py", "networkx", "tqdm")
_NEW_HEAVY = f"""
import json, sys
import numba  # itself imports the top-level scipy package: the baseline
before = set(sys.modules)
{{run}}
new = sorted(m for m in set(sys.modules) - before if m.split(".")[0] in {HEAVY!r})
print("NEW:", json.dumps(new))
"""


def _new_heavy_modules(run: str) -> list[str]:
    """The modules of :data:`HEAVY` that ``run`` imports, in a fresh interpreter, beyond ``import numba``."""
    code = _NEW_HEAVY.format(run=run)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    line = next(x for x in out.splitlines() if x.startswith("NEW:"))
    return list(json.loads(line[4:]))


def test_a_simulation_imports_no_scipy_nor_any_other_heavy_library() -> None:
    run = (
        "import granular_crack as gc\n"
        "r = gc.simulate(gc.Scene(width=6, height=5, alpha=0.9, beta=0.25, seed=1, max_avalanches=5))\n"
        "assert r.n_avalanches > 0\n"
        "r.summary()\n"
    )
    assert _new_heavy_modules(run) == []


def test_the_cli_run_imports_no_scipy_nor_any_other_heavy_library() -> None:
    run = (
        "from granular_crack.cli import main\n"
        "try:\n"
        f"    main({TINY!r}, prog_name='granular-crack')\n"
        "except SystemExit as exit:\n"
        "    assert not exit.code, exit.code\n"
    )
    assert _new_heavy_modules(run) == []


def test_the_check_sees_a_heavy_import() -> None:
    # The two tests above can fail: an import of scipy.signal on the way is caught.
    assert "scipy.signal" in _new_heavy_modules("import granular_crack, scipy.signal")


def test_numba_linear_algebra_still_works_after_a_run_and_the_probe_hook_is_gone() -> None:
    # The run skipped numba's BLAS probe (granular_crack._kernels): numba's linear algebra
    # imports scipy itself when it is compiled.
    code = (
        "import sys, numpy as np, numba, granular_crack as gc\n"
        "gc.simulate(gc.Scene(width=6, height=5, alpha=0.9, beta=0.25, seed=1, max_avalanches=5))\n"
        "assert 'scipy.linalg' not in sys.modules\n"
        "from granular_crack._kernels import _SkipNumbaBlasProbe\n"
        "assert not any(isinstance(f, _SkipNumbaBlasProbe) for f in sys.meta_path)\n"
        "@numba.njit\n"
        "def f(a, b):\n"
        "    return np.dot(a, b), np.convolve(a, b), np.linalg.solve(np.eye(3), a)\n"
        "d, c, s = f(np.arange(3.0), np.ones(3))\n"
        "assert d == 3.0 and list(c) == [0.0, 1.0, 3.0, 3.0, 2.0] and list(s) == [0.0, 1.0, 2.0]\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_scipy_linalg_imported_first_keeps_numba_s_blas() -> None:
    code = (
        "import scipy.linalg, granular_crack as gc\n"
        "gc.simulate(gc.Scene(width=6, height=5, alpha=0.9, beta=0.25, seed=1, max_avalanches=5))\n"
        "from numba.np import arraymath\n"
        "print(arraymath._HAVE_BLAS)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


_WHICH_RUN = """
import json
import attrs
import granular_crack as gc
from granular_crack._kernels import incremental
from granular_crack._kernels.compilation import kernel_time


def used():
    kernels = {"run": incremental.run, **{"run_" + k: v for k, v in incremental.RUNS.items()}}
    return sorted(name for name, kernel in kernels.items() if kernel.signatures)


scene = gc.Scene(width=6, height=5, alpha=0.9, beta=0.25, seed=1, max_avalanches=5)
with kernel_time() as clock:
    gc.simulate(scene)
after_square = used()
gc.simulate(attrs.evolve(scene, check_every=1))
print("USED:", json.dumps([after_square, used(), clock.compiled]))
"""


def _which_run(env: dict[str, str] | None = None) -> tuple[list[str], list[str], list[str]]:
    out = subprocess.run(
        [sys.executable, "-c", _WHICH_RUN], capture_output=True, text=True, check=True, env=env
    ).stdout
    line = next(x for x in out.splitlines() if x.startswith("USED:"))
    square, checked, compiled = json.loads(line[5:])
    return square, checked, compiled


def test_a_square_run_takes_the_kernel_of_its_path_alone() -> None:
    # The square run loads (or compiles) run_square, not the kernel with every path; a run with
    # the debug check (a path run_square does not compile) then takes that one.
    square, checked, _ = _which_run()
    assert square == ["run_square"]
    assert checked == ["run", "run_square"]


@pytest.mark.slow
def test_a_first_square_run_compiles_none_of_the_other_paths(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    square, _, compiled = _which_run(env)
    assert square == ["run_square"]
    assert "run_square" in compiled and "recompute_rows_square" in compiled
    # (apply_changes and add_threshold_candidates are the square path's too: they apply what a
    # hook noted, and the built-in rule is a hook.)
    other_paths = {
        *("run", "recompute", "recompute_rows", "recompute_rows_band", "check_field"),
        *("full_update", "_update", "_update_band", "_update_graph", "clear_marks", "count_cracked"),
    }
    assert other_paths.isdisjoint(compiled), sorted(other_paths & set(compiled))
