"""What the recorded state adds to a plain-Python rule's own Python, timed in a loop (warm).

    .venv/bin/python benchmarks/recorded_writes.py [--repeat 5] [--rev REV --rounds 10]

A plain-Python crack rule on the compiled engine reads and writes the pile
through :class:`granular_crack.engine.state.RecordedState`, whose arrays note
every write. This times, on the 300 x 300 paper lattice, best of ``--repeat``
loops of 5000 calls each:

- a read ``cracked[idx]`` and a write ``thresholds[idx] *= w`` with four
  indices, on the plain arrays and on the recorded ones;
- ``tests/test_hooks.py``'s ``weaken_neighbours``, the part of its ``Weakening.crack()`` after its
  ``super().crack()`` (the weakening of the intact neighbours) for a sweep of
  two grains, on a plain :class:`PileState` and on the recorded state (whose
  log is emptied after each call, as the engine does).

The factor ``w`` is 1.0: the same arithmetic as 0.98, while tens of
thousands of calls of 0.98 would drive the thresholds into subnormal
numbers, whose arithmetic is slower.

``--rev REV`` also loads ``granular_crack/engine/state.py`` as it is at
commit ``REV`` beside this checkout's, and times both recorded states in
``--rounds`` rounds, alternating which goes first; the table then gives both
medians and the median over the rounds of this checkout's time against
``REV``'s (below 1: this checkout is faster). The machine's speed swings too
much between processes for two runs of this script to compare checkouts.
Times in a loop are warm: inside a run, after each sweep of the kernel, the
same Python takes about twice as long (docs/plugins.md, section 8).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import timeit
from pathlib import Path
from typing import Any

import numpy as np

import granular_crack as gc
from granular_crack.components import build
from granular_crack.engine import initial_state
from granular_crack.engine import state as this_state

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tests.test_hooks import weaken_neighbours  # the rule's own body (one copy)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from at_rev import module_at

NUMBER = 5000


def best(call: Any, repeat: int) -> float:
    """Best time of one call, in microseconds."""
    return min(timeit.repeat(call, number=NUMBER, repeat=repeat)) / NUMBER * 1e6


def operations(view: Any, idx: np.ndarray, grains: np.ndarray) -> dict[str, Any]:
    """The three timed operations on ``view`` (a pile state, plain or recorded)."""
    recorded = hasattr(view.thresholds, "take_log")  # a RecordedState of either checkout

    def read() -> None:
        view.cracked[idx]

    def write() -> None:  # a recorded log is emptied, as the engine does after each event
        view.thresholds[idx] *= 1.0
        if recorded:
            view.thresholds.take_log()

    def rule() -> None:
        weaken_neighbours(view, grains, 1.0)
        if recorded:
            view.thresholds.take_log()

    return {
        "cracked[idx], 4 indices": read,
        "thresholds[idx] *= w, 4 indices": write,
        "weakening of a 2-grain sweep's neighbours": rule,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--rev", default=None, help="also time the recorded state of this commit")
    parser.add_argument("--rounds", type=int, default=10, help="rounds with --rev (default 10)")
    args = parser.parse_args()
    scene = gc.Scene(width=300, height=300, alpha=0.9, beta=0.25, seed=1)
    state, stream = initial_state(scene, build(scene))
    idx = np.array([44850, 44851, 45450, 45451], dtype=np.int64)
    grains = np.array([45150, 45151], dtype=np.int64)
    plain = operations(state, idx, grains)
    mine = operations(this_state.RecordedState(state, stream), idx, grains)
    print(f"{gc.__file__}, numpy {np.__version__}; best of {args.repeat} x {NUMBER} calls\n")
    if args.rev is None:
        print("| operation | plain arrays, us | recorded state, us | recorded / plain |\n|---|---|---|---|")
        for name in plain:
            p, r = best(plain[name], args.repeat), best(mine[name], args.repeat)
            print(f"| {name} | {p:.2f} | {r:.2f} | {r / p:.2f} |")
        return
    with tempfile.TemporaryDirectory() as tmp:
        old_state = module_at(args.rev, "granular_crack/engine/state.py", Path(tmp))
        theirs = operations(old_state.RecordedState(state, stream), idx, grains)
    times: dict[tuple[str, str], list[float]] = {}
    for r in range(args.rounds):
        order = (("plain", plain), ("this", mine), ("rev", theirs))
        for who, ops in order if r % 2 == 0 else order[::-1]:
            for name, call in ops.items():
                times.setdefault((who, name), []).append(best(call, args.repeat))
    print(f"{args.rounds} rounds; medians, and this checkout against --rev {args.rev} per round\n")
    print(f"| operation | plain arrays, us | recorded, this checkout, us | recorded, {args.rev}, us | "
          "this / rev (range) |\n|---|---|---|---|---|")  # fmt: skip
    for name in plain:
        med = {who: statistics.median(times[(who, name)]) for who in ("plain", "this", "rev")}
        ratios = [a / b for a, b in zip(times[("this", name)], times[("rev", name)], strict=True)]
        print(f"| {name} | {med['plain']:.2f} | {med['this']:.2f} | {med['rev']:.2f} | "
              f"{statistics.median(ratios):.3f} ({min(ratios):.2f}-{max(ratios):.2f}) |")  # fmt: skip


if __name__ == "__main__":
    main()
