"""Speed of a plain-Python q distribution against the built-in one, in one run of this script.

The paper's scene (200 x 200, alpha = 0.9, beta = 0.25, seed 1, 5000
avalanches) on the default engine with:

- ``uniform``: the built-in q law;
- ``plain-uniform``: the same law written as a plugin in plain NumPy,
  registered through the hook like any third-party law (its runs must be
  identical to the built-in's: same law, same random numbers);
- ``triangular``: the granular-crack-qlaws plugin's law, if installed;
- ``python-loop``: the same uniform law drawn one value at a time in a
  Python loop (what a non-vectorised ``sample`` costs).

Each variant runs once to warm up (numba compiles on first use), then
``--repeat`` times; the table gives the best and the median wall time and F_av, the mean force
over avalanches 1001 onwards.

    .venv/bin/python benchmarks/plugin_speed.py [--repeat 3] [--avalanches 5000] [--size 200]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import attrs
import numpy as np

import granular_crack as gc
from granular_crack.registry import Registry
from granular_crack.transfer import QDistribution
from granular_crack.validation import in_interval

#: Variates drawn by ``plain-uniform`` since the last reset (how much work a q law gets).
DRAWN = {"variates": 0, "calls": 0}


@attrs.frozen
class PlainUniformQ(QDistribution):
    """The paper's law as a plugin author would write it: vectorised NumPy."""

    name = "plain-uniform"
    scene_parameters = ("beta",)
    beta: float = attrs.field(validator=in_interval("beta", 0.0, 1.0))

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        DRAWN["variates"] += n
        DRAWN["calls"] += 1
        low = 0.5 * (1.0 - self.beta)
        return low + self.beta * rng.random(n)


@attrs.frozen
class PythonLoopQ(QDistribution):
    """The same law, one value per Python call: the slow way to write ``sample``."""

    name = "python-loop"
    scene_parameters = ("beta",)
    beta: float = attrs.field(validator=in_interval("beta", 0.0, 1.0))

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        low = 0.5 * (1.0 - self.beta)
        return np.array([low + self.beta * rng.random() for _ in range(n)], dtype=np.float64)


class BenchPlugin:
    @gc.hookimpl
    def register_q_distributions(self) -> list[type[QDistribution]]:
        return [PlainUniformQ, PythonLoopQ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--avalanches", type=int, default=5000)
    parser.add_argument("--size", type=int, default=200)
    args = parser.parse_args()

    registry = Registry()
    registry.register(BenchPlugin(), name="benchmark")
    laws = ["uniform", "plain-uniform", "python-loop"]
    if "triangular" in registry.names("q_distribution"):
        laws.insert(2, "triangular")
    base = gc.Scene(
        width=args.size, height=args.size, alpha=0.9, beta=0.25, seed=1, max_avalanches=args.avalanches
    )
    print(f"scene: {args.size} x {args.size}, alpha=0.9, beta=0.25, seed=1, {args.avalanches} avalanches")
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
        f"granular-crack {gc.__version__}"
    )
    print(f"{'q law':<14} {'backend':<9} {'best s':>8} {'median s':>9} {'best/uniform':>12} {'F_av':>8}")
    results: dict[str, gc.Result] = {}
    baseline = None
    for law in laws:
        scene = attrs.evolve(base, q_distribution=law)
        gc.simulate(scene, registry=registry)  # warm-up: compile, caches
        times = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            result = gc.simulate(scene, registry=registry)
            times.append(time.perf_counter() - start)
        results[law] = result
        best, median = min(times), statistics.median(times)
        baseline = baseline or best
        f_av = float(result.force[1000:].mean()) if result.n_avalanches > 1000 else float("nan")
        print(f"{law:<14} {result.backend:<9} {best:8.3f} {median:9.3f} {best / baseline:11.2f}x {f_av:8.4f}")
    DRAWN.update(variates=0, calls=0)
    gc.simulate(attrs.evolve(base, q_distribution="plain-uniform"), registry=registry)
    n = DRAWN["variates"]
    print(f"q values drawn per run: {n} in {DRAWN['calls']} calls of sample()")
    rng = np.random.default_rng(0)
    for law in (PlainUniformQ(beta=0.25), PythonLoopQ(beta=0.25)):
        start = time.perf_counter()
        law.sample(rng, n)
        print(f"  {law.name}: drawing them takes {1e3 * (time.perf_counter() - start):.1f} ms")
    same = all(
        np.array_equal(results["uniform"].crack_time, results[k].crack_time)
        for k in ("plain-uniform", "python-loop")
    )
    print(f"plain-uniform and python-loop runs identical to the built-in uniform: {same}")


if __name__ == "__main__":
    main()
