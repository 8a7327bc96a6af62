"""Ensembles: a grid of scene values times seeds, run locally or on a Dask cluster.

A sweep file (TOML) names a base scene, the grid and the seeds::

    [scene]                  # any scene-file key (docs/scenes.md)
    width = 64
    height = 64
    max_avalanches = 1000

    [grid]                   # every combination of these lists is a grid point
    alpha = [0.5, 0.9]
    beta = [0.25, 1.0]

    [seeds]                  # either count (and start), or list
    count = 4
    start = 1

    [output]
    directory = "sweep-out"  # relative to the sweep file

Each run writes ``<directory>/runs/<id>.h5``, where ``<id>`` is a hash of its
scene-file text, so a run is found again whatever order the grid is walked
in. A sweep started again skips every run whose file exists (files are
written atomically, so an existing file is a complete one) and loses only
the runs in flight. The per-run statistics go to ``<directory>/summary.csv``,
the seeds pooled per grid point to ``<directory>/pooled.csv``.

By default runs go to a pool of processes on this machine; with a scheduler
address they go to an existing Dask distributed cluster (whose workers must
see the same output directory). Nothing here schedules work itself.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import itertools
import math
import os
import secrets
import threading
import tomllib
from collections.abc import Callable, Generator, Iterable, Iterator, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import attrs

from granular_crack.scene import Scene
from granular_crack.scenefile import SceneFileError, fields, scene_from_dict, scene_to_toml

__all__ = [
    "Run",
    "Sweep",
    "SweepError",
    "execute",
    "pool_sweep",
    "read_summary",
    "run_one",
    "scene_id",
    "write_summary",
]

SWEEP_TABLES = ("scene", "grid", "seeds", "output")

#: The most runs one sweep file may hold: each is a file and a summary row, and every
#: one is built and checked before anything runs, so that must stay quick.
MAX_RUNS = 100_000


class SweepError(ValueError):
    """A sweep that cannot run: names the file, the key and what is allowed."""


@attrs.frozen
class Run:
    """One run of a sweep: its scene, its id, and where its output goes.

    Attributes
    ----------
    scene : Scene
        What it runs (the grid point's values and the seed set).
    point : tuple of (str, Any) pairs
        The grid point, ``(key, value)`` in grid order.
    path : Path
        Its output file, ``runs/<id>.h5``.
    """

    scene: Scene
    point: tuple[tuple[str, Any], ...]
    path: Path

    @property
    def id(self) -> str:
        """The run's id: its file name without ``.h5``."""
        return self.path.stem


def scene_id(scene: Scene) -> str:
    """A stable 16-hex-digit id of a scene: the hash of its scene-file text.

    Parameters
    ----------
    scene : Scene
        The scene.

    Returns
    -------
    str
        16 hexadecimal digits.
    """
    return hashlib.sha256(scene_to_toml(scene).encode("utf-8")).hexdigest()[:16]


@attrs.frozen
class Sweep:
    """A parsed sweep file.

    Attributes
    ----------
    base : mapping of str to object
        The ``[scene]`` table.
    grid : mapping of str to tuple of object
        ``{key: values}``, each a non-empty list, in file order.
    seeds : tuple of int
        The seeds, each grid point is run once per seed.
    directory : path-like
        Where run files and the summary go.
    source : str
        The sweep file's name, for messages.
    """

    base: Mapping[str, Any]
    grid: Mapping[str, tuple[Any, ...]]
    seeds: tuple[int, ...]
    directory: Path
    source: str = "<string>"

    @classmethod
    def from_toml(cls, text: str, *, source: str = "<string>", directory: Path | None = None) -> Sweep:
        """Parse sweep-file text; every error names ``source`` and the key.

        Parameters
        ----------
        text : str
            The sweep file's TOML text.
        source : str, optional
            The file name, for error messages.
        directory : Path or None, optional
            The output folder; default the one the file names.

        Returns
        -------
        Sweep
            The parsed sweep.
        """
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SweepError(f"{source}: not valid TOML: {exc}") from None
        for key in data:
            if key not in SWEEP_TABLES:
                raise SweepError(
                    f"{source}: unknown key {key!r}: a sweep file has the tables {', '.join(SWEEP_TABLES)}"
                )
        for key in SWEEP_TABLES:
            if key in data and not isinstance(data[key], dict):
                raise SweepError(f"{source}: {key} must be a table ([{key}])")
        base = dict(data.get("scene", {}))
        if "seed" in base:
            raise SweepError(f"{source}: scene.seed is not allowed in a sweep: give the seeds in [seeds]")
        grid_table = data.get("grid", {})
        known = fields()
        grid: dict[str, tuple[Any, ...]] = {}
        for key, values in grid_table.items():
            if key == "seed":
                raise SweepError(f"{source}: grid.seed is not allowed: give the seeds in [seeds]")
            if key not in known:
                raise SweepError(
                    f"{source}: grid.{key} is not a scene key: allowed are "
                    f"{', '.join(k for k in known if k != 'seed')}"
                )
            if not isinstance(values, list) or not values:
                raise SweepError(f"{source}: grid.{key}={values!r} must be a non-empty list of values")
            repeated = [v for i, v in enumerate(values) if v in values[:i]]
            if repeated:
                raise SweepError(f"{source}: grid.{key}={values!r} repeats the value {repeated[0]!r}")
            grid[key] = tuple(values)
        seeds = _seeds(data.get("seeds", {"count": 1, "start": 0}), source)
        n_runs = math.prod(len(v) for v in grid.values()) * len(seeds)
        if n_runs > MAX_RUNS:
            points = math.prod(len(v) for v in grid.values())
            raise SweepError(
                f"{source}: the sweep has {n_runs} runs ({points} grid points x {len(seeds)} seeds): "
                f"at most {MAX_RUNS} are allowed in one sweep file; split it into several"
            )
        out = data.get("output", {})
        for key in out:
            if key != "directory":
                raise SweepError(f"{source}: unknown key output.{key!r}: allowed is directory")
        if directory is None:
            name = out.get("directory", "sweep-out")
            if not isinstance(name, str) or not name:
                raise SweepError(f"{source}: output.directory={name!r} must be a non-empty string")
            folder = Path(source).parent if source != "<string>" else Path(".")
            directory = folder / name
        sweep = cls(base=base, grid=grid, seeds=seeds, directory=Path(directory), source=source)
        sweep.runs()  # validate every scene now, before anything runs or is written
        return sweep

    @classmethod
    def load(cls, path: str | Path, *, directory: Path | None = None) -> Sweep:
        """Read a sweep file.

        Parameters
        ----------
        path : str or Path
            The sweep file (TOML).
        directory : Path or None, optional
            The output folder; default the one the file names.

        Returns
        -------
        Sweep
            The parsed sweep.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise SweepError(f"{path}: cannot read the sweep file: {exc.strerror}") from None
        except UnicodeDecodeError as exc:
            raise SweepError(
                f"{path}: not a sweep file: not UTF-8 text (byte {exc.start} is {exc.object[exc.start]:#04x})"
            ) from None
        return cls.from_toml(text, source=str(path), directory=directory)

    def points(self) -> list[tuple[tuple[str, Any], ...]]:
        """The grid points, in grid order.

        Returns
        -------
        list of tuple of (str, Any) pairs
            Each point as ``(key, value)`` pairs.
        """
        keys = list(self.grid)
        return [tuple(zip(keys, combo, strict=True)) for combo in itertools.product(*self.grid.values())]

    def runs(self) -> list[Run]:
        """Every run of the sweep: grid points times seeds.

        Returns
        -------
        list of Run
            The runs, by grid point then seed.
        """
        runs = []
        for point in self.points():
            for seed in self.seeds:
                data = {**self.base, **dict(point), "seed": seed}
                try:
                    scene = scene_from_dict(data, source=self.source)
                except SceneFileError as exc:
                    where = ", ".join(f"{k}={v!r}" for k, v in point) or "the base scene"
                    raise SweepError(f"{exc} (grid point {where}, seed {seed})") from None
                runs.append(Run(scene, point, self.directory / "runs" / f"{scene_id(scene)}.h5"))
        if not runs:
            raise SweepError(f"{self.source}: the sweep has no runs (empty grid or no seeds)")
        return runs

    def check(self) -> list[Run]:
        """Every run, with its components, recorders and memory checked: nothing has run yet.

        Returns
        -------
        list of Run
            The runs, as :meth:`runs` gives them.

        Raises
        ------
        SweepError
            A run that cannot be built; the message names the grid point and the seed.
        """
        from granular_crack.components import build
        from granular_crack.engine.memory import check_memory
        from granular_crack.recorder import build_recorders
        from granular_crack.registry import PluginError

        runs = self.runs()
        for run in runs:
            try:
                build(run.scene)
                build_recorders((), run.scene)
                check_memory(run.scene)
            except (ValueError, MemoryError, PluginError, ImportError) as exc:
                where = ", ".join(f"{k}={v!r}" for k, v in run.point) or "the base scene"
                raise SweepError(
                    f"{self.source}: {exc} (grid point {where}, seed {run.scene.seed})"
                ) from None
        return runs


def _seeds(table: Any, source: str) -> tuple[int, ...]:
    def is_int(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    if "list" in table:
        extra = set(table) - {"list"}
        values = table["list"]
        if extra or not isinstance(values, list) or not values:
            raise SweepError(f"{source}: seeds.list must be a non-empty list of integers >= 0, alone")
        if not all(is_int(v) and v >= 0 for v in values):
            raise SweepError(f"{source}: seeds.list={values!r} must hold integers >= 0")
        if len(set(values)) != len(values):
            raise SweepError(f"{source}: seeds.list={values!r} repeats a seed")
        return tuple(values)
    extra = set(table) - {"count", "start"}
    if extra:
        raise SweepError(f"{source}: unknown key seeds.{sorted(extra)[0]}: allowed are count, start, list")
    count, start = table.get("count", 1), table.get("start", 0)
    if not is_int(count) or not 1 <= count <= MAX_RUNS:
        raise SweepError(f"{source}: seeds.count={count!r} must be an integer in [1, {MAX_RUNS}]")
    if not is_int(start) or start < 0:
        raise SweepError(f"{source}: seeds.start={start!r} must be an integer >= 0")
    return tuple(range(start, start + count))


# --- running ----------------------------------------------------------------------


def run_one(scene_toml: str, path: str) -> dict[str, Any]:
    """Run one scene (given as scene-file text) into ``path`` unless it is there; its statistics.

    A module-level function of plain arguments, so that a process pool or a
    Dask worker can call it. The run is claimed first (a lock on
    ``runs/.claims/<id>``, released by the system when its holder ends, even
    killed), so that two sweeps writing into one folder never compute a run
    twice: the second waits, then finds the file. A file already there is
    used only if it is a whole run of this very scene; a damaged one, or one
    of another scene copied over this id, is moved aside (``<id>.h5.damaged-<hex>``)
    and the run is done again. A run whose file cannot be written (a full
    disk) is reported in the row's ``error``; nothing half-written is left.

    Parameters
    ----------
    scene_toml : str
        The scene, as scene-file text.
    path : str
        The run's output file.

    Returns
    -------
    dict of str to Any
        The run's row of the summary table.
    """
    from granular_crack.engine import simulate
    from granular_crack.io import remove_stale_temporaries, save
    from granular_crack.recorder import build_recorders
    from granular_crack.scenefile import scene_from_toml

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    with _claim(target):
        remove_stale_temporaries(target)  # ours to remove: this run is claimed
        result, status = existing_run(target, scene_toml)
        row: dict[str, Any] = {"file": str(target), "skipped": result is not None}
        if result is None:
            if target.exists():  # damaged or another scene's: keep it for a look, out of the way
                aside = target.with_name(f"{target.name}.damaged-{secrets.token_hex(4)}")
                os.replace(target, aside)
                row["redone"] = f"{status}; the old file is kept as {aside.name}"
            scene = scene_from_toml(scene_toml)
            recorders = build_recorders((), scene)
            result = simulate(scene)
            try:
                save(result, target, records={name: r.record(result) for name, r in recorders.items()})
            except OSError as exc:
                return {**row, "error": str(exc)}
    return {**run_statistics(result), **row}


def existing_run(target: Path, scene_toml: str) -> tuple[Any, str]:
    """Whether ``target`` is a whole run of the scene ``scene_toml``.

    Parameters
    ----------
    target : Path
        A run file.
    scene_toml : str
        The scene, as scene-file text.

    Returns
    -------
    tuple of (Result or None, str)
        ``(result, "done")`` if it is, else ``(None, why)``.
    """
    from granular_crack.io import load
    from granular_crack.scenefile import scene_to_toml

    if not target.exists():
        return None, "to run"
    try:
        result = load(target)
    except (ValueError, OSError, MemoryError) as exc:
        why = str(exc).removeprefix(f"{target}: ").removeprefix("damaged run file: ")  # said once
        return None, f"damaged run file: {why}"
    if scene_to_toml(result.scene) != scene_toml:
        return None, f"the file holds another scene (id {scene_id(result.scene)}), not this run's"
    return result, "done"


@contextlib.contextmanager
def _claim(target: Path) -> Iterator[None]:
    """Hold the claim on the run ``target``: wait while another process holds it.

    A POSIX record lock (``fcntl.lockf``), which works on NFS and is released
    by the system when its holder ends however it ends, so that a claim is
    never stale. The claim files (empty) stay in ``runs/.claims``: removing
    one while another process waits on it would let a third claim the run too.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no claims, as before
        yield
        return
    claims = target.parent / ".claims"
    claims.mkdir(exist_ok=True)
    fd = os.open(claims / target.stem, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def run_statistics(result: Any) -> dict[str, Any]:
    """Per-run statistics for the summary table (:func:`granular_crack.analysis.run_statistics`).

    Parameters
    ----------
    result : Result
        A finished run.

    Returns
    -------
    dict of str to Any
        The statistics, with the ``backend`` and ``update`` mode that ran.
    """
    from granular_crack.analysis.ensemble import run_statistics as stats

    # Which engine and update mode ran (a fallback to the reference backend shows here).
    return {**stats(result), "backend": result.backend, "update": result.update}


#: A temporary file lives only while a finished run is being written (well
#: under a minute); one older than this was left by a killed process.
STALE_AFTER_S = 600.0


def _clean_stale_temporaries(folder: Path) -> None:
    """Remove temporary files a killed process left behind (never a complete output).

    Only old ones: another sweep sharing the folder may be writing right now.
    """
    import time

    if folder.is_dir():
        for tmp in folder.glob(".*.tmp"):
            with contextlib.suppress(OSError):
                if time.time() - tmp.stat().st_mtime > STALE_AFTER_S:
                    tmp.unlink()


def execute(
    sweep: Sweep,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    timeout: float = 10.0,
    on_done: Callable[[int, int], None] | None = None,
    pooled: bool = True,
) -> list[dict[str, Any]]:
    """Run every run of ``sweep`` not already done; write and return the summary rows.

    Parameters
    ----------
    sweep : Sweep
        The parsed sweep file (:meth:`Sweep.from_toml`).
    workers : int or None, default None
        Processes on this machine (None: its cores); 1 runs in this process.
    scheduler : str or None, default None
        Address of an existing Dask distributed scheduler
        (``tcp://host:8786``); runs go there instead of to local processes.
    timeout : float, default 10.0
        Seconds to wait for the scheduler before giving up.
    on_done : callable or None, default None
        Called with ``(done, total)`` after each run, for progress bars.
    pooled : bool, default True
        Also write ``pooled.csv`` (a bootstrap per grid point: seconds).

    Returns
    -------
    list of dict of str to Any
        The summary rows, one per run (also written to ``summary.csv``).
    """
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise SweepError(f"workers={workers!r} is not allowed: workers must be an integer >= 1")
    # Workers elsewhere (a cluster) would resolve a relative folder against their own
    # working directory: every path sent out is absolute.
    sweep = attrs.evolve(sweep, directory=sweep.directory.resolve())
    runs = sweep.check()
    # Connect first: an unreachable scheduler must leave nothing behind.
    client = _connect(scheduler, timeout) if scheduler is not None else None
    try:
        runs_dir = sweep.directory / "runs"
        try:
            runs_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SweepError(f"{sweep.directory}: cannot create the sweep's folder: {exc.strerror}") from None
        if not os.access(runs_dir, os.W_OK):
            raise SweepError(f"{sweep.directory}: the sweep's folder is not writable")
        _clean_stale_temporaries(runs_dir)
        # "skipped" means done before this sweep started: a run retried after a lost
        # worker, or finished meanwhile by another sweep, is not one this sweep skipped.
        there_before = {str(r.path) for r in runs if r.path.exists()}
        jobs = [(scene_to_toml(r.scene), str(r.path)) for r in runs]
        rows_by_file: dict[str, dict[str, Any]] = {}
        results = _map(jobs, workers=workers, client=client)
        try:
            for row in results:
                found = bool(row["skipped"])
                row["skipped"] = found and row["file"] in there_before
                # Done by another sweep into this folder, or a worker lost after writing it.
                row["done_meanwhile"] = found and not row["skipped"]
                rows_by_file[row["file"]] = row
                if on_done:
                    on_done(len(rows_by_file), len(runs))
        except _LostWorkersError as exc:
            # Run files are written whole (atomically) or not at all: the ones there are done,
            # also those whose results never came back.
            kept = sum(r.path.exists() for r in runs)
            raise SweepError(
                f"{exc}: {kept} of {len(runs)} runs are done and kept in {runs_dir}; "
                "start the sweep again to run the rest"
            ) from None
        finally:
            # A Ctrl-C here (not inside _map) leaves the pool to the interpreter's exit, which
            # waits for every queued run: closing the generator stops it (_map's _stop) now.
            results.close()
    finally:
        if client is not None:
            with contextlib.suppress(Exception):
                client.close(timeout=2)
    rows = []
    failed = []
    for run in runs:
        row = rows_by_file[str(run.path)]
        if "error" in row:
            failed.append(row["error"])
            continue
        rows.append({"id": run.id, "seed": run.scene.seed, **dict(run.point), **_scene_values(run), **row})
    write_summary(rows, sweep.directory / "summary.csv")
    if failed:
        raise SweepError(
            f"{len(failed)} of {len(runs)} runs could not be written ({failed[0]}); the other "
            f"{len(runs) - len(failed)} are kept and in summary.csv: start the sweep again once there is room"
        )
    if pooled:
        write_summary(pool_sweep(sweep), sweep.directory / "pooled.csv")
    return rows


class _LostWorkersError(Exception):
    """The processes running the sweep are gone (a worker killed, the scheduler lost)."""


def pool_sweep(sweep: Sweep, *, n_boot: int = 200) -> list[dict[str, Any]]:
    """Seeds pooled per grid point (:func:`granular_crack.analysis.pool`), from the run files.

    Parameters
    ----------
    sweep : Sweep
        A sweep whose runs are done.
    n_boot : int, optional
        Bootstrap resamples per grid point.

    Returns
    -------
    list of dict of str to Any
        One row per grid point.
    """
    from granular_crack.analysis.ensemble import pool
    from granular_crack.io import load

    by = tuple(sweep.grid) or ("width",)
    return pool((load(r.path) for r in sweep.runs()), by=by, n_boot=n_boot)


def _map(jobs: list[tuple[str, str]], *, workers: int | None, client: Any) -> Generator[dict[str, Any]]:
    if client is not None:
        scenes, paths = zip(*jobs, strict=True)
        # All runs are submitted at once and run concurrently (Dask retries a task
        # whose worker died elsewhere); results are collected as they finish.
        from concurrent.futures import CancelledError

        from distributed import as_completed as dask_as_completed
        from distributed.scheduler import KilledWorker

        futures = client.map(run_one, scenes, paths, pure=False)
        try:
            for future in dask_as_completed(futures, loop=client.loop):
                yield future.result()
        except (OSError, TimeoutError, CancelledError) as exc:
            # CommClosedError is an OSError; a scheduler that dies cancels the runs in
            # flight (FutureCancelledError, "scheduler-connection-lost").
            raise _LostWorkersError(
                f"the connection to the scheduler was lost ({type(exc).__name__})"
            ) from None
        except KilledWorker as exc:  # Dask gave up on a run after it took down workers
            raise _LostWorkersError(
                f"a run took down every Dask worker that tried it ({exc.args[-1]} tries: "
                "killed, or out of memory)"
            ) from None
        return
    workers = workers or os.cpu_count() or 1
    if workers == 1:
        for job in jobs:
            yield run_one(*job)
        return
    from concurrent.futures.process import BrokenProcessPool

    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=get_context("spawn"),
        initializer=_exit_with_parent,
        initargs=(os.getpid(),),
    )
    try:
        futures = [pool.submit(run_one, *job) for job in jobs]
        for future in as_completed(futures):
            yield future.result()
    except BrokenProcessPool:
        _stop(pool)
        raise _LostWorkersError("a worker process died (killed, or out of memory)") from None
    except BaseException:
        # Ctrl-C, or the caller stopped: no queued run starts, and the runs in flight are lost
        # (each writes its file atomically, when done). Before, the pool's exit waited for every
        # queued run: a sweep went on for minutes after Ctrl-C.
        _stop(pool)
        raise
    pool.shutdown(wait=True)


def _stop(pool: ProcessPoolExecutor) -> None:
    """End ``pool`` now: cancel what has not started, and end the workers' runs in flight."""
    # CPython's own table of the pool's processes (the executor has no public way to end them),
    # taken first: shutdown() drops it.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(5)


def _exit_with_parent(parent: int) -> None:
    """In a pool worker: end this process once the sweep that started it is gone.

    A sweep killed with SIGKILL cannot stop its workers; without this they
    (and multiprocessing's resource tracker, which waits for them) would sit
    idle under PID 1. A run in progress is lost, as the parent's would be.
    On Linux the kernel ends the worker at once (``PR_SET_PDEATHSIG``: a
    compiled kernel holding the interpreter cannot delay it); elsewhere a
    thread watches the parent between kernel calls.
    """
    import signal
    import sys

    # A terminal's Ctrl-C reaches the whole process group: the sweep handles it (_stop), and a
    # worker that took it for a failed run went on to the next one.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # 1: PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the above took effect
        os._exit(1)

    def watch() -> None:
        import time

        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="granular-crack-parent-watch", daemon=True).start()


