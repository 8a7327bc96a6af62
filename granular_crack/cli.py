"""The ``granular-crack`` command line."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
from collections.abc import Callable, Iterator
from typing import Any, cast

import click

from granular_crack._version import __version__


class _Group(click.Group):
    """Plugin failures (an import error in a distribution, a misspelt hook) end in one clear line."""

    def invoke(self, ctx: click.Context) -> Any:
        import pluggy

        from granular_crack.registry import PluginError

        try:
            return super().invoke(ctx)
        except (PluginError, pluggy.PluginValidationError) as err:
            raise click.ClickException(f"plugin error: {err}") from None


@click.group(cls=_Group)
@click.version_option(__version__, prog_name="granular-crack")
def main() -> None:
    """Simulate cracking avalanches in piles of brittle grains (F. Slanina's model)."""


@main.command()
@click.argument("scene_file", required=False, type=click.Path(dir_okay=False, path_type=str))
@click.option("--width", default=200, show_default=True, help="Grains per row L (>= 3).")
@click.option("--height", default=200, show_default=True, help="Rows H (>= 1).")
@click.option("--alpha", default=0.9, show_default=True, help="Ductility, in [0, 1].")
@click.option("--beta", default=0.25, show_default=True, help="Disorder of q, in [0, 1].")
@click.option("--seed", default=1, show_default=True, help="Seed of the run (>= 0).")
@click.option(
    "--avalanches",
    "max_avalanches",
    default=5000,
    show_default=True,
    type=click.IntRange(min=0),  # its own name in the message (the scene's is max_avalanches)
    help="Stop after this many avalanches (0: no limit).",
)
@click.option(
    "--max-cracked-fraction", default=None, type=float, help="Stop once this fraction of grains is cracked."
)
@click.option("--threshold", default=1.0, show_default=True, help="Crack threshold w_thr.")
@click.option("--backend", default="numba", show_default=True, type=click.Choice(["numba", "reference"]))
@click.option(
    "--strict",
    is_flag=True,
    help="Fail instead of falling back to the reference backend when the compiled one cannot run "
    "a component.",
)
@click.option(
    "--out",
    "out",
    default=None,
    type=click.Path(dir_okay=False, path_type=str),
    help="Write the run to this HDF5 file (written atomically).",
)
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@click.option(
    "--record",
    "records",
    multiple=True,
    metavar="NAME",
    help="Also keep what this recorder computes in the --out file (repeatable; "
    "`granular-crack plugins` lists the recorders).",
)
@click.option(
    "--checkpoint-every",
    default=None,
    metavar="N|Ns",
    help="Save a checkpoint (OUT.ckpt) every N avalanches, or every N seconds with "
    "a trailing s; a run started again with the same OUT resumes from it.",
)
@click.pass_context
def run(
    ctx: click.Context,
    scene_file: str | None,
    width: int,
    height: int,
    alpha: float,
    beta: float,
    seed: int,
    max_avalanches: int,
    max_cracked_fraction: float | None,
    threshold: float,
    backend: str,
    strict: bool,
    out: str | None,
    quiet: bool,
    as_json: bool,
    records: tuple[str, ...],
    checkpoint_every: str | None,
) -> None:
    """Run one scene and summarise it.

    Without SCENE_FILE the scene is the paper's 200 x 200, alpha 0.9, beta
    0.25 (the flag defaults). With SCENE_FILE (TOML, see docs/scenes.md)
    the file gives the scene and only the flags given on the command line
    override it. A progress bar is drawn on stderr when it is a terminal.
    """
    import attrs

    from granular_crack import simulate
    from granular_crack.engine.checkpoint import CheckpointError
    from granular_crack.scene import Scene
    from granular_crack.scenefile import load_scene, locate

    values: dict[str, Any] = {
        "width": width, "height": height, "alpha": alpha, "beta": beta, "seed": seed,
        "threshold": threshold, "max_avalanches": max_avalanches or None,
        "max_cracked_fraction": max_cracked_fraction, "backend": backend,
    }  # fmt: skip
    try:
        if scene_file is None:
            scene = Scene(**values)
        else:
            given = {
                key: value
                for key, value in values.items()
                if ctx.get_parameter_source(key) is not click.core.ParameterSource.DEFAULT
            }
            scene = attrs.evolve(load_scene(scene_file), **given)
    except ValueError as err:
        raise click.UsageError(str(err)) from None
    if out is not None:
        # The scene file, and any file a component reads (a dag lattice's graph, lattice_params.path).
        params = ("lattice_params", "transfer_params", "q_params", "crack_params", "loading_params")
        named = [v for field in params for v in getattr(scene, field).values() if isinstance(v, str)]
        inputs = [*([scene_file] if scene_file is not None else []), *filter(os.path.isfile, named)]
        _check_writable(out, *inputs)
    recorders = _recorders(records, scene, out)
    every = _checkpoint_every(checkpoint_every, out)
    if out is not None:
        from granular_crack.io import remove_stale_temporaries

        # What a writer of this output killed mid-write left (never a complete file).
        remove_stale_temporaries(out)
        remove_stale_temporaries(f"{out}.ckpt")
    import warnings

    from granular_crack.engine import BackendFallbackError, BackendFallbackWarning
    from granular_crack.errors import ComponentError

    with (
        _progress_bar(enabled=not quiet and sys.stderr.isatty()) as progress,
        _kernel_clock(scene.backend == "numba") as kernels,
        warnings.catch_warnings(record=True) as caught,
    ):
        warnings.simplefilter("always", BackendFallbackWarning)
        try:
            if every is None:
                result = simulate(scene, progress=progress, strict=strict)
            else:
                result = _run_checkpointed(scene, f"{out}.ckpt", every, progress, strict)
        except MemoryError as err:  # too big for this machine
            raise click.UsageError(str(err)) from None
        except BackendFallbackError as err:
            raise click.ClickException(f"{err} (drop --strict to let it fall back)") from None
        except CheckpointError as err:  # names the checkpoint, not a key of the scene file
            raise click.UsageError(str(err)) from None
        except ComponentError as err:  # a component broke its contract mid-run: not a usage error
            raise click.ClickException(f"the run stopped: {err}") from None
        except ValueError as err:  # a component rejects its parameters: name the file's line
            raise click.UsageError(str(err if scene_file is None else locate(err, scene_file))) from None
    for w in caught:  # one readable line per warning (a fallback, a checkpoint not written), no dump
        if issubclass(w.category, BackendFallbackWarning):
            click.echo(f"warning: {w.message} (--strict makes this an error)", err=True)
        else:
            click.echo(f"warning: {w.message}", err=True)
    unsaved = None
    if out is not None:
        from granular_crack.io import save

        try:
            save(result, out, records={name: rec.record(result) for name, rec in recorders.items()})
        except OSError as err:  # a full disk: say so after the summary, which keeps the numbers
            unsaved = err
        else:
            if every is not None:
                # Only once the output is safely written: a kill before this resumes again.
                with contextlib.suppress(FileNotFoundError):  # the run ended before its first one
                    os.remove(f"{out}.ckpt")
    summary = result.summary()
    # The run's own time and the kernels' compilation (or cache loads), told apart.
    kernel_seconds = kernels.seconds if kernels else 0.0
    summary["kernel_time"] = kernel_seconds
    summary["run_time"] = max(0.0, result.wall_time - kernel_seconds)
    summary["seed"] = scene.seed
    summary["backend"] = result.backend
    summary["update"] = result.update
    if out is not None and unsaved is None:
        summary["out"] = out
    if as_json:
        click.echo(json.dumps(summary))
        _fail_unsaved(unsaved, every is not None and os.path.exists(f"{out}.ckpt"))
        return
    lo, hi = cast(tuple[int, int], summary["mean_force_window"])
    click.echo(
        f"scene        : {scene.width} x {scene.height}, alpha={scene.alpha}, beta={scene.beta}, "
        f"seed={scene.seed}, backend={result.backend}"
    )
    click.echo(f"update       : {result.update}")
    click.echo(f"avalanches   : {summary['avalanches']}")
    click.echo(f"cracked nu   : {summary['cracked_fraction']:.4f}")
    click.echo(f"mean force   : {summary['mean_force']:.4f} (stationary window: avalanches {lo}..{hi})")
    click.echo(f"stop reason  : {summary['stop_reason']}")
    click.echo(f"wall time    : {summary['run_time']:.2f} s{_kernel_note(kernels)}")
    if out is not None and unsaved is None:
        click.echo(f"written      : {out}")
    _fail_unsaved(unsaved, every is not None and os.path.exists(f"{out}.ckpt"))


def _fail_unsaved(err: OSError | None, checkpoint_kept: bool) -> None:
    """The run finished but its file could not be written: one line saying what to do."""
    if err is None:
        return
    kept = (
        " (its checkpoint is kept: run the same command again once there is room)" if checkpoint_kept else ""
    )
    raise click.ClickException(
        f"{err}. The run finished (summary above) but was not written{kept}; nothing half-written is left."
    )


@contextlib.contextmanager
def _kernel_clock(compiled: bool) -> Iterator[Any]:
    """Time the kernels' compilation or cache loads; say on stderr, once, when they compile."""
    if not compiled:
        yield None
        return
    from granular_crack._kernels.compilation import kernel_time

    def announce() -> None:
        from tqdm import tqdm

        # tqdm.write keeps a progress bar, if one is drawn, intact below the line.
        tqdm.write(
            "granular-crack: compiling the numba kernels this run needs (numba's cache has no "
            "current copy); later runs load them from the cache",
            file=sys.stderr,
        )

    with kernel_time(announce) as clock:
        yield clock


def _kernel_note(kernels: Any) -> str:
    """`` + N s compiling ...`` for the summary's wall-time line; empty without compiled kernels."""
    if kernels is None:
        return ""
    from granular_crack._kernels.compilation import cache_write_failed

    cached = "not cached: see the warning" if cache_write_failed() else "cached for later runs"
    what = f"compiling the kernels ({cached})" if kernels.compiled else "loading the compiled kernels"
    return f" (+ {kernels.seconds:.2f} s {what})"


def _recorders(names: tuple[str, ...], scene: Any, out: str | None) -> dict[str, Any]:
    """The recorders the scene and ``--record`` name, built for ``scene`` (checked before the run)."""
    if not names and not scene.record:
        return {}
    if out is None:
        raise click.UsageError("recorders need --out (the records are kept in the run file)")
    from granular_crack.recorder import build_recorders

    try:
        return build_recorders(names, scene)
    except ValueError as err:
        raise click.UsageError(f"record: {err}") from None


def _checkpoint_every(value: str | None, out: str | None) -> tuple[int | None, float | None] | None:
    """``(avalanches, seconds)`` from ``--checkpoint-every``, or None without it."""
    if value is None:
        return None
    if out is None:
        raise click.UsageError("--checkpoint-every needs --out (the checkpoint is OUT.ckpt)")
    text = value.strip()
    try:
        number = float(text[:-1]) if text.endswith("s") else int(text)
    except ValueError:
        number = -1
    if not number > 0:  # NaN too; "infs" is allowed: no save before the end
        raise click.UsageError(
            f"--checkpoint-every {value!r} is not allowed: give avalanches (an integer >= 1) "
            "or seconds with a trailing s (a number > 0, e.g. 30s)"
        )
    return (None, float(number)) if text.endswith("s") else (int(number), None)


def _run_checkpointed(
    scene: Any, path: str, every: tuple[int | None, float | None], progress: Any, strict: bool = False
) -> Any:
    from granular_crack.engine.checkpoint import run_with_checkpoints
    from granular_crack.engine.progress import Progress

    def on_chunk(run: Any) -> None:
        if progress is not None:
            progress(
                Progress(
                    avalanches=run.t,
                    cracked_fraction=float(run.state.cracked.mean()),
                    elapsed=run.elapsed,
                    max_avalanches=scene.max_avalanches,
                    max_cracked_fraction=scene.max_cracked_fraction,
                    done=run.done,
                )
            )

    return run_with_checkpoints(
        scene, path, every_avalanches=every[0], every_seconds=every[1], on_chunk=on_chunk, strict=strict
    )


def _check_writable(out: str, *inputs: str | os.PathLike[str]) -> None:
    """Fail before the work, not after it: a missing or read-only output folder, or an input as output.

    ``inputs`` are the files the command reads (a scene file, a run file): writing the output
    over one of them would destroy it.
    """
    folder = os.path.dirname(out) or "."
    if not os.path.isdir(folder):
        raise click.UsageError(f"--out {out!r}: the folder {folder!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise click.UsageError(f"--out {out!r}: the folder {folder!r} is not writable")
    for path in inputs:
        with contextlib.suppress(OSError):  # a missing output is no input
            if os.path.samefile(out, path):
                raise click.UsageError(
                    f"--out {out!r} is the input file {os.fspath(path)!r}: writing it would destroy "
                    "the input; give another path"
                )


@contextlib.contextmanager
def _progress_bar(enabled: bool) -> Iterator[Callable[[Any], None] | None]:
    """A progress bar on stderr fed by the engine's progress reports, or None when disabled."""
    if not enabled:
        yield None
        return
    from granular_crack.engine.progress import ProgressBar

    # A terminal that reports no size (0 x 0, e.g. a bare pty) would hide the bar.
    size = shutil.get_terminal_size((100, 20))
    bar = ProgressBar(file=sys.stderr, ncols=size.columns or 100, nrows=max(size.lines, 20))
    try:
        yield bar
    finally:
        bar.close()


@main.group()
def scene() -> None:
    """Scene files (TOML): check them, print them."""


@scene.command("check")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=str))
@click.option("--print", "show", is_flag=True, help="Print each scene in full (every field).")
def scene_check(files: tuple[str, ...], show: bool) -> None:
    """Validate scene FILES without running them: keys, types, ranges, components and their lattice."""
    import warnings

    from granular_crack.components import build
    from granular_crack.engine import BackendFallbackWarning, choose_backend, paths
    from granular_crack.engine.driver import lattice_graph
    from granular_crack.engine.memory import check_memory
    from granular_crack.engine.numba_backend import UPDATE_WORDS, lattice_update
    from granular_crack.recorder import build_recorders
    from granular_crack.scenefile import load_scene, locate, scene_to_toml

    failed = 0
    for path in files:
        note = ""
        update = ""
        try:
            s = load_scene(path)
            components = build(s)
            build_recorders((), s)
            with warnings.catch_warnings():  # a fallback to the reference backend is no error
                warnings.simplefilter("ignore", BackendFallbackWarning)
                # What run refuses (numba-only options) is refused here.
                backend, _, _ = choose_backend(s, components)
            try:
                check_memory(s)
            except MemoryError as err:  # may be meant for a bigger machine: say so, do not fail
                note = f"; its lattice was not built: {err}"
            else:
                try:
                    graph = lattice_graph(components.lattice)  # a lattice read from a file reads it here
                except (ValueError, MemoryError):
                    raise
                except Exception as err:  # a plugin's graph() that fails: this file's error, not a crash
                    raise ValueError(
                        f"lattice {s.lattice!r}: graph() raised {type(err).__name__}: {err}"
                    ) from None
                if backend == "numba":  # on the reference backend the field is recomputed in full
                    update = f"lattice: {UPDATE_WORDS[lattice_update(graph)]} update; "
        except ValueError as err:
            failed += 1
            message = str(locate(err, path))
            click.echo(message if message.startswith(path) else f"{path}: {message}", err=True)
            continue
        taken = paths(components)
        where = f"{update}crack rule: {taken['crack']}; loading: {taken['loading']}"
        if backend == "reference" and s.backend == "reference":  # a fallback says why, above
            where = "backend: reference, as the scene asks (components in Python, field recomputed in full)"
        click.echo(
            f"{path}: ok ({s.width} x {s.height}, alpha={s.alpha}, beta={s.beta}, seed={s.seed}; "
            f"{where}){note}"
        )
        if show:
            click.echo(scene_to_toml(s))
    if failed:
        raise SystemExit(1)


from granular_crack.cli_compile import compile_command  # noqa: E402
from granular_crack.cli_plugins import plugins_command  # noqa: E402

main.add_command(compile_command)

main.add_command(plugins_command)

from granular_crack.cli_figures import animate_command, plot_command, reproduce_command  # noqa: E402

main.add_command(animate_command)
main.add_command(plot_command)
main.add_command(reproduce_command)

from granular_crack.cli_sweep import sweep_command  # noqa: E402

main.add_command(sweep_command)

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

from granular_crack.cli_study import study_command  # noqa: E402

main.add_command(study_command)
