"""Speed of crack rules and loading protocols written by users, against the built-in scene.

Issue 11's table, in one run of this script, in one process: each scene
(300 x 300 / 3000 avalanches and paper-500: 500 x 500 / 5000 avalanches,
alpha = 0.9, beta = 0.25, seed 1) runs with

- ``builtin``: the paper's threshold rule and extremal loading;
- ``weakening``: a ``ThresholdCrackRule`` subclass whose plain-Python
  ``crack()`` calls ``super().crack()`` and then weakens the thresholds of
  the cracked grains' intact neighbours (parents and children) by a factor;
- ``weakening-hook``: the same rule written with a compiled hook
  (:mod:`granular_crack.hooks`), which the kernel calls after every sweep;
  it must give the ``weakening`` run (checked and printed);
- ``weakening-hook-1.0``: the hook with ``factor = 1.0``, which writes the
  neighbours' thresholds unchanged: the built-in run (checked), with the
  per-grain threshold paths of the kernel instead of the uniform one;
- ``numpy-loading``: the extremal loading written again in plain NumPy, a
  ``LoadingProtocol`` subclass;
- ``extremal-subclass``: an ``ExtremalLoading`` subclass whose plain-Python
  ``load()`` calls ``super().load()``, which finds the grain with
  ``state.most_loaded()`` (the kernel's max structure, not NumPy over every
  grain): the plain-Python loading path with as little Python of its own as
  a protocol can have; it must give the built-in run (checked and printed);
- ``own-test``: a ``ThresholdCrackRule`` subclass whose plain-Python
  ``at_threshold()`` calls ``super().at_threshold()``: the paper's test run
  in NumPy over every grain before every sweep (the compiled engine calls
  it, and ``select()``, at each sweep); it must give the built-in run
  (checked and printed).

It first prints what the hook costs to compile (:func:`hook_compile_cost`).

Each variant runs once to warm up (numba compiles on first use), then
``--repeat`` rounds run every variant once each, in turn (so that a slow
spell of the machine falls on all of them); the table gives the best and median wall time (``Result.elapsed``
is not used: the time is measured around ``simulate``), the backend that ran and
the ratio of the best time to the built-in's best on the same scene, and
``round ratio``: the median over the rounds of each round's time against the
built-in's in the same round (the figure least moved by the machine's noise).
``numpy-loading`` must give the built-in's run (checked and printed).
``in Python s`` is the time spent inside the plain-Python components' own
``crack()`` / ``load()`` / ``at_threshold()`` in that best run (``super().crack()`` included), and
``engine/builtin`` the rest of the run against the built-in: what the
engine adds around a user's Python, apart from the Python itself.

    .venv/bin/python benchmarks/user_components.py [--repeat 3] [--only builtin] [--scenes 300]
        [--reference own-test]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import attrs
import numba
import numpy as np

import granular_crack as gc
from granular_crack import hooks
from granular_crack._kernels.compilation import kernel_time
from granular_crack.components import build
from granular_crack.engine import initial_state
from granular_crack.loading import ExtremalLoading
from granular_crack.registry import Registry

# The components are the tests' own (one copy of each), imported under the names pytest gives
# them (--import-mode=importlib), which numba's cache of the hook records.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tests.test_hooks import Weakening, WeakeningHook, weaken
from tests.test_python_events import NumpyExtremal, OwnTestRule

#: Seconds spent inside the plain-Python components' crack() / load() (what the user's own
#: Python costs, super().crack() included), summed by the runs; read and reset by main().
IN_COMPONENT = [0.0]


@attrs.frozen
class WeakeningRule(Weakening):
    """tests/test_hooks.py's plain-Python weakening rule, its ``crack()`` timed."""

    name = "weakening"
    factor: float = 0.98

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        start = time.perf_counter()
        super().crack(state, grains, stream)
        IN_COMPONENT[0] += time.perf_counter() - start


@attrs.frozen
class WeakeningHookRule(WeakeningHook):
    """tests/test_hooks.py's weakening rule written with a compiled hook (:func:`weaken`)."""

    name = "weakening-hook"
    factor: float = 0.98