#: The address schemes a sweep can reach a scheduler by (Dask's own comms).
SCHEMES = ("tcp", "tls", "inproc")


def _connect(scheduler: str, timeout: float) -> Any:
    """A Dask client of the scheduler at ``scheduler``, or a SweepError saying why not.

    The connection is made in a helper thread and given up after ``timeout``
    seconds whatever happens: an open port that is not a Dask scheduler (an
    HTTP server, the dashboard's 8787) accepts the connection and then never
    answers the handshake, which Dask's own timeout does not cover.
    """
    try:
        from dask.distributed import Client
    except ImportError:  # pragma: no cover - depends on the install
        raise SweepError(
            "--scheduler needs dask.distributed: pip install 'granular-crack[cluster]'"
        ) from None
    scheme = scheduler.split("://", 1)[0] if "://" in scheduler else "tcp"
    if scheme not in SCHEMES:
        raise SweepError(
            f"scheduler={scheduler!r} is not allowed: the address must start with "
            f"{', '.join(s + '://' for s in SCHEMES)} (or be host:port)"
        )
    _quiet_dask()
    box: dict[str, Any] = {}

    def connect() -> None:
        try:
            box["client"] = Client(scheduler, timeout=timeout, set_as_default=False)
        except BaseException as exc:
            box["error"] = exc

    thread = threading.Thread(target=connect, name="granular-crack-connect", daemon=True)
    thread.start()
    thread.join(timeout + 1.0)
    if "client" in box:
        return box["client"]
    if thread.is_alive():
        raise SweepError(
            f"scheduler={scheduler!r} did not answer as a Dask scheduler within {timeout:g} s "
            "(is the port a scheduler's? the dashboard's 8787 is not)"
        )
    exc = box.get("error")
    raise SweepError(f"scheduler={scheduler!r} cannot be reached within {timeout:g} s: {exc}") from None


