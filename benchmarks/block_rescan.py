"""What thresholds per grain cost a run: the max structure's block rescans, three ways.

    .venv/bin/python benchmarks/block_rescan.py [--size 500] [--avalanches 5000] [--rounds 3]

A crack rule that writes any threshold (the weakening rule of
``benchmarks/user_components.py``, compiled or not) ends the kernel's
uniform-threshold shortcut (one threshold for all: a block's max is an
integer maximum over its stresses' bits, times one reciprocal). From then
on ``refresh_blocks`` keeps for each rescanned block its largest stress
over the block's lowest threshold: an upper bound of its max ratio, exact
where the block's thresholds are all equal, and the kernel divides grain by
grain only the blocks that reach the largest value, before each loading
step (``resolve_top``). Until 2026-12-17 (commit f2fa8ad) every rescanned
block was divided grain by grain, which is still what a block whose lowest
threshold is not positive and finite gets, and every block where the load
hook reads them all. This script measures

1. ``refresh_blocks`` alone on a field of ``size x size`` grains, a random
   30 % of the blocks stale (best of 20 passes, ns per block of
   ``2**BLOCK_SHIFT`` grains): ``uniform`` (one threshold), ``bound``
   (thresholds per grain in [0.9, 1]: the bound), ``divided`` (the same
   thresholds, every grain divided, as for a load hook that reads every
   block's max), with hot caches and with cold ones (flushed, then only the
   stale blocks' stresses read back, as an update leaves them);
2. three scenes of the paper (``size x size``, alpha 0.9, beta 0.25, seed 1,
   ``--avalanches``), alternated ``--rounds`` times in this process: the
   built-in rule; ``null-hook``, the threshold rule as a compiled hook of
   one's own (the hook mechanism alone); ``one-write``, the same hook that
   also writes grain 0's threshold unchanged after every sweep, so that the
   run is the built-in one (checked) off the uniform-threshold shortcut. It
   prints each scene's CPU seconds, median round ratio to the built-in, and
   the blocks rescanned. All three run just in time: the module that
   ``granular-crack compile`` builds would serve the built-in run alone.

Where the kernels' time goes, scene by scene, under Linux ``perf`` (an
empty numba cache, so that the compiled functions have names)::

    NUMBA_CACHE_DIR=$(mktemp -d) perf record -F 999 -o /tmp/one-write.data \
        .venv/bin/python benchmarks/block_rescan.py --rounds 2 --only one-write --perf-map
    perf report -i /tmp/one-write.data -n --sort symbol --stdio | grep granular_crack
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import attrs
import numba
import numpy as np

import granular_crack as gc
from granular_crack import hooks
from granular_crack._kernels import aot, incremental
from granular_crack.components import build
from granular_crack.crack import ThresholdCrackRule
from granular_crack.engine import initial_state, numba_backend
from granular_crack.engine.trace import Limits
from granular_crack.registry import Registry

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perf_events import write_perf_map


@numba.njit(cache=True)
def null_hook(grains, params, pile, log):  # type: ignore[no-untyped-def]
    hooks.threshold_crack(grains, params[0], pile, log)


@numba.njit(cache=True)
def one_write(grains, params, pile, log):  # type: ignore[no-untyped-def]
    hooks.threshold_crack(grains, params[0], pile, log)
    hooks.set_threshold(pile, log, 0, pile.thresholds[0])  # unchanged: the per-grain path, same run


@attrs.frozen
class NullHook(ThresholdCrackRule):
    name = "null-hook"
    crack_hook = null_hook

    def hook_parameters(self) -> tuple[float, ...]:
        return (self.alpha,)


@attrs.frozen
class OneWrite(NullHook):
    name = "one-write"
    crack_hook = one_write


class Plugin:
    @gc.hookimpl
    def register_crack_rules(self) -> list:
        return [NullHook, OneWrite]


SCENES: dict[str, dict[str, str]] = {"builtin": {}, "null-hook": {"crack": "null-hook"},
                                     "one-write": {"crack": "one-write"}}  # fmt: skip


def rescan_ns(n: int, mode: str, cold: bool) -> float:
    """Best ns per block of ``refresh_blocks`` over ``n`` grains, a random 30 % of the blocks stale.

    ``mode``: ``"uniform"``, ``"bound"`` or ``"divided"`` (see the module's
    docstring). ``cold``: before each pass the caches are flushed (64 MB
    written) and only the stale blocks' stresses read back in, as after an
    update, which has just written them and has not read their thresholds.
    """
    rng = np.random.default_rng(1)
    stress = rng.random(n)
    thresholds = np.ones(n) if mode == "uniform" else rng.uniform(0.9, 1.0, n)
    cracked = rng.random(n) < 0.1
    inv = incremental.uniform_inverse(thresholds)
    nb, ns = incremental.n_blocks(n), incremental.n_supers(n)
    tmin, tmax = incremental.block_threshold_bounds(thresholds)
    stale = np.flatnonzero(rng.random(nb) < 0.3)
    size = 1 << incremental.BLOCK_SHIFT
    stale_grains = (stale[:, None] * size + np.arange(size)).ravel()
    stale_grains = stale_grains[stale_grains < n]
    flush = np.zeros(8 << 20)
    peek = np.zeros(1)
    bmax, smax, bstale = np.zeros(nb), np.zeros(ns), np.zeros(nb, dtype=np.uint8)
    sstale, binexact = np.zeros(ns, dtype=np.uint8), np.zeros(nb, dtype=np.uint8)
    args = (stress, thresholds, cracked, bmax, smax, bstale, stale, stale.shape[0], sstale, inv,
            stress.view(np.int64), peek, peek.view(np.int64), tmin, tmax, binexact,
            mode == "divided")  # fmt: skip
    best = np.inf
    for _ in range(21):  # the first compiles or loads
        if cold:
            flush += 1.0
            stress[stale_grains] += 0.0  # read and written back, as the update leaves them
        start = time.perf_counter()
        incremental.refresh_blocks(*args)
        best = min(best, time.perf_counter() - start)
    ratio = np.where(cracked, 0.0, stress / thresholds)
    exact = np.maximum.reduceat(ratio, np.arange(0, n, size))[stale]
    assert np.array_equal(bmax[stale], exact) if mode != "bound" else (bmax[stale] >= exact).all()
    return best / stale.shape[0] * 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=500)
    parser.add_argument("--avalanches", type=int, default=5000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument(
        "--only",
        nargs="*",
        default=list(SCENES),
        choices=list(SCENES),
        help="the scenes to run (the round ratios need builtin among them)",
    )
    parser.add_argument(
        "--perf-map",
        action="store_true",
        help="write /tmp/perf-PID.map at the end, for perf report (see the docstring)",
    )
    args = parser.parse_args()
    aot.ENABLED = False
    n = args.size * args.size
    for cold in (False, True):
        ns_per_block = {mode: rescan_ns(n, mode, cold) for mode in ("uniform", "bound", "divided")}
        print(f"refresh_blocks, {n} grains, {'cold' if cold else 'hot'} caches, ns per block: "
              + ", ".join(f"{mode} {t:.1f}" for mode, t in ns_per_block.items()))  # fmt: skip
    print()
    registry = Registry(load_entry_points=False)
    registry.register(Plugin(), name="block-rescan")
    base = gc.Scene(width=args.size, height=args.size, alpha=0.9, beta=0.25, seed=1,
                    max_avalanches=args.avalanches)  # fmt: skip
    scenes = {name: attrs.evolve(base, **SCENES[name]) for name in args.only}
    times: dict[str, list[float]] = {k: [] for k in scenes}
    counters: dict[str, dict[str, int]] = {}
    crack_time: dict[str, np.ndarray] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the hooks' first compilation
        for r in range(args.rounds + 1):  # round 0, a small pile, compiles or loads the kernels and hooks
            for name, scene in scenes.items():
                scene = scene if r else attrs.evolve(scene, width=20, height=20, max_avalanches=20)
                components = build(scene, registry)
                state, stream = initial_state(scene, components)
                counters[name] = {}
                start = time.process_time()
                numba_backend.run(state, stream, components.crack, components.loading,
                                  Limits(scene.max_avalanches, scene.max_cracked_fraction),
                                  counters=counters[name])  # fmt: skip
                if r:
                    times[name].append(time.process_time() - start)
                crack_time[name] = state.crack_time.copy()
    print(f"{args.size} x {args.size}, {args.avalanches} avalanches, CPU s per run, {args.rounds} rounds")
    print("| scene | CPU s (runs) | median round ratio to builtin | blocks rescanned |")
    print("|---|---|---|---|")
    for name in scenes:
        per_round = [t / b for t, b in zip(times[name], times.get("builtin", []), strict=False)]
        ratio = statistics.median(per_round) if per_round else float("nan")
        blocks = counters[name]["blocks_rescanned"]
        runs = ", ".join(f"{t:.2f}" for t in times[name])
        print(f"| {name} | {runs} | {ratio:.3f} | {blocks} |")
    for name in ("null-hook", "one-write"):
        if name in crack_time and "builtin" in crack_time:
            same = np.array_equal(crack_time[name], crack_time["builtin"])
            print(f"{name} gives the built-in run: {same}")
    if args.perf_map:
        print(f"perf map: {write_perf_map()} functions")


if __name__ == "__main__":
    main()