def timed(method):  # type: ignore[no-untyped-def]
    """A method ``(self, state)`` (``load``, ``at_threshold``) that runs ``method``, its time added to
    :data:`IN_COMPONENT`."""

    def run_timed(self, state):  # type: ignore[no-untyped-def]
        start = time.perf_counter()
        try:
            return method(self, state)
        finally:
            IN_COMPONENT[0] += time.perf_counter() - start

    return run_timed


@attrs.frozen
class NumpyExtremalLoading(NumpyExtremal):
    """tests/test_python_events.py's extremal loading written again in NumPy, its ``load()`` timed."""

    name = "numpy-extremal"
    load = timed(NumpyExtremal.load)


@attrs.frozen
class ExtremalSubclass(ExtremalLoading):
    """The extremal loading through a plain-Python ``load()`` that calls the parent's, timed."""

    name = "extremal-subclass"
    # A load() of its own (so compiled_load is False), the parent's inside: super().load().
    load = timed(ExtremalLoading.load)


@attrs.frozen
class TimedOwnTest(OwnTestRule):
    """tests/test_python_events.py's rule whose own ``at_threshold()`` calls the parent's, timed."""

    name = "own-test"
    at_threshold = timed(OwnTestRule.at_threshold)


class Plugin:
    @gc.hookimpl
    def register_crack_rules(self) -> list:
        return [WeakeningRule, WeakeningHookRule, TimedOwnTest]

    @gc.hookimpl
    def register_loading_protocols(self) -> list:
        return [NumpyExtremalLoading, ExtremalSubclass]


VARIANTS: dict[str, dict[str, Any]] = {
    "builtin": {},
    "weakening": {"crack": "weakening"},
    "weakening-hook": {"crack": "weakening-hook"},
    # Writes every neighbour's threshold unchanged: the built-in run, with per-grain thresholds.
    "weakening-hook-1.0": {"crack": "weakening-hook", "crack_params": {"factor": 1.0}},
    "numpy-loading": {"loading": "numpy-extremal"},
    "extremal-subclass": {"loading": "extremal-subclass"},
    "own-test": {"crack": "own-test"},
}


def scene_of(size: str) -> gc.Scene:
    if size == "300":
        return gc.Scene(width=300, height=300, alpha=0.9, beta=0.25, seed=1, max_avalanches=3000)
    return gc.Scene(width=500, height=500, alpha=0.9, beta=0.25, seed=1, max_avalanches=5000)


