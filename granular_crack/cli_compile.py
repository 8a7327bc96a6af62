"""``granular-crack compile``: the kernels of a plain run compiled ahead of time (``_kernels/aot.py``)."""

from __future__ import annotations

import time
from pathlib import Path

import click


@click.command("compile")
@click.option(
    "--dir",
    "target",
    default=None,
    type=click.Path(file_okay=False, path_type=Path),
    help="Build into this folder (default: $GRANULAR_CRACK_AOT_DIR, or granular-crack/aot in the "
    "user's cache).",
)
@click.option("--clean", is_flag=True, help="Remove the modules built there instead.")
@click.option("--force", is_flag=True, help="Build again even where a current module is there.")
@click.option(
    "--optional",
    is_flag=True,
    help="Where the build fails (no C compiler), warn and exit 0: runs then compile just in time.",
)
def compile_command(target: Path | None, clean: bool, force: bool, optional: bool) -> None:
    """Compile a plain run's kernels ahead of time, so that no run waits for numba's compiler.

    Builds an extension module (numba.pycc, for this machine's CPU; it needs a
    C compiler) with the kernels of a plain run on the paper's lattice: the
    square rows, the built-in threshold rule and extremal loading. Runs use it
    wherever it matches the installed sources, numba, NumPy and Python, and
    compile just in time otherwise; build it again after upgrading any of them.
    """
    from granular_crack._kernels import aot

    base = target if target is not None else aot.folder()
    if clean:
        click.echo(f"removed {aot.clean(base)} files from {base}")
        return
    if not force:
        current = aot.load_from(base)
        if current is not None:
            click.echo(f"already built for these sources and versions: {current.path}")
            return
    click.echo(f"compiling the kernels of a plain run ahead of time into {base} (about half a minute) ...")
    start = time.perf_counter()
    try:
        path = aot.build(base)
    except Exception as err:  # a failed build is reported, never a traceback
        if optional:
            click.echo(f"warning: {err}; runs will compile their kernels just in time", err=True)
            return
        raise click.ClickException(str(err)) from None
    click.echo(f"built {path} in {time.perf_counter() - start:.1f} s")
