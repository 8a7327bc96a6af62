"""Start-up cost: a tiny CLI run, warm and cold, against a bare ``import numpy, numba``.

Usage::

    .venv/bin/python benchmarks/startup.py [--repeat 7] [--cold-repeat 3]
        [--before PATH] [--json OUT.json]

Each measurement is a fresh interpreter (this one's executable), timed from
here, start to exit: wall clock, and the CPU time (user + system) the child
used, which other processes loading the machine inflate far less; the
figures are medians over the repeats.

- ``bare``: ``python -c "import numpy, numba"``, the floor every run pays;
- ``numba kernel``: the same, then one call of a one-line ``@njit(cache=True)``
  function loaded from numba's cache: what any program calling a compiled
  function pays (numba sets up its compiler on the first call);
- ``import``: ``python -c "import granular_crack"``;
- ``warm run``: ``python -m granular_crack.cli run --width 20 --height 20
  --avalanches 100 --quiet`` with a numba cache that holds the kernels
  (``NUMBA_CACHE_DIR`` set to a folder filled by one run first);
- ``cold run``: the same with an empty numba cache (a fresh
  ``NUMBA_CACHE_DIR`` each time): what a first run costs;
- ``warm run, AOT`` and ``cold run, AOT``: the same two with the kernels
  compiled ahead of time (``granular-crack compile --dir``, run once per
  checkout and timed, the README's set-up step): a run served by that module
  compiles nothing and does not set up numba's compiler. The other two get
  an empty folder of such kernels: every kernel just in time.

The package measured is the checkout this script lies in; with ``--before
PATH`` (a checkout of another commit, e.g. made by ``git worktree add --detach
/tmp/before COMMIT``) that one is measured too, interleaved with this one in
the same process, and put side by side. Each is put first on ``PYTHONPATH``
with its own plugin packages, and run from an empty folder, so the
installed copy does not interfere, and without ``PYTHONDONTWRITEBYTECODE``, so
that its bytecode is written once and reused, as a user's interpreter does
(the first run fills the caches). A cold run's stderr is kept, and that of
one more warm run, not timed: whether it said it was compiling, which
compiled kernels it loaded or compiled (the dispatchers with a signature at
exit), and which modules of scipy and of the other heavy libraries a run has
no use for it imported beyond those ``import numba`` imports itself. (That
report walks every object of the interpreter at exit, so the timed warm runs
go without it.)

Targets (the start-up issue): warm run at most 2.5 x bare, cold run at most
8 s. A checkout without the ``compile`` command (``--before``) has no AOT
rows. Other processes load the machine: look at the spread, repeat if it
looks off.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent.parent
RUN = ["run", "--width", "20", "--height", "20", "--avalanches", "100", "--quiet"]
# The CLI as `python -m granular_crack.cli`, reporting at exit the heavy modules it imported
# beyond `import numba`'s, and the kernels it compiled or loaded from the cache.
CLI = """
import atexit, sys
import numba
BEFORE = set(sys.modules)
HEAVY = ("scipy", "matplotlib", "pandas", "xarray", "dask", "h5py", "networkx", "tqdm")


def report():
    new = sorted(m for m in set(sys.modules) - BEFORE if m.split(".")[0] in HEAVY)
    tops = sorted({m.split(".")[0] for m in new})
    print(f"heavy modules imported beyond numba's: {len(new)} {tops}", file=sys.stderr)
    from numba.core.registry import CPUDispatcher
    import gc
    used = sorted(
        f"{d.py_func.__module__.rsplit('.', 1)[-1]}.{d.py_func.__qualname__}"
        for d in gc.get_objects()
        if isinstance(d, CPUDispatcher) and d.signatures and d.py_func.__module__.startswith("granular_crack")
    )
    print(f"kernels used: {', '.join(used)}", file=sys.stderr)