def hook_compile_cost() -> str:
    """What the weakening hook costs to compile before its first run, measured in this process.

    ``compile``: a fresh dispatcher of the same function without numba's cache (what every
    process pays for a hook without ``cache=True``); ``first use``: the module's ``cache=True``
    hook (a load from numba's cache if an earlier process wrote it, else its compilation). The
    kernel itself never compiles for a hook (it takes the hook's address).
    """
    registry = Registry(load_entry_points=False)
    tiny = gc.Scene(width=8, height=8, alpha=0.9, beta=0.25, seed=1, max_avalanches=2)
    gc.simulate(tiny, registry=registry)  # the kernels, compiled or loaded, outside the timings
    state, stream = initial_state(tiny, build(tiny, registry))
    log = hooks.new_log(state.graph.n_columns, state.graph.parent_idx.shape[0], state.graph.n_grains)
    pile = hooks.state_pile(state, stream.buffer, blocks=True)
    signature = hooks.crack_signature(pile, log)
    fresh = numba.njit(weaken.py_func)
    start = time.perf_counter()
    hooks.hook_address(fresh, signature, "fresh hook")
    compile_s = time.perf_counter() - start
    with kernel_time() as measured:
        start = time.perf_counter()
        hooks.hook_address(weaken, signature, "cached hook")
        first_s = time.perf_counter() - start
    how = "compiled: no cache yet" if measured.compiled else "loaded from numba's cache"
    return f"hook compile (no cache) {compile_s:.2f} s; first use with cache=True {first_s:.2f} s ({how})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--only", nargs="*", default=list(VARIANTS))
    parser.add_argument("--scenes", nargs="*", default=["300", "paper-500"])
    parser.add_argument(
        "--reference",
        nargs="*",
        default=[],
        metavar="VARIANT",
        help="also run these variants once on the reference backend (what they cost before they ran "
        "on the compiled engine; own-test takes about 100x the built-in run)",
    )
    args = parser.parse_args()
    registry = Registry(load_entry_points=False)
    registry.register(Plugin(), name="user-components")
    print(f"python {platform.python_version()}, numpy {np.__version__}, granular-crack {gc.__version__}")
    print(hook_compile_cost())
    for size in args.scenes:
        base = scene_of(size)
        print(f"\nscene {size}: {base.width} x {base.height}, alpha={base.alpha}, beta={base.beta}, "
              f"seed={base.seed}, {base.max_avalanches} avalanches")  # fmt: skip
        print(f"{'variant':18} {'backend':8} {'best s':>8} {'median s':>9} {'best/builtin':>13} "
              f"{'round ratio':>14} {'in Python s':>12} {'engine/builtin':>15}")  # fmt: skip
        results: dict[str, gc.Result] = {}
        times: dict[str, list[float]] = {v: [] for v in args.only}
        in_python: dict[str, list[float]] = {v: [] for v in args.only}
        scenes = {v: attrs.evolve(base, **VARIANTS[v]) for v in args.only}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for variant in args.only:  # warm-up: compile or load the kernels and hooks
                gc.simulate(attrs.evolve(scenes[variant], max_avalanches=20), registry=registry)
            # Repeat-major: every variant runs once per round, so a slow spell of this noisy
            # machine falls on all of them rather than on one variant's runs.
            for _ in range(args.repeat):
                for variant in args.only:
                    IN_COMPONENT[0] = 0.0
                    start = time.perf_counter()
                    results[variant] = gc.simulate(scenes[variant], registry=registry)
                    times[variant].append(time.perf_counter() - start)
                    in_python[variant].append(IN_COMPONENT[0])
        best_builtin = min(times["builtin"]) if "builtin" in times else None
        for variant in args.only:
            best = min(times[variant])
            ratio = f"{best / best_builtin:12.2f}x" if best_builtin else " " * 13
            # The best run's time less what its component's own Python took: the engine's share.
            k = times[variant].index(best)
            engine = f"{(best - in_python[variant][k]) / best_builtin:14.2f}x" if best_builtin else " " * 15
            # Per round, against the built-in run of the same round; the median of those.
            per_round = [t / b for t, b in zip(times[variant], times.get("builtin", []), strict=False)]
            rounds = f"{statistics.median(per_round):13.2f}x" if per_round else " " * 14
            median = statistics.median(times[variant])
            print(f"{variant:18} {results[variant].backend:8} {best:8.3f} {median:9.3f} {ratio} {rounds} "
                  f"{in_python[variant][k]:12.3f} {engine}")  # fmt: skip
        for variant in args.reference:
            start = time.perf_counter()
            slow_scene = attrs.evolve(base, **VARIANTS[variant])
            slow = gc.simulate(slow_scene, registry=registry, backend="reference")
            took = time.perf_counter() - start
            same = "builtin" in results and np.array_equal(slow.crack_time, results["builtin"].crack_time)
            against = f", {took / best_builtin:.1f}x the built-in's best" if best_builtin else ""
            print(f"{variant} on the reference backend: {took:.3f} s{against} (the built-in run: {same})")
        for a, b in (
            ("builtin", "numpy-loading"),
            ("builtin", "extremal-subclass"),
            ("weakening", "weakening-hook"),
            ("builtin", "weakening-hook-1.0"),
            ("builtin", "own-test"),
        ):
            if a in results and b in results:
                same = np.array_equal(results[a].crack_time, results[b].crack_time) and np.array_equal(
                    results[a].sizes, results[b].sizes
                )
                print(f"{b} gives the {a} run: {same}")


if __name__ == "__main__":
    main()
