"""The ``granular-crack sweep`` command: ensembles of runs, locally or on a Dask cluster."""

from __future__ import annotations

import sys
from pathlib import Path

import click


@click.command("sweep")
@click.argument("sweep_file", type=click.Path(dir_okay=False, path_type=str))
@click.option(
    "--out",
    "out",
    default=None,
    type=click.Path(file_okay=False, path_type=str),
    help="Output folder (default: the sweep file's [output] directory).",
)
@click.option(
    "--workers",
    default=None,
    type=click.IntRange(min=1),
    help="Processes on this machine (default: its cores).",
)
@click.option(
    "--scheduler",
    default=None,
    help="Address of an existing Dask scheduler (tcp://host:8786) to run on instead.",
)
@click.option(
    "--timeout",
    default=10.0,
    show_default=True,
    type=click.FloatRange(min=0, min_open=True),
    help="Seconds to wait for the scheduler.",
)
@click.option("--dry-run", is_flag=True, help="List the runs (and which are done) without running.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def sweep_command(
    sweep_file: str,
    out: str | None,
    workers: int | None,
    scheduler: str | None,
    timeout: float,
    dry_run: bool,
    quiet: bool,
) -> None:
    """Run a grid of scenes times seeds (SWEEP_FILE, TOML; see docs/scaling.md).

    Each run writes its own file named by a hash of its scene; started again,
    the sweep skips the runs already complete. The per-run statistics go to
    summary.csv and the seeds pooled per grid point to pooled.csv.
    """
    from granular_crack.scenefile import scene_to_toml
    from granular_crack.sweep import Sweep, SweepError, execute, existing_run

    try:
        sweep = Sweep.load(sweep_file, directory=Path(out) if out else None)
        runs = sweep.check()
    except SweepError as err:
        raise click.UsageError(str(err)) from None
    if dry_run:
        # What a real start would do with each run file: the same check (existing_run).
        status = {r.id: existing_run(r.path, scene_to_toml(r.scene))[1] for r in runs}
        done = sum(s == "done" for s in status.values())
        click.echo(f"{sweep_file}: {len(runs)} runs ({done} already done) into {sweep.directory}")
        for r in runs:
            point = ", ".join(f"{k}={v}" for k, v in r.point)
            why = status[r.id]
            label = why if why in ("done", "to run") else f"to run again ({why})"
            click.echo(f"  {r.id}  seed={r.scene.seed}  {point}  {label}")
        return
    done = sum(r.path.exists() for r in runs)
    click.echo(f"{sweep_file}: {len(runs)} runs ({done} with a run file) into {sweep.directory}")
    bar = None
    if not quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=len(runs), unit="run", file=sys.stderr)

    def on_done(n: int, total: int) -> None:
        if bar is not None:
            bar.n = n
            bar.refresh()

    try:
        rows = execute(sweep, workers=workers, scheduler=scheduler, timeout=timeout, on_done=on_done)
    except SweepError as err:  # the sweep was fine; running it was not (a scheduler, a full disk)
        raise click.ClickException(str(err)) from None
    finally:
        if bar is not None:
            bar.close()
    meanwhile = sum(bool(row.get("done_meanwhile")) for row in rows)
    skipped = sum(bool(row["skipped"]) for row in rows)
    ran = len(rows) - skipped - meanwhile
    redone = [row for row in rows if "redone" in row]
    for row in redone:
        click.echo(f"redone {Path(row['file']).name}: {row['redone']}", err=True)
    # Runs another sweep into this folder finished meanwhile were counted as run here.
    also = f", found done meanwhile {meanwhile}" if meanwhile else ""
    click.echo(f"ran {ran}, skipped {skipped}{also}; summary: {sweep.directory / 'summary.csv'}")
