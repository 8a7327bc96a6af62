"""The ``granular-crack`` command line."""

from __future__ import annotations

import json
import sys

import click

from granular_crack._version import __version__


@click.group()
@click.version_option(__version__, prog_name="granular-crack")
def main() -> None:
    """Simulate cracking avalanches in piles of brittle grains (F. Slanina's model)."""


@main.command()
@click.option("--width", default=200, show_default=True, help="Grains per row L (>= 3).")
@click.option("--height", default=200, show_default=True, help="Rows H (>= 1).")
@click.option("--alpha", default=0.9, show_default=True, help="Ductility, in [0, 1].")
@click.option("--beta", default=0.25, show_default=True, help="Disorder of q, in [0, 1].")
@click.option("--seed", default=1, show_default=True, help="Seed of the run (>= 0).")
@click.option("--avalanches", "max_avalanches", default=5000, show_default=True, type=int,
              help="Stop after this many avalanches (0: no limit).")
@click.option("--max-cracked-fraction", default=None, type=float,
              help="Stop once this fraction of grains is cracked.")
@click.option("--threshold", default=1.0, show_default=True, help="Crack threshold w_thr.")
@click.option("--backend", default="numba", show_default=True,
              type=click.Choice(["numba", "reference"]))
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def run(
    width: int,
    height: int,
    alpha: float,
    beta: float,
    seed: int,
    max_avalanches: int,
    max_cracked_fraction: float | None,
    threshold: float,
    backend: str,
    as_json: bool,
) -> None:
    """Run one scene (by default the paper's 200 x 200, alpha 0.9, beta 0.25) and summarise it."""
    from granular_crack import Scene, simulate

    try:
        scene = Scene(
            width=width, height=height, alpha=alpha, beta=beta, seed=seed, threshold=threshold,
            max_avalanches=max_avalanches or None, max_cracked_fraction=max_cracked_fraction,
            backend=backend,
        )  # fmt: skip
    except ValueError as err:
        raise click.UsageError(str(err)) from None
    result = simulate(scene)
    summary = result.summary()
    summary["seed"] = seed
    summary["backend"] = backend
    if as_json:
        click.echo(json.dumps(summary))
        return
    lo, hi = summary["mean_force_window"]  # type: ignore[misc]
    click.echo(f"scene        : {width} x {height}, alpha={alpha}, beta={beta}, seed={seed}, backend={backend}")
    click.echo(f"avalanches   : {summary['avalanches']}")
    click.echo(f"cracked nu   : {summary['cracked_fraction']:.4f}")
    click.echo(f"mean force   : {summary['mean_force']:.4f} (avalanches {lo}..{hi})")
    click.echo(f"stop reason  : {summary['stop_reason']}")
    click.echo(f"wall time    : {summary['wall_time']:.2f} s")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
