"""What a plain-Python loading protocol costs, taken apart: the engine, the protocol's Python, the cache.

On 300 x 300 / 3000 avalanches (alpha = 0.9, beta = 0.25, seed 1), in one
process, each round runs once each:

- ``builtin``: the extremal loading's compiled hook;
- ``replay``: a plain-Python ``load()`` that replays the triggers and scales
  of the NumPy loading's run (recorded first): the engine's cost of a
  plain-Python loading step, with next to no Python of its own;
- ``replay-stream``: the same, after streaming three unrelated arrays of N
  floats per avalanche as the NumPy loading does (``np.where``, a division,
  ``argmax``): the protocol's O(N) work without its reading the pile;
- ``numpy-extremal``: the extremal loading written in NumPy
  (``tests/test_python_events.py``'s ``NumpyExtremal``, timed as
  ``user_components.py`` times it);
- ``extremal-subclass``: ``user_components.py``'s ``ExtremalLoading``
  subclass, whose ``load()`` is the parent's, which asks ``state.most_loaded()``.

Every variant must give the built-in run (checked). Printed: wall seconds
of each run and the seconds spent inside ``load()``.

    .venv/bin/python benchmarks/loading_cost.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import attrs
import numpy as np

import granular_crack as gc
from granular_crack.loading import LoadingProtocol
from granular_crack.registry import Registry

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
# The timed NumPy loading and ExtremalLoading subclass of user_components.py (this folder), and
# its timing: seconds inside load(), summed over a run.
from user_components import IN_COMPONENT, ExtremalSubclass, NumpyExtremalLoading, timed

from tests.test_python_events import NumpyExtremal

RECORDED: list[tuple[int, float]] = []  # (trigger, scale) of each loading step, from "record"
NEXT = [0]  # the next step to replay
N = 300 * 300
JUNK = np.random.default_rng(0).random((3, N))


@attrs.frozen
class Record(NumpyExtremal):
    name = "record"

    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        trigger = super().load(state)
        RECORDED.append((trigger, float(state.scale)))
        return trigger


def _replay(state) -> int:  # type: ignore[no-untyped-def]
    """The next recorded loading step: its scale into ``state``, its trigger returned."""
    trigger, scale = RECORDED[NEXT[0]]
    NEXT[0] += 1
    state.scale = scale
    return trigger


@attrs.frozen
class Replay(LoadingProtocol):
    name = "replay"

    @timed
    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        return _replay(state)


@attrs.frozen
class ReplayStream(LoadingProtocol):
    name = "replay-stream"

    @timed
    def load(self, state) -> int:  # type: ignore[no-untyped-def]
        ratio = np.where(JUNK[0] > 2.0, 0.0, JUNK[1] / JUNK[2])
        int(np.argmax(ratio))
        return _replay(state)


class Plugin:
    @gc.hookimpl
    def register_loading_protocols(self) -> list:
        return [Record, Replay, ReplayStream, NumpyExtremalLoading, ExtremalSubclass]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    registry = Registry()
    registry.register(Plugin(), name="loading-cost")
    scene = gc.Scene(width=300, height=300, alpha=0.9, beta=0.25, seed=1, max_avalanches=3000)
    builtin = gc.simulate(scene, registry=registry)
    gc.simulate(attrs.evolve(scene, loading="record"), registry=registry)
    variants = ("builtin", "replay", "replay-stream", "numpy-extremal", "extremal-subclass")
    print(f"{'round':>5} {'variant':17} {'wall s':>8} {'in load() s':>12}")
    for r in range(args.repeat):
        for variant in variants:
            NEXT[0], IN_COMPONENT[0] = 0, 0.0
            run = scene if variant == "builtin" else attrs.evolve(scene, loading=variant)
            start = time.perf_counter()
            result = gc.simulate(run, registry=registry)
            wall = time.perf_counter() - start
            same = np.array_equal(result.crack_time, builtin.crack_time) and np.array_equal(
                result.sizes, builtin.sizes
            )
            assert same, f"{variant} does not give the built-in run"
            print(f"{r:5d} {variant:17} {wall:8.3f} {IN_COMPONENT[0]:12.3f}", flush=True)


if __name__ == "__main__":
    main()
