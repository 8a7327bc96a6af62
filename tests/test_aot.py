"""The kernels compiled ahead of time (``granular-crack compile``, ``_kernels/aot.py``).

One module is built for the whole file (about half a minute). Every run it
serves must be the just-in-time run, bit for bit, and a module that is
missing, stale or damaged must leave the run to the just-in-time kernels.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import attrs
import numba
import numpy as np
import pytest
from click.testing import CliRunner

import granular_crack as gc
from granular_crack import hooks
from granular_crack._kernels import aot
from granular_crack.cli import main
from granular_crack.crack import ThresholdCrackRule

needs_compiler = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None,
    reason="numba.pycc needs a C compiler",
)
pytestmark = needs_compiler


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("aot")
    path = aot.build(folder)
    assert path.parent == folder and path.is_file()
    return folder


@pytest.fixture
def module(built: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, int]]:
    """The built module in use, its functions counting their calls."""
    monkeypatch.setenv(aot.ENV, str(built))
    aot.loaded.cache_clear()
    loaded = aot.loaded()
    assert loaded is not None
    calls = dict.fromkeys(aot.FUNCTIONS, 0)
    for name, fn in list(loaded.functions.items()):

        def counted(*args: Any, _fn: Any = fn, _name: str = name) -> Any:
            calls[_name] += 1
            return _fn(*args)

        monkeypatch.setitem(loaded.functions, name, counted)
    yield calls
    aot.loaded.cache_clear()


def _jitted(scene: gc.Scene) -> gc.Result:
    aot.ENABLED = False
    try:
        return gc.simulate(scene)
    finally:
        aot.ENABLED = True


def _same(a: gc.Result, b: gc.Result) -> bool:
    return all(
        np.array_equal(getattr(a, k), getattr(b, k)) for k in ("crack_time", "sizes", "sweeps", "force")
    )


BASE = gc.Scene(width=40, height=30, alpha=0.9, beta=0.25, seed=1, max_avalanches=400)
SCENES = [
    BASE,
    attrs.evolve(BASE, width=30, height=20, alpha=0.0, beta=1.0, seed=2, max_avalanches=2000),
    attrs.evolve(BASE, width=25, height=40, alpha=1.0, beta=0.0, seed=3, max_avalanches=300),
    attrs.evolve(BASE, alpha=0.5, beta=0.7, seed=4, max_avalanches=10_000, max_cracked_fraction=0.3),
    attrs.evolve(BASE, beta=0.5, seed=5, crack_params={"schedule": "random"}),
    attrs.evolve(BASE, beta=0.5, seed=6, crack_params={"schedule": "sequential"}),
    # The knobs are settings of the same kernel: the module serves them too.
    attrs.evolve(BASE, seed=7, tolerance=1e-6, recompute_every=40, threshold=2.5, tie_tol=1e-12),
    attrs.evolve(BASE, seed=8, force_step=0.01, crack_map=False),
]


@pytest.mark.parametrize("scene", SCENES, ids=lambda s: f"{s.width}x{s.height}-a{s.alpha}-seed{s.seed}")
def test_a_plain_square_run_takes_the_module_and_gives_the_jitted_run(
    scene: gc.Scene, module: dict[str, int]
) -> None:
    ahead = gc.simulate(scene)
    assert module == {"run_square": 1, "propagate": 1, "build_blocks": 1}  # it did run
    assert _same(ahead, _jitted(scene))
    assert module["run_square"] == 1  # the jitted run did not


def test_a_run_with_snapshots_and_a_resumed_run_are_the_uninterrupted_one(
    module: dict[str, int], tmp_path: Path
) -> None:
    from granular_crack.engine.checkpoint import Checkpointed

    whole = gc.simulate(BASE)
    with_snapshots = gc.simulate(attrs.evolve(BASE, snapshot_every=50))  # one kernel call per chunk
    assert module["run_square"] > 2
    assert _same(whole, with_snapshots)
    jitted = _jitted(attrs.evolve(BASE, snapshot_every=50)).snapshots
    assert with_snapshots.snapshots is not None and jitted is not None
    assert np.array_equal(with_snapshots.snapshots.avalanche, jitted.avalanche)
    assert np.array_equal(with_snapshots.snapshots.stress, jitted.stress)
    run = Checkpointed(BASE)
    while not run.done:
        run.advance(97)
        run.save(tmp_path / "c.ckpt")
        run = Checkpointed.restore(tmp_path / "c.ckpt", BASE)
    assert _same(whole, run.result())


@attrs.frozen
class PlainRule(ThresholdCrackRule):
    """A plain-Python crack(): not what the module compiled."""

    name = "aot-plain-rule"

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)


def test_runs_the_module_does_not_serve_compile_just_in_time(module: dict[str, int]) -> None:
    scene = SCENES[0]
    float32 = gc.simulate(attrs.evolve(scene, precision="float32"))  # other argument types
    assert module["run_square"] == 0
    assert _same(float32, _jitted(attrs.evolve(scene, precision="float32")))
    python = gc.simulate(attrs.evolve(scene, crack=PlainRule(alpha=scene.alpha)))
    assert module["run_square"] == 0
    assert _same(python, gc.simulate(scene))  # super().crack() only: the paper's run
    assert module["run_square"] == 1


@numba.njit(cache=True)
def _weaken(grains, params, pile, log):  # type: ignore[no-untyped-def]
    hooks.threshold_crack(grains, params[0], pile, log)
    for g in grains:
        for j in range(pile.parent_ptr[g], pile.parent_ptr[g + 1]):
            p = pile.parent_idx[j]
            if not pile.cracked[p]:
                hooks.set_threshold(pile, log, p, pile.thresholds[p] * 0.9)


@attrs.frozen
class HookRule(ThresholdCrackRule):
    """A compiled crack hook of its own: the module's built-in one must not stand in for it."""

    name = "aot-hook-rule"
    crack_hook = _weaken


