"""``granular-crack plot`` and ``granular-crack reproduce``: figures from the command line."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import click


@click.command("plot")
@click.argument("run_file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="PNG to write (default: RUN_FILE with .png).",
)
@click.option("--dpi", default=110, show_default=True, help="Resolution of the PNG.")
def plot_command(run_file: Path, out: Path | None, dpi: int) -> None:
    """Draw any run (an HDF5 run file): crack map, F and nu, P^>(s) per window, depth profile."""
    from granular_crack.cli import _check_writable
    from granular_crack.figures import plot_run
    from granular_crack.io import load

    try:
        result = load(run_file)
    except (OSError, ValueError, KeyError) as err:
        raise click.UsageError(f"{run_file}: cannot read the run: {err}") from None
    out = out or _default_out(run_file, ".png")
    _check_writable(str(out), run_file)
    try:
        plot_run(result, out, dpi=dpi)
    except OSError as err:  # a full disk, a folder made read-only meanwhile
        raise click.ClickException(f"cannot write {out}: {err.strerror or err}") from None
    click.echo(f"wrote {out}")


def _default_out(run_file: Path, suffix: str) -> Path:
    """RUN_FILE with ``suffix``, the default ``--out``; a usage error where that is the run file itself."""
    out = run_file.with_suffix(suffix)
    if out == run_file:
        raise click.UsageError(
            f"{run_file}: the default output, RUN_FILE with {suffix}, is the run file itself: give --out"
        )
    return out


@click.command("animate")
@click.argument("run_file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help=(
        "MP4 (needs ffmpeg, or the video extra) or GIF to write (default: RUN_FILE with .mp4 if "
        "ffmpeg is found, else .gif)."
    ),
)
@click.option("--frames", default=60, show_default=True, help="Frames, evenly spread over the run.")
@click.option("--fps", default=10, show_default=True, help="Frames per second.")
@click.option("--dpi", default=100, show_default=True, help="Resolution of the frames.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def animate_command(run_file: Path, out: Path | None, frames: int, fps: int, dpi: int, quiet: bool) -> None:
    """Animate a run (an HDF5 run file): the crack map growing, coloured by crack time, F(t) beside it.

    A progress bar is drawn on stderr when it is a terminal. The file is
    written atomically: it appears only once complete.
    """
    from granular_crack.cli import _check_writable
    from granular_crack.figures import animate_run, ffmpeg_settings
    from granular_crack.io import load

    if out is None:
        out = _default_out(run_file, ".mp4" if ffmpeg_settings() is not None else ".gif")
    _check_writable(str(out), run_file)
    try:
        result = load(run_file)
    except (OSError, ValueError, KeyError) as err:
        raise click.UsageError(f"{run_file}: cannot read the run: {err}") from None
    bar = None
    if not quiet and sys.stderr.isatty():
        from tqdm.auto import tqdm

        bar = tqdm(total=None, unit="frame", file=sys.stderr)

    def progress(frame: int, total: int) -> None:
        if bar is not None:
            bar.total = total
            bar.n = frame + 1
            bar.refresh()

    try:
        animate_run(result, out, frames=frames, fps=fps, dpi=dpi, progress=progress)
    except ValueError as err:
        raise click.UsageError(f"{run_file}: {err}") from None
    finally:
        if bar is not None:
            bar.close()
    click.echo(f"wrote {out}")


def _figure_names() -> list[str]:
    from granular_crack.reproduce import FIGURES

    return list(FIGURES)


@click.command("reproduce")
@click.argument("figures", nargs=-1)
@click.option(
    "--out",
    "out_dir",
    default="out/figures",
    show_default=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder of the PNG files.",
)
@click.option(
    "--runs",
    "runs_dir",
    default="out/runs",
    show_default=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Cache of run files (reused while scene and version match).",
)
@click.option(
    "--doc",
    default=None,
    type=click.Path(dir_okay=False, path_type=Path),
    help="Also measure the paper's numbers and write this Markdown file.",
)
@click.option("--size-scale", default=1.0, show_default=True, help="Scale the lattice sizes (quick checks).")
@click.option(
    "--time-scale",
    default=1.0,
    show_default=True,
    help="Scale avalanche counts and the paper's time windows (quick checks).",
)
@click.option("--boot", "n_boot", default=200, show_default=True, help="Bootstrap resamples for tau.")
@click.option(
    "--seeds",
    "n_seeds",
    default=4,
    show_default=True,
    type=click.IntRange(min=1),
    help="Seeds of each experiment's ensemble (seeds 1..N; the numbers' errors shrink as 1/sqrt(N)).",
)
@click.option("--fresh", is_flag=True, help="Run every experiment again, ignoring the cache.")
@click.option("--list", "list_only", is_flag=True, help="List the figures and exit.")
@click.option("--quiet", is_flag=True, help="Do not report progress.")
def reproduce_command(
    figures: tuple[str, ...],
    out_dir: Path,
    runs_dir: Path,
    doc: Path | None,
    size_scale: float,
    time_scale: float,
    n_boot: int,
    n_seeds: int,
    fresh: bool,
    list_only: bool,
    quiet: bool,
) -> None:
    """Regenerate the paper's FIGURES (default: all) as PNG files, and with --doc its numbers.

    `granular-crack reproduce --doc out/reproduction.md` makes every figure (in
    out/figures) and the document that sets the measured numbers beside the
    paper's claims. `granular-crack reproduce --out docs/figures --doc
    docs/reproduction.md --fresh` refreshes the repository's copy.
    """
    from granular_crack.reproduce import FIGURES, reproduce

    if list_only:
        for name, fig in FIGURES.items():
            click.echo(f"{name:14s} {fig.caption}")
        return
    for name, value in (("--size-scale", size_scale), ("--time-scale", time_scale)):
        if not 0 < value <= 1:
            raise click.UsageError(f"{name}={value} is not allowed: it must be in (0, 1]")
    unknown = [f for f in figures if f not in FIGURES]
    if unknown:
        raise click.UsageError(f"unknown figure {unknown[0]!r}: the figures are {', '.join(FIGURES)}")
    command = "granular-crack " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else ""
    if not command.startswith("granular-crack reproduce"):
        command = "granular-crack reproduce"
    out = reproduce(
        figures or None,
        out_dir=out_dir,
        runs_dir=runs_dir,
        doc=doc,
        size_scale=size_scale,
        time_scale=time_scale,
        n_boot=n_boot,
        fresh=fresh,
        quiet=quiet,
        command=command,
        seeds=tuple(range(1, n_seeds + 1)),
    )
    if quiet:
        for path in out["figures"]:
            click.echo(f"wrote {path}")
        if doc is not None:
            click.echo(f"wrote {doc}")
