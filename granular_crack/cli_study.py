"""The ``granular-crack study NAME`` command: one of the studies of docs/studies/, regenerated."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from granular_crack.studies import STUDIES


@click.command("study")
@click.argument("name", type=click.Choice(list(STUDIES)))
@click.option("--quick", is_flag=True, help="The small version (fewer sizes and seeds); the page says so.")
@click.option(
    "--out",
    default=None,
    type=click.Path(file_okay=False, path_type=str),
    help="Folder of the study's runs (default study-runs/NAME or study-runs/NAME-quick); "
    "runs found there are not run again.",
)
@click.option(
    "--docs",
    default="out/studies",
    show_default=True,
    type=click.Path(file_okay=False, path_type=str),
    help="Folder of the page NAME.md and its figures; --docs docs/studies refreshes the tracked pages.",
)
@click.option(
    "--workers",
    default=None,
    type=click.IntRange(min=1),
    help="Processes on this machine (default: its cores).",
)
@click.option("--scheduler", default=None, help="Address of an existing Dask scheduler (tcp://host:8786).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def study_command(
    name: str,
    quick: bool,
    out: str | None,
    docs: str,
    workers: int | None,
    scheduler: str | None,
    quiet: bool,
) -> None:
    """Run study NAME through the sweep engine and write docs/studies/NAME.md (see docs/studies/)."""
    from granular_crack.studies import run_study
    from granular_crack.sweep import SweepError

    bar = None
    if not quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(unit="run", file=sys.stderr)

    def on_done(n: int, total: int) -> None:
        if bar is not None:
            bar.total = total
            bar.n = n
            bar.refresh()

    command = " ".join(["granular-crack study", name, *(["--quick"] if quick else []), "--docs", docs])
    try:
        page = run_study(
            name, quick=quick, workers=workers, scheduler=scheduler, out=Path(out) if out else None,
            docs=Path(docs), command=command, on_done=on_done,
        )  # fmt: skip
    except SweepError as err:
        raise click.UsageError(str(err)) from None
    finally:
        if bar is not None:
            bar.close()
    click.echo(f"study {name}: {page}")