atexit.register(report)
from granular_crack.cli import main
main(sys.argv[1:], prog_name="granular-crack")
"""
# The CLI as a user runs it: what the warm runs time. (The report above walks every object
# of the interpreter at exit, which a user's run does not; a warm run reports once, untimed.)
CLI_PLAIN = """
import sys
from granular_crack.cli import main
main(sys.argv[1:], prog_name="granular-crack")
"""
# One cached one-line kernel (a module written next to the caches), called once.
KERNEL_MODULE = "import numba\n\n\n@numba.njit(cache=True)\ndef one(x):\n    return x + 1\n"
KERNEL = (
    "import sys; sys.path.insert(0, '.'); import numpy, numba, startup_one_kernel; startup_one_kernel.one(1)"
)


def timed(
    code: str, args: list[str], tree: Path | None, cache: str | None, cwd: str, aot: str | None = None
) -> tuple[float, float, str]:
    """Wall and CPU seconds (user + system) of one fresh interpreter running ``code``; its stderr.

    ``aot`` is the folder of kernels compiled ahead of time it may use (``granular-crack
    compile --dir``); None gives it an empty one: every kernel just in time.
    """
    env = dict(os.environ)
    env["GRANULAR_CRACK_AOT_DIR"] = aot if aot is not None else os.path.join(cwd, "no-aot")
    # A user's interpreter writes the package's bytecode once and reuses it; with
    # PYTHONDONTWRITEBYTECODE (set in some development shells) every run would compile the
    # package's modules from source again (0.2 s of a warm run on the development machine).
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if tree is not None:
        # The tree's package and its own plugin packages (the installed entry points name them).
        plugins = sorted(str(p) for p in (tree / "plugins").glob("*") if p.is_dir())
        env["PYTHONPATH"] = os.pathsep.join([str(tree), *plugins])
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        child = subprocess.Popen(
            [sys.executable, "-c", code, *args], env=env, cwd=cwd, stdout=out, stderr=err
        )
        _, status, usage = os.wait4(child.pid, 0)
        seconds = time.perf_counter() - start
        child.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        text = err.read().decode(errors="replace")
    if child.returncode:
        raise RuntimeError(f"{code!r} {args} failed ({tree}):\n{text}")
    return seconds, usage.ru_utime + usage.ru_stime, text


KEYS = ("bare", "numba kernel", "import", "warm run", "cold run", "warm run, AOT", "cold run, AOT")


def measure(trees: dict[str, Path], repeat: int, cold_repeat: int) -> dict[str, dict[str, Any]]:
    """Wall and CPU seconds of bare, import, warm and cold runs for each tree, interleaved."""
    work = tempfile.mkdtemp(prefix="startup-")
    (Path(work) / "startup_one_kernel.py").write_text(KERNEL_MODULE)
    caches = {label: tempfile.mkdtemp(prefix=f"numba-{label}-", dir=work) for label in trees}
    for label, tree in trees.items():  # fill each tree's cache once
        timed(CLI, RUN, tree, caches[label], work)
        timed(KERNEL, [], tree, caches[label], work)
    # Each tree's kernels compiled ahead of time, once (`granular-crack compile`), where it can.
    aots: dict[str, str] = {}
    built: dict[str, float] = {}
    for label, tree in trees.items():
        folder = tempfile.mkdtemp(prefix=f"aot-{label}-", dir=work)
        try:
            built[label] = timed(CLI_PLAIN, ["compile", "--dir", folder], tree, caches[label], work, folder)[
                0
            ]
            aots[label] = folder
        except RuntimeError as err:  # a tree without the compile command
            print(f"{label}: no kernels compiled ahead of time ({str(err).splitlines()[0]})", file=sys.stderr)
    wall: dict[str, dict[str, list[float]]] = {label: {k: [] for k in KEYS} for label in trees}
    cpu: dict[str, dict[str, list[float]]] = {label: {k: [] for k in KEYS} for label in trees}
    notes: dict[str, dict[str, str]] = {label: {} for label in trees}

    def one(label: str, key: str, code: str, args: list[str], cache: str, aot: str | None = None) -> None:
        seconds, cpu_seconds, err = timed(code, args, trees[label], cache, work, aot)
        wall[label][key].append(seconds)
        cpu[label][key].append(cpu_seconds)
        if args:
            notes[label][f"{key} stderr"] = err.strip()

    for i in range(max(repeat, cold_repeat)):
        for label in trees:
            if i < repeat:
                one(label, "bare", "import numpy, numba", [], caches[label])
                one(label, "numba kernel", KERNEL, [], caches[label])
                one(label, "import", "import granular_crack", [], caches[label])
                one(label, "warm run", CLI_PLAIN, RUN, caches[label])
                if label in aots:
                    one(label, "warm run, AOT", CLI_PLAIN, RUN, caches[label], aots[label])
            if i < cold_repeat:
                one(label, "cold run", CLI, RUN, tempfile.mkdtemp(prefix="cold-", dir=work))
                if label in aots:
                    one(
                        label,
                        "cold run, AOT",
                        CLI,
                        RUN,
                        tempfile.mkdtemp(prefix="cold-", dir=work),
                        aots[label],
                    )
    for label in trees:  # what a warm run loads and imports, reported by a run not timed
        notes[label]["warm run stderr"] = timed(CLI, RUN, trees[label], caches[label], work)[2].strip()
    out: dict[str, dict[str, Any]] = {}
    for label in trees:
        med = {k: statistics.median(v) for k, v in wall[label].items() if v}
        med_cpu = {k: statistics.median(v) for k, v in cpu[label].items() if v}
        out[label] = {
            "median_wall_s": med,
            "median_cpu_s": med_cpu,
            "wall_s": wall[label],
            "cpu_s": cpu[label],
            "warm_over_bare_wall": med["warm run"] / med["bare"],
            "warm_over_bare_cpu": med_cpu["warm run"] / med_cpu["bare"],
            "warm_aot_over_bare_wall": med.get("warm run, AOT", float("nan")) / med["bare"],
            "warm_aot_over_bare_cpu": med_cpu.get("warm run, AOT", float("nan")) / med_cpu["bare"],
            "compile_ahead_s": built.get(label),
            **notes[label],
        }
    return out


def table(results: dict[str, dict[str, Any]]) -> str:
    labels = list(results)
    head = " | ".join(f"{label}: wall | {label}: cpu" for label in labels)
    rows = [f"| | {head} |", "| --- |" + " --- | --- |" * len(labels)]
    for key in KEYS:
        if not all(key in results[label]["median_wall_s"] for label in labels):
            continue
        cells = []
        for label in labels:
            for kind in ("wall", "cpu"):
                runs = results[label][f"{kind}_s"][key]
                med = results[label][f"median_{kind}_s"][key]
                cells.append(f"{med:.2f} s ({min(runs):.2f}-{max(runs):.2f}, n={len(runs)})")
        rows.append(f"| {key} | " + " | ".join(cells) + " |")
    ratios = " | ".join(
        f"{results[label]['warm_over_bare_wall']:.2f} | {results[label]['warm_over_bare_cpu']:.2f}"
        for label in labels
    )
    rows.append(f"| warm run / bare | {ratios} |")
    ratios = " | ".join(
        f"{results[label]['warm_aot_over_bare_wall']:.2f} | {results[label]['warm_aot_over_bare_cpu']:.2f}"
        for label in labels
    )
    rows.append(f"| warm run, AOT / bare | {ratios} |")
    built = " | ".join(
        f"{results[label]['compile_ahead_s']:.1f} s | " if results[label]["compile_ahead_s"] else "- | "
        for label in labels
    )
    rows.append(f"| `granular-crack compile` (once) | {built}")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=7, help="warm measurements per tree (default 7)")
    parser.add_argument("--cold-repeat", type=int, default=3, help="cold runs per tree (default 3; 0: none)")
    parser.add_argument("--before", type=Path, help="another checkout to measure side by side")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()
    trees = {"this checkout": HERE}
    if args.before is not None:
        trees = {"before": args.before.resolve(), "after": HERE}
    load_before = os.getloadavg()
    results = measure(trees, args.repeat, args.cold_repeat)
    print(
        f"Python {sys.version.split()[0]}, {os.cpu_count()} CPUs, load average (1, 5, 15 min) "
        f"{load_before} before, {os.getloadavg()} after"
    )
    print(table(results))
    for label, res in results.items():
        print(f"\n{label}: cold run stderr:\n{res.get('cold run stderr', '')}")
        print(f"{label}: warm run stderr:\n{res.get('warm run stderr', '')}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
