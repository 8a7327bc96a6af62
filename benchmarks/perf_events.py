"""Where a run's compiled time goes, kernel by kernel, under Linux ``perf``: built-in or plain-Python rule.

Runs 300 x 300 / 3000 avalanches (alpha 0.9, beta 0.25, seed 1) twice with
``builtin`` (the threshold rule's compiled hook) or ``plain`` (a
``ThresholdCrackRule`` subclass whose plain-Python ``crack()`` only calls
``super().crack()``: the same run, one kernel call per sweep), prints the
work counters of one run, then writes ``/tmp/perf-PID.map``, which names
numba's compiled functions for ``perf report``. Only functions compiled in
this process have their code at hand to name, so give numba an empty cache::

    NUMBA_CACHE_DIR=$(mktemp -d) perf record -F 1999 -o /tmp/plain.data \\
        .venv/bin/python benchmarks/perf_events.py plain
    perf report -i /tmp/plain.data -n --sort symbol --stdio | grep granular_crack

and the same with ``builtin``. The samples of compilation are numba's and
LLVM's own functions, apart from the kernels'.
"""

from __future__ import annotations

import gc
import os
import sys
import time

import attrs

import granular_crack as gcr
from granular_crack.components import build
from granular_crack.crack import ThresholdCrackRule
from granular_crack.engine import initial_state, numba_backend
from granular_crack.engine.trace import Limits
from granular_crack.registry import Registry


@attrs.frozen
class PlainThreshold(ThresholdCrackRule):
    """The threshold rule through a plain-Python ``crack()`` that calls ``super().crack()``."""

    name = "plain-threshold"

    def crack(self, state, grains, stream) -> None:  # type: ignore[no-untyped-def]
        super().crack(state, grains, stream)


class Plugin:
    @gcr.hookimpl
    def register_crack_rules(self) -> list:
        return [PlainThreshold]


def write_perf_map() -> int:
    """Write ``/tmp/perf-PID.map`` with every function numba compiled in this process; return how many."""
    from numba.core.registry import CPUDispatcher

    names: dict[int, str] = {}
    for dispatcher in gc.get_objects():
        if not isinstance(dispatcher, CPUDispatcher):
            continue
        for compiled in dispatcher.overloads.values():
            library = compiled.library
            module = getattr(library, "_final_module", None)  # None for code loaded from the cache
            for function in module.functions if module is not None else ():
                if function.is_declaration:
                    continue
                address = library.get_pointer_to_function(function.name)
                if address:
                    names.setdefault(address, function.name)
    addresses = sorted(names)
    with open(f"/tmp/perf-{os.getpid()}.map", "w") as out:
        for i, address in enumerate(addresses):
            gap = addresses[i + 1] - address if i + 1 < len(addresses) else 1 << 16
            out.write(f"{address:x} {min(gap, 1 << 22):x} {names[address][:150]}\n")
    return len(addresses)


def main() -> None:
    variant = sys.argv[1] if len(sys.argv) > 1 else "plain"
    if variant not in ("plain", "builtin"):
        raise SystemExit(f"variant must be 'plain' or 'builtin', not {variant!r}")
    registry = Registry()
    registry.register(Plugin(), name="perf-events")
    scene = gcr.Scene(width=300, height=300, alpha=0.9, beta=0.25, seed=1, max_avalanches=3000)
    if variant == "plain":
        scene = attrs.evolve(scene, crack="plain-threshold")
    components = build(scene, registry=registry)
    for _ in range(2):
        state, stream = initial_state(scene, components)
        counters: dict[str, int] = {}
        start = time.perf_counter()
        numba_backend.run(
            state, stream, components.crack, components.loading,
            Limits(scene.max_avalanches, scene.max_cracked_fraction), counters=counters,
        )  # fmt: skip
        seconds = time.perf_counter() - start
        print(f"{variant}: {seconds:.3f} s (the first run compiles), {counters}")
    print(f"perf map: {write_perf_map()} functions")


if __name__ == "__main__":
    main()
