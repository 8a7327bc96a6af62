"""How long ``LatticeGraph.from_children`` takes, against the plain builder it replaced, one process.

    .venv/bin/python benchmarks/from_children.py [--size 1000] [--repeats 3]

The input is the rotated square lattice of ``size x size`` as child lists
with its parent order (the Python lists are built before the clock starts),
and the same as 2-D arrays padded with -1 (``from_children``'s array form,
which reads no Python ints). Every builder must give the same arrays. The plain builder is the loop the
tests keep as the oracle (``tests/test_lattice.py:plain_from_children``). The row "reading
the lists alone" times only turning the Python lists into NumPy arrays (lengths and entries,
``np.fromiter``), which any builder from lists must do: the floor of the lists' form.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from granular_crack.lattice import LatticeGraph, RotatedSquareLattice
from granular_crack.lattice.base import _ragged

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from test_lattice import ARRAYS, padded, plain_from_children


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    g = RotatedSquareLattice(width=args.size, height=args.size).graph()
    children = [g.child_idx[g.child_ptr[n] : g.child_ptr[n + 1]].tolist() for n in range(g.n_grains)]
    order = [g.parent_idx[g.parent_ptr[n] : g.parent_ptr[n + 1]].tolist() for n in range(g.n_grains)]
    children_2d, order_2d = padded(children), padded(order)
    LatticeGraph.from_children([[1], []], [0, 0], 1)  # compile or load the level kernel
    print(f"{args.size} x {args.size}: {g.n_grains} grains, {g.n_edges} edges\n")
    print("| builder | parent_order | wall s |\n|---|---|---|")
    for _ in range(args.repeats):
        for po in (None, order):
            start = time.perf_counter()
            new = LatticeGraph.from_children(children, g.column, g.n_columns, shape=g.shape, parent_order=po)
            t_new = time.perf_counter() - start
            start = time.perf_counter()
            old = plain_from_children(children, g.column, g.n_columns, shape=g.shape, parent_order=po)
            t_old = time.perf_counter() - start
            start = time.perf_counter()
            po_2d = None if po is None else order_2d
            arrays = LatticeGraph.from_children(
                children_2d, g.column, g.n_columns, shape=g.shape, parent_order=po_2d
            )
            t_arrays = time.perf_counter() - start
            start = time.perf_counter()
            _ragged(children, g.n_grains, "children")
            if po is not None:
                _ragged(po, g.n_grains, "parent_order")
            t_read = time.perf_counter() - start
            for name in ARRAYS:
                assert np.array_equal(getattr(new, name), getattr(old, name)), name
                assert np.array_equal(getattr(arrays, name), getattr(old, name)), name
            given = "given" if po is not None else "none"
            print(f"| reading the lists alone | {given} | {t_read:.3f} |\n"
                  f"| from_children, lists | {given} | {t_new:.3f} |\n"
                  f"| from_children, 2-D arrays | {given} | {t_arrays:.3f} |\n"
                  f"| plain (before) | {given} | {t_old:.3f} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
