"""The incremental kernels of another commit against this checkout's, alternated in one process.

    .venv/bin/python benchmarks/kernel_ab.py --rev REV [--update graph] [--size 300]
        [--avalanches 3000] [--rounds 8] [--variant builtin]

This machine's speed swings by 30 % and more between runs, so two
checkouts timed one after the other say little about a change of a few
per cent. Here ``granular_crack/_kernels/incremental.py`` at ``--rev`` is
loaded as a second module beside this checkout's, and the engine
(``numba_backend.run``) is pointed at one or the other in turn: round
``r`` runs old then new, or new then old, on the same scene (the paper's
lattice, alpha 0.9, beta 0.25, seed 1, on ``--update``) with the
components of ``--variant``, one of ``benchmarks/user_components.py``'s
(``builtin``: the paper's; ``weakening-hook``: the weakening rule as a
compiled hook; ...). Only the run is timed (CPU time of this process),
and every run's crack times must be the same. It prints the times and
the ratio new / old of each round, and their median: below 1 the
checkout is faster.

Both sides run just in time, never the module that ``granular-crack
compile`` builds (it would serve both alike). Only the kernel module is
swapped: the rest of the engine is this checkout's (its change arrays
and the compiled twin of ``super().crack()`` among them, which the
plain-Python variants use), so ``--rev`` must be a commit whose kernel
takes the same inputs (one near this one), and the variants to trust are
those with compiled components (``builtin``, ``weakening-hook``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

import attrs
import numpy as np

import granular_crack._kernels.incremental as this_kernel
from granular_crack._kernels import aot
from granular_crack.components import build
from granular_crack.engine import initial_state, numba_backend
from granular_crack.engine.trace import Limits
from granular_crack.registry import Registry
from granular_crack.scene import Scene

sys.path.insert(0, str(Path(__file__).resolve().parent))
from at_rev import module_at
from user_components import VARIANTS, Plugin  # the variants' components (one copy)

KERNEL = "granular_crack/_kernels/incremental.py"


def once(kernel: ModuleType, scene: Scene, update: str, registry: Registry) -> tuple[float, np.ndarray]:
    numba_backend.incremental = kernel  # type: ignore[attr-defined]
    components = build(scene, registry)
    state, stream = initial_state(scene, components)
    limits = Limits(scene.max_avalanches, scene.max_cracked_fraction)
    start = time.process_time()
    numba_backend.run(state, stream, components.crack, components.loading, limits, update=update)
    return time.process_time() - start, state.crack_time.copy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rev", required=True, help="the commit whose kernels to compare against")
    parser.add_argument("--update", default="graph", choices=["auto", "square", "band", "graph"])
    parser.add_argument("--size", type=int, default=300)
    parser.add_argument("--avalanches", type=int, default=3000)
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--variant", default="builtin", choices=list(VARIANTS))
    args = parser.parse_args()
    # A plain square run would take the module compiled ahead of time, the same on both sides.
    aot.ENABLED = False
    registry = Registry(load_entry_points=False)
    registry.register(Plugin(), name="user-components")
    scene = Scene(width=args.size, height=args.size, alpha=0.9, beta=0.25, seed=1,
                  max_avalanches=args.avalanches, **VARIANTS[args.variant])  # fmt: skip
    times: dict[str, list[float]] = {"old": [], "new": []}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            kernels = {"old": module_at(args.rev, KERNEL, Path(tmp)), "new": this_kernel}
            # A constant added since (a return code the old kernel never gives, such as NEED_TRACE
            # or BAD_WRITE), which this checkout's driver reads.
            for name in dir(this_kernel):
                if name.isupper() and not hasattr(kernels["old"], name):
                    setattr(kernels["old"], name, getattr(this_kernel, name))
            small = attrs.evolve(scene, width=20, height=20, max_avalanches=20)
            for kernel in kernels.values():  # compile both before the clock runs
                once(kernel, small, args.update, registry)
            first = None
            for r in range(args.rounds):
                for name in ("old", "new") if r % 2 == 0 else ("new", "old"):
                    cpu, crack_time = once(kernels[name], scene, args.update, registry)
                    times[name].append(cpu)
                    if first is None:
                        first = crack_time
                    assert np.array_equal(crack_time, first), f"round {r}: {name} gave other crack times"
    finally:  # the engine back on this checkout's kernels, whatever happened
        numba_backend.incremental = this_kernel  # type: ignore[attr-defined]
        sys.modules.pop("incremental_at_rev", None)
    ratios = [new / old for new, old in zip(times["new"], times["old"], strict=True)]
    print(f"{args.size} x {args.size}, {args.avalanches} avalanches, {args.variant}, update={args.update}, "
          f"--rev {args.rev} (old) against this checkout (new), CPU s per run")  # fmt: skip
    for name in ("old", "new"):
        print(f"  {name}: " + ", ".join(f"{t:.2f}" for t in times[name]))
    print("  new / old per round: " + ", ".join(f"{x:.3f}" for x in ratios))
    print(f"  median new / old: {statistics.median(ratios):.3f} (crack times equal in every run)")


if __name__ == "__main__":
    main()
