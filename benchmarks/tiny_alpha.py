"""Where a tiny ``alpha`` runs out of float64's range: the ``stop_reason`` and ``nu`` it stops at.

    .venv/bin/python benchmarks/tiny_alpha.py [--sizes 60 200] [--seed 2] [--beta 1.0]

Not a timing: a table of outcomes (docs/model.md, "Numerical representation",
quotes it). For each ``L`` and ``alpha`` one ``L x L`` run to the end; a run
that loses a column force to float64's range stops with ``precision_limit``,
exact up to there (tests/test_precision.py checks that against decimal
arithmetic).
"""

from __future__ import annotations

import argparse
import warnings

import granular_crack as gc
from granular_crack.engine import PrecisionLimitWarning

ALPHAS = (1e-300, 1e-100, 1e-20, 1e-10, 1e-5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[60, 200])
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--beta", type=float, default=1.0)
    args = parser.parse_args()
    print(f"| alpha | {' | '.join(f'L = {n}' for n in args.sizes)} |")
    print(f"|---|{'---|' * len(args.sizes)}")
    for alpha in ALPHAS:
        cells = []
        for size in args.sizes:
            scene = gc.Scene(width=size, height=size, alpha=alpha, beta=args.beta, seed=args.seed)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PrecisionLimitWarning)
                r = gc.simulate(scene)
            cells.append(
                r.stop_reason
                + ("" if r.stop_reason == "all_cracked" else f", nu {r.cracked_fraction[-1]:.4f}")
            )
        print(f"| {alpha:g} | {' | '.join(cells)} |", flush=True)


if __name__ == "__main__":
    main()
