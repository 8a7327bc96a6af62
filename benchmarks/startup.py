"""Start-up cost: a tiny CLI run, warm and cold, against a bare ``import numpy, numba``.

Usage::

    .venv/bin/python benchmarks/startup.py [--repeat 7] [--cold-repeat 3]
        [--before PATH] [--json OUT.json]

Each measurement is a fresh interpreter (this one's executable), timed from
here wall clock, start to exit; the figures are medians over the repeats.

- ``bare``: ``python -c "import numpy, numba"``, the floor every run pays;
- ``import``: ``python -c "import granular_crack"``;
- ``warm run``: ``python -m granular_crack.cli run --width 20 --height 20
  --avalanches 100 --quiet`` with a numba cache that holds the kernels
  (``NUMBA_CACHE_DIR`` set to a folder filled by one run first);
- ``cold run``: the same with an empty numba cache (a fresh
  ``NUMBA_CACHE_DIR`` each time): what a first run costs.

The package measured is the checkout this script lies in; with ``--before
PATH`` (a checkout of another commit, e.g. made by ``git worktree add --detach
/tmp/before COMMIT``) that one is measured too, interleaved with this one in
the same process, and put side by side. Each is put first on ``PYTHONPATH``
and run from an empty folder, so the installed copy does not interfere;
both use the installed plugins. The run's stderr is kept: whether it said
it was compiling, and which scipy modules the run imported.

Targets (the start-up issue): warm run at most 2.5 x bare, cold run at most
8 s. Other processes load the machine: look at the spread, repeat if it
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

HERE = Path(__file__).resolve().parent.parent
RUN = ["run", "--width", "20", "--height", "20", "--avalanches", "100", "--quiet"]
# The CLI as `python -m granular_crack.cli`, reporting at exit which scipy modules got imported.
CLI = (
    "import atexit, sys\n"
    "atexit.register(lambda: print('SCIPY', sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'),"
    " file=sys.stderr))\n"
    "from granular_crack.cli import main\n"
    "main(sys.argv[1:], prog_name='granular-crack')\n"
)


def timed(code: str, args: list[str], tree: Path | None, cache: str | None, cwd: str) -> tuple[float, str]:
    """Seconds one fresh interpreter takes to run ``code`` with ``args``, and its stderr."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    start = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", code, *args], env=env, cwd=cwd, capture_output=True, text=True, check=False
    )
    seconds = time.perf_counter() - start
    if out.returncode:
        raise RuntimeError(f"{code!r} {args} failed ({tree}):\n{out.stderr}")
    return seconds, out.stderr


def measure(trees: dict[str, Path], repeat: int, cold_repeat: int) -> dict[str, dict[str, object]]:
    """Medians (s) of bare, import, warm and cold runs for each tree, interleaved."""
    work = tempfile.mkdtemp(prefix="startup-")
    caches = {label: tempfile.mkdtemp(prefix=f"numba-{label}-", dir=work) for label in trees}
    for label, tree in trees.items():  # fill each tree's cache once
        timed(CLI, RUN, tree, caches[label], work)
    times: dict[str, dict[str, list[float]]] = {
        label: {"bare": [], "import": [], "warm run": [], "cold run": []} for label in trees
    }
    notes: dict[str, dict[str, str]] = {label: {} for label in trees}
    for i in range(max(repeat, cold_repeat)):
        for label, tree in trees.items():
            t = times[label]
            if i < repeat:
                t["bare"].append(timed("import numpy, numba", [], tree, caches[label], work)[0])
                t["import"].append(timed("import granular_crack", [], tree, caches[label], work)[0])
                seconds, err = timed(CLI, RUN, tree, caches[label], work)
                t["warm run"].append(seconds)
                notes[label]["warm stderr"] = err.strip()
            if i < cold_repeat:
                seconds, err = timed(CLI, RUN, tree, tempfile.mkdtemp(prefix="cold-", dir=work), work)
                t["cold run"].append(seconds)
                notes[label]["cold stderr"] = err.strip()
    out: dict[str, dict[str, object]] = {}
    for label in trees:
        medians = {key: statistics.median(values) for key, values in times[label].items()}
        out[label] = {
            "median_s": medians,
            "all_s": times[label],
            "warm_over_bare": medians["warm run"] / medians["bare"],
            **notes[label],
        }
    return out


def table(results: dict[str, dict[str, object]]) -> str:
    labels = list(results)
    rows = ["| | " + " | ".join(labels) + " |", "| --- |" + " --- |" * len(labels)]
    for key in ("bare", "import", "warm run", "cold run"):
        cells = []
        for label in labels:
            med = results[label]["median_s"][key]  # type: ignore[index]
            runs = results[label]["all_s"][key]  # type: ignore[index]
            cells.append(f"{med:.2f} s ({min(runs):.2f}-{max(runs):.2f}, n={len(runs)})")
        rows.append(f"| {key} | " + " | ".join(cells) + " |")
    ratios = " | ".join(f"{results[label]['warm_over_bare']:.2f}" for label in labels)
    rows.append(f"| warm run / bare | {ratios} |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=7, help="warm measurements per tree (default 7)")
    parser.add_argument("--cold-repeat", type=int, default=3, help="cold runs per tree (default 3)")
    parser.add_argument("--before", type=Path, help="another checkout to measure side by side")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()
    trees = {"this checkout": HERE}
    if args.before is not None:
        trees = {"before": args.before.resolve(), "after": HERE}
    results = measure(trees, args.repeat, args.cold_repeat)
    print(f"Python {sys.version.split()[0]}, {os.cpu_count()} CPUs, load average {os.getloadavg()}")
    print(table(results))
    for label, res in results.items():
        print(f"\n{label}: cold run stderr:\n{res.get('cold stderr', '')}")
        print(f"{label}: warm run stderr:\n{res.get('warm stderr', '')}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