def _quiet_dask() -> None:
    """Dask logs a failed connection's retries and its client's cleanup; the SweepError says it once."""
    import logging

    for name in ("distributed", "distributed.client", "distributed.comm", "distributed.core"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def _scene_values(run: Any) -> dict[str, Any]:
    """The run's other scene values (numbers and names), so that a row says what it ran.

    The grid values and seed come first in a row; these are the base scene's (its size, alpha,
    components...), which a summary otherwise leaves to the sweep file.
    """
    import attrs

    skip = {"seed", "backend", *dict(run.point)}  # the backend that ran is the row's own column
    out = {}
    for field in attrs.fields(type(run.scene)):
        value = getattr(run.scene, field.name)
        if field.name not in skip and isinstance(value, int | float | str) and not isinstance(value, bool):
            out[field.name] = value
    return out


def write_summary(rows: Iterable[Mapping[str, Any]], path: Path) -> Path:
    """Write the summary table as CSV, atomically; columns in first-seen order.

    Parameters
    ----------
    rows : iterable of Mapping of str to Any
        The table's rows.
    path : Path
        The CSV file.

    Returns
    -------
    Path
        ``path``.
    """
    from granular_crack.io import atomic_path

    rows = list(rows)
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _cell(row.get(k)) for k in columns})
    return path


def _cell(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return "" if value is None else value


def read_summary(path: str | Path) -> list[dict[str, str]]:
    """Read a summary table back (values as strings).

    Parameters
    ----------
    path : str or Path
        The CSV file.

    Returns
    -------
    list of dict of str to str
        Its rows.
    """
    with Path(path).open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))
