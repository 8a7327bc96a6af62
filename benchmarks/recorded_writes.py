"""What the recorded state adds to a plain-Python rule's own Python, timed in a loop (warm).

    .venv/bin/python benchmarks/recorded_writes.py [--repeat 5]

A plain-Python crack rule on the compiled engine reads and writes the pile
through :class:`granular_crack.engine.state.RecordedState`, whose arrays note
every write. This times, on the 300 x 300 paper lattice, best of ``--repeat``
loops of 5000 calls each:

- a read ``cracked[idx]`` and a write ``thresholds[idx] *= 0.98`` with four
  indices, on the plain arrays and on the recorded ones;
- ``tests/test_hooks.py``'s ``weaken_neighbours``, the part of its ``Weakening.crack()`` after its
  ``super().crack()`` (the weakening of the intact neighbours) for a sweep of
  two grains, on a plain :class:`PileState` and on the recorded state (whose
  log is emptied after each call, as the engine does).

To compare checkouts, run it with another one first on ``PYTHONPATH``. Times in
a loop are warm: inside a run, after each sweep of the kernel, the same Python
takes about twice as long (docs/plugins.md, section 8).
"""

from __future__ import annotations

import argparse
import sys
import timeit
from pathlib import Path
from typing import Any

import numpy as np

import granular_crack as gc
from granular_crack.components import build
from granular_crack.engine import initial_state
from granular_crack.engine.state import RecordedState

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tests.test_hooks import weaken_neighbours  # the rule's own body (one copy)

NUMBER = 5000


def best(call: Any, repeat: int) -> float:
    """Best time of one call, in microseconds."""
    return min(timeit.repeat(call, number=NUMBER, repeat=repeat)) / NUMBER * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    scene = gc.Scene(width=300, height=300, alpha=0.9, beta=0.25, seed=1)
    state, stream = initial_state(scene, build(scene))
    view = RecordedState(state, stream)
    idx = np.array([44850, 44851, 45450, 45451], dtype=np.int64)
    grains = np.array([45150, 45151], dtype=np.int64)

    def recorded_write() -> None:  # its log emptied, as the engine does after each event
        view.thresholds[idx] *= 0.98
        view.thresholds.take_log()  # type: ignore[attr-defined]

    def recorded_rule() -> None:
        weaken_neighbours(view, grains, 0.98)
        view.thresholds.take_log()  # type: ignore[attr-defined]

    def plain_write() -> None:
        state.thresholds[idx] *= 0.98

    rows = [
        ("cracked[idx], 4 indices", best(lambda: state.cracked[idx], args.repeat),
         best(lambda: view.cracked[idx], args.repeat)),
        ("thresholds[idx] *= 0.98, 4 indices", best(plain_write, args.repeat),
         best(recorded_write, args.repeat)),
        ("weakening of a 2-grain sweep's neighbours",
         best(lambda: weaken_neighbours(state, grains, 0.98), args.repeat), best(recorded_rule, args.repeat)),
    ]  # fmt: skip
    print(f"{gc.__file__}, numpy {np.__version__}; best of {args.repeat} x {NUMBER} calls\n")
    print("| operation | plain arrays, us | recorded state, us | recorded / plain |\n|---|---|---|---|")
    for name, plain, recorded in rows:
        print(f"| {name} | {plain:.2f} | {recorded:.2f} | {recorded / plain:.2f} |")


if __name__ == "__main__":
    main()