def test_a_component_with_its_own_hook_compiles_just_in_time(module: dict[str, int]) -> None:
    scene = attrs.evolve(BASE, crack=HookRule(alpha=BASE.alpha))
    own = gc.simulate(scene)
    assert module["run_square"] == 0
    assert _same(own, _jitted(scene))
    assert not _same(own, gc.simulate(BASE))  # the hook weakens: not the paper's run


def _copy_of(built: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "copy"
    shutil.copytree(built, folder)
    return folder


@pytest.mark.parametrize(
    "damage", ["stale key", "no signatures", "not json", "truncated module", "a flipped byte"]
)
def test_a_stale_or_damaged_module_leaves_the_run_to_the_jitted_kernels(
    built: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, damage: str
) -> None:
    folder = _copy_of(built, tmp_path)
    (meta,) = folder.glob("granular_crack_kernels_*.json")
    (so,) = (p for p in folder.glob("granular_crack_kernels_*") if p.suffix != ".json")
    info = json.loads(meta.read_text())
    if damage == "stale key":
        meta.write_text(json.dumps({**info, "key": "0" * 64}))
    elif damage == "no signatures":
        meta.write_text(json.dumps({**info, "signatures": {}}))
    elif damage == "not json":
        meta.write_text("{not json")
    elif damage == "truncated module":
        so.write_bytes(so.read_bytes()[:1000])  # loaded, it would crash the process (SIGBUS)
    else:
        data = bytearray(so.read_bytes())
        data[len(data) // 2] ^= 0xFF
        so.write_bytes(bytes(data))
    monkeypatch.setenv(aot.ENV, str(folder))
    aot.loaded.cache_clear()
    try:
        if damage in ("not json", "truncated module", "a flipped byte"):
            with pytest.warns(RuntimeWarning, match="could not be loaded.*compiling just in time"):
                assert aot.loaded() is None
        else:
            assert aot.loaded() is None
        assert _same(gc.simulate(SCENES[0]), _jitted(SCENES[0]))
    finally:
        aot.loaded.cache_clear()


def test_a_changed_source_is_another_key_and_the_module_is_not_used(
    built: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert aot.load_from(built) is not None
    package = tmp_path / "granular_crack"
    for name in aot.SOURCES:  # the sources again, one of them edited by a comment at its end
        (package / name).parent.mkdir(parents=True, exist_ok=True)
        text = (aot.PACKAGE / name).read_text()
        (package / name).write_text(text + "# edited\n" if name.endswith("incremental.py") else text)
    digest = aot.key()
    monkeypatch.setattr(aot, "PACKAGE", package)
    assert aot.key() != digest
    assert aot.load_from(built) is None


def test_the_compile_command_keeps_a_current_module_and_cleans_its_folder(
    built: Path, tmp_path: Path
) -> None:
    folder = _copy_of(built, tmp_path)
    res = CliRunner().invoke(main, ["compile", "--dir", str(folder)])
    assert res.exit_code == 0 and "already built" in res.output, res.output
    res = CliRunner().invoke(main, ["compile", "--clean", "--dir", str(folder)])
    assert res.exit_code == 0, res.output
    assert "removed 2 files" in res.output and not list(folder.glob("granular_crack_kernels_*"))


def test_a_failed_build_is_a_clear_error_or_with_optional_a_warning(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_compiler(target: Path | None = None) -> Path:
        raise RuntimeError("compiling the kernels ahead of time failed: CompileError: no cc")

    monkeypatch.setattr(aot, "build", no_compiler)
    res = CliRunner().invoke(main, ["compile", "--dir", str(tmp_path)])
    assert res.exit_code == 1 and "no cc" in res.output
    res = CliRunner().invoke(main, ["compile", "--optional", "--dir", str(tmp_path)])
    assert res.exit_code == 0 and "just in time" in res.output


def test_a_run_on_the_module_reports_progress_while_it_runs(
    module: dict[str, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    # The module's kernel releases the GIL as the jitted one does (nogil): the progress watcher,
    # a thread, reads the counters while it runs.
    import functools

    import granular_crack.engine as engine
    from granular_crack.engine.progress import Progress, watch

    monkeypatch.setattr(engine, "watch", functools.partial(watch, interval=0.0005))
    scene = attrs.evolve(BASE, width=120, height=120, max_avalanches=1500)
    seen: list[Progress] = []
    result = engine.simulate(scene, progress=seen.append)
    assert module["run_square"] == 1
    mid = [p.avalanches for p in seen if not p.done]
    assert mid == sorted(mid) and any(0 < m < result.n_avalanches for m in mid), mid  # seen mid-run


def _imported_from(module: Any) -> set[str]:
    """The granular_crack modules ``module`` imports names from (its ``from ... import``)."""
    import ast
    import inspect

    tree = ast.parse(inspect.getsource(module))
    return {
        node.module
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("granular_crack")
    } | {
        f"granular_crack.{alias.name}" if node.module == "granular_crack" else f"{node.module}.{alias.name}"
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("granular_crack")
        for alias in node.names
    }


def test_the_key_covers_every_source_the_module_is_compiled_from() -> None:
    """Every module whose jitted functions the module's code reaches, and every module those
    import names from (constants numba compiles in), is in aot.SOURCES: a change to any of them
    must give another key."""
    import sys
    import types as pytypes

    from numba.core.registry import CPUDispatcher

    reached: set[str] = set()
    stack = list(aot._python_functions().values())
    seen: set[int] = set()
    while stack:
        py = stack.pop()
        if id(py) in seen:
            continue
        seen.add(id(py))
        reached.add(py.__module__)
        codes = [py.__code__]
        names: set[str] = set()
        while codes:
            code = codes.pop()
            names |= set(code.co_names)
            codes += [c for c in code.co_consts if isinstance(c, pytypes.CodeType)]
        cells = dict(
            zip(py.__code__.co_freevars, (c.cell_contents for c in py.__closure__ or ()), strict=True)
        )
        for name in names | set(cells):
            obj = cells[name] if name in cells else py.__globals__.get(name)
            objs = [getattr(obj, n, None) for n in names] if isinstance(obj, pytypes.ModuleType) else [obj]
            for o in objs:
                if isinstance(o, CPUDispatcher):
                    stack.append(o.py_func)
                elif isinstance(o, pytypes.FunctionType) and o.__module__.startswith("granular_crack"):
                    stack.append(o)  # an @intrinsic's or a plain helper's module
    reached = {m for m in reached if m.startswith("granular_crack")}
    assert {"granular_crack._kernels.incremental", "granular_crack.hooks"} <= reached
    needed = set(reached)
    for name in reached:
        needed |= {
            m
            for m in _imported_from(sys.modules[name])
            # modules only: a package's __init__ (``from granular_crack import hooks``) has no kernels
            if m in sys.modules and not hasattr(sys.modules[m], "__path__")
        }
    sources = {f"granular_crack.{s[:-3].replace('/', '.')}" for s in aot.SOURCES}
    assert needed <= sources, sorted(needed - sources)


def test_a_failure_to_look_for_the_module_is_a_warning_not_a_failed_run(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def no_home() -> Path:
        raise RuntimeError("Could not determine home directory.")

    monkeypatch.setattr(aot, "folder", no_home)
    aot.loaded.cache_clear()
    try:
        with pytest.warns(RuntimeWarning, match="looking for the ahead-of-time kernels failed"):
            result = gc.simulate(BASE)
        assert _same(result, _jitted(BASE))
    finally:
        aot.loaded.cache_clear()


def test_band_rows_and_numba_debug_settings_compile_just_in_time(
    module: dict[str, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("granular_crack_geometry")
    walls = attrs.evolve(BASE, lattice="hard-walls")
    assert _same(gc.simulate(walls), _jitted(walls))
    assert module["run_square"] == 0  # band rows: not the module's kernel
    monkeypatch.setattr(numba.config, "BOUNDSCHECK", 1)
    gc.simulate(attrs.evolve(BASE, max_avalanches=3))
    assert module["run_square"] == 0 and module["propagate"] == 1  # only the band run's


def test_a_folder_without_locks_still_cleans(
    built: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno
    import fcntl

    def no_locks(fd: Any, op: int) -> None:
        raise OSError(errno.ENOLCK, "No locks available")  # NFS mounted with nolock

    folder = _copy_of(built, tmp_path)
    monkeypatch.setattr(fcntl, "flock", no_locks)
    assert aot.clean(folder) == 2
    assert not list(folder.glob("granular_crack_kernels_*"))


def test_a_plain_run_served_by_the_module_compiles_nothing_just_in_time(built: Path) -> None:
    """In a fresh process: no jitted function runs, so numba's compiler is never set up (a jitted
    check of the lattice's arrays once cost 0.2-0.8 s of a 0.04 s run)."""
    import os
    import subprocess
    import sys

    code = (
        "import gc, granular_crack as g\n"
        "from numba.core.registry import CPUDispatcher\n"
        "r = g.simulate(g.Scene(width=20, height=20, alpha=0.9, beta=0.25, seed=1, max_avalanches=100))\n"
        "jitted = (d for d in gc.get_objects() if isinstance(d, CPUDispatcher) and d.signatures)\n"
        "used = sorted({d.py_func.__name__ for d in jitted})\n"
        "print(r.update, used)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env={**os.environ, aot.ENV: str(built)}, capture_output=True, text=True,
        check=True, timeout=300,
    )  # fmt: skip
    assert out.stdout.strip() == "square []", out.stdout + out.stderr


def test_the_kernels_cache_is_stale_when_any_kernel_source_changes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """numba's cache checks only a function's own file: a kernel that inlined a function of another
    file loaded the old machine code after that file changed (an editable install after a pull).
    The package's kernels carry a digest of all the kernel sources in their cache stamp."""
    import shutil

    import numba

    from granular_crack import hooks
    from granular_crack._kernels import compilation, full, incremental

    for kernel in (full.propagate, incremental.RUNS["square"], hooks.threshold_crack):
        locator = kernel._cache._impl.locator
        assert isinstance(locator, compilation.KernelCacheLocator)
        assert locator.get_source_stamp()[1] == compilation.sources_digest()
    # A change in any of the sources changes the digest.
    for name in compilation.KERNEL_SOURCES:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(compilation.PACKAGE / name, tmp_path / name)
    before = compilation.sources_digest(tmp_path)
    assert before == compilation.sources_digest()
    with open(tmp_path / "_kernels/full.py", "a") as edited:
        edited.write("\n# edited\n")
    assert compilation.sources_digest(tmp_path) != before

    # A function outside the package keeps numba's own locator.
    @numba.njit(cache=True)
    def outside(x):  # type: ignore[no-untyped-def]
        return x + 1

    assert not isinstance(outside._cache._impl.locator, compilation.KernelCacheLocator)


def test_a_users_cached_hook_recompiles_when_the_kernel_sources_change(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A user's cache=True hook inlines the hooks helpers it calls, and numba's cache checks only
    the hook's own file: after an upgrade it loaded machine code with the old helpers. The engine
    adds the kernels' digest to the hook's stamp (compilation.stamp_user_cache)."""
    import subprocess
    import sys

    (tmp_path / "user_hook.py").write_text(
        "import numba\n"
        "from granular_crack import hooks\n\n\n"
        "@numba.njit(cache=True)\n"
        "def hook(grains, params, pile, log):\n"
        "    hooks.threshold_crack(grains, params[0], pile, log)\n"
    )
    code = (
        "import sys\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "import attrs, granular_crack as g\n"
        "from granular_crack._kernels import compilation\n"
        "from granular_crack.crack import ThresholdCrackRule\n"
        "if sys.argv[1] == 'upgraded':  # what another version of the kernel sources gives\n"
        "    compilation.kernels_digest = lambda: 'another version'\n"
        "import user_hook\n"
        "@attrs.frozen\n"
        "class Rule(ThresholdCrackRule):\n"
        "    name = 'user-hook'\n"
        "    crack_hook = user_hook.hook\n"
        "    def hook_parameters(self):\n"
        "        return (self.alpha,)\n"
        "g.simulate(g.Scene(width=8, height=8, alpha=0.9, beta=0.25, seed=1, max_avalanches=20,\n"
        "                   crack=Rule(alpha=0.9)), strict=True)\n"
        "stats = user_hook.hook.stats\n"
        "print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))\n"
    )

    def hits_and_misses(version: str) -> str:
        out = subprocess.run(
            [sys.executable, "-c", code, version], capture_output=True, text=True, check=True, timeout=300
        )
        return out.stdout.strip()

    assert hits_and_misses("installed") == "0 1"  # compiled, and written to the hook's cache
    assert hits_and_misses("installed") == "1 0"  # loaded from it
    assert hits_and_misses("upgraded") == "0 1"  # the old machine code is not loaded
    assert hits_and_misses("upgraded") == "1 0"
