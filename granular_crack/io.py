"""Run files: one HDF5 file per run, self-describing, written atomically.

Layout (format ``granular-crack-run``, version 1; plain datasets and
attributes only, nothing pickled):

- root attributes: ``format``, ``format_version``, ``version`` (package
  version that made the run), ``seed``, ``backend``, ``stop_reason``,
  ``wall_time`` (s), ``n_avalanches``, ``scene_toml`` (the scene as a scene
  file: the run can be repeated from this text alone);
- group ``avalanches``: one dataset per column of
  :data:`granular_crack.columns.AVALANCHE_COLUMNS`, length ``T``: ``force``,
  ``force_after``, ``cracked_fraction`` (float64), ``sizes``, ``sweeps``,
  ``trigger`` (int64), each with attributes ``unit`` and ``description``
  (informative; files without them read the same); avalanche ``t`` is row
  ``t - 1``;
- dataset ``crack_time``: int64, the lattice shape (``(H, W)``), the
  avalanche that cracked each grain, 0 if intact.
- group ``snapshots`` (only with ``Scene.snapshot_every``): ``avalanche``
  (int64, ``(K,)``) and ``stress`` (float64, ``(K, *lattice shape)``);
- group ``records`` (only when recorders were asked for): ``records/<name>``
  per recorder, arrays as datasets, numbers and strings as attributes.

The file is written under a temporary name in the same folder and renamed
onto the final name (``os.replace``) only once complete, so an interrupted
write never leaves a half file under the final name.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import secrets
from collections.abc import Callable, Iterator, Mapping
from glob import escape as glob_escape
from pathlib import Path
from typing import Any

import numpy as np

from granular_crack import columns
from granular_crack._version import __version__
from granular_crack.result import Result, Snapshots
from granular_crack.scene import Scene
from granular_crack.scenefile import SceneFileError, scene_from_toml, scene_to_toml

__all__ = ["COLUMNS", "FORMAT", "FORMAT_VERSION", "atomic_path", "load", "load_records", "save"]

FORMAT = "granular-crack-run"
FORMAT_VERSION = 1

#: The per-avalanche columns: name -> dtype (from :mod:`granular_crack.columns`).
COLUMNS: dict[str, type] = dict(columns.DTYPES)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success rename it onto ``path``.

    The temporary file is flushed to the disk (``fsync``) before the rename
    and the folder after it, so that ``path`` holds either the old file or
    the whole new one even across a power loss. On any error (a full disk
    included) the temporary file is removed and ``path`` is left as it was.

    Parameters
    ----------
    path : str or Path
        The file to write.

    Yields
    ------
    Path
        The temporary file to write to.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(f"{path}: the folder {str(folder)!r} does not exist")
    # A fresh name created with the usual permissions (0666 less the umask),
    # so the renamed file is like any other the user writes (mkstemp: 0600).
    while True:
        tmp = folder / f".{path.name}.{secrets.token_hex(4)}{TMP_SUFFIX}"
        try:
            tmp.touch(exist_ok=False)
            break
        except FileExistsError:  # pragma: no cover - 2**-32
            continue
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync(folder)


#: The suffix of the temporary files :func:`atomic_path` writes (``.NAME.<hex>.tmp``).
TMP_SUFFIX = ".tmp"


def _fsync(path: Path) -> None:
    """Flush ``path`` (a file or a folder) to the disk; a no-op where the system cannot."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. folders on Windows
        return
    try:
        os.fsync(fd)
    except OSError as exc:  # pragma: no cover - file systems without fsync on folders
        if path.is_file():
            raise
        del exc
    finally:
        os.close(fd)


def write_hdf5(path: str | Path, fill: Callable[[Any], None]) -> Path:
    """Write an HDF5 file at ``path`` atomically: ``fill(h5)`` fills the open file.

    The file is built in memory and written with plain writes: HDF5 writing
    straight to a disk that fills up (or past a file-size limit) fails inside
    its C library, which can crash the process and lose what was being saved.
    Here a full disk is an ``OSError`` naming ``path``, nothing is left
    behind, and what was to be saved is still in the caller's hands.

    Parameters
    ----------
    path : str or Path
        The file to write.
    fill : callable
        Called with the open ``h5py.File``.

    Returns
    -------
    Path
        ``path``.
    """
    import h5py

    path = Path(path)
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as h5:
        fill(h5)
    data = buffer.getbuffer()
    try:
        with atomic_path(path) as tmp:
            fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC)
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(fd, view) :]
            finally:
                os.close(fd)
    except OSError as exc:
        if exc.errno is None:  # already says which file and why
            raise
        # One line naming the file (OSError picks the subclass from errno: PermissionError, ...).
        raise OSError(exc.errno, f"cannot write {path}: {exc.strerror}") from None
    return path


def remove_stale_temporaries(path: str | Path) -> list[Path]:
    """Remove the temporary files a killed writer of ``path`` left (``.NAME.<hex>.tmp``).

    Only this name's own temporaries: never a complete file, never another's.

    Parameters
    ----------
    path : str or Path
        The file whose temporaries are removed.

    Returns
    -------
    list of Path
        The files removed.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    removed = []
    if folder.is_dir():
        mine = re.compile(rf"\.{re.escape(path.name)}\.[0-9a-f]{{8}}{re.escape(TMP_SUFFIX)}")
        for tmp in folder.glob(f".{glob_escape(path.name)}.*{TMP_SUFFIX}"):
            if mine.fullmatch(tmp.name):
                with contextlib.suppress(OSError):
                    tmp.unlink()
                    removed.append(tmp)
    return removed


def save(
    result: Result,
    path: str | Path,
    *,
    compression: str | None = "gzip",
    records: Mapping[str, Mapping[str, Any]] | None = None,
) -> Path:
    """Write ``result`` to an HDF5 run file at ``path`` (atomically); return the path.

    Parameters
    ----------
    result : Result
        The run to write; :func:`load` reads it back the same.
    path : str or path-like
        The run file (``*.h5``). It appears only once complete: an error
        leaves no half-written file under that name.
    compression : str or None, default "gzip"
        HDF5 compression filter of the arrays (h5py's ``compression``), or
        None for none.
    records : mapping of str to mapping, or None, default None
        Recorder names to what they recorded (names to arrays or scalars,
        see :mod:`granular_crack.recorder`); each goes into the group
        ``records/<name>``, arrays as datasets, numbers and strings as
        attributes. Read them back with :func:`load_records`.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    TypeError
        A recorded value that is neither a number, a string nor a numeric
        array (the message names the recorder and the key).
    OSError
        The file cannot be written (a full disk, say); the message names
        ``path`` and nothing is left behind.
    """
    path = Path(path)

    def fill(h5: Any) -> None:
        h5.attrs["format"] = FORMAT
        h5.attrs["format_version"] = FORMAT_VERSION
        h5.attrs["version"] = result.version
        h5.attrs["seed"] = result.seed
        h5.attrs["backend"] = result.backend
        h5.attrs["update"] = result.update
        h5.attrs["stop_reason"] = result.stop_reason
        h5.attrs["wall_time"] = float(result.wall_time)
        h5.attrs["n_avalanches"] = result.n_avalanches
        h5.attrs["scene_toml"] = scene_to_toml(result.scene)
        group = h5.create_group("avalanches")
        for column in columns.AVALANCHE_COLUMNS:
            data: np.ndarray = np.asarray(getattr(result, column.name), dtype=column.dtype)
            dataset = group.create_dataset(
                column.name, data=data, compression=compression if data.size else None
            )
            # Self-describing files; readers need neither (format version 1 files lack them).
            dataset.attrs["unit"] = column.unit
            dataset.attrs["description"] = column.description
        h5.create_dataset(
            "crack_time", data=np.asarray(result.crack_time, dtype=np.int64), compression=compression
        )
        if result.snapshots is not None:
            snaps = h5.create_group("snapshots")
            snaps.create_dataset("avalanche", data=np.asarray(result.snapshots.avalanche, dtype=np.int64))
            snaps.create_dataset(
                "stress", data=np.asarray(result.snapshots.stress, dtype=np.float64), compression=compression
            )
        if records:
            _write_records(h5.create_group("records"), records, compression)

    return write_hdf5(path, fill)


def _write_records(group: Any, records: Mapping[str, Mapping[str, Any]], compression: str | None) -> None:
    for name, values in records.items():
        sub = group.create_group(name)
        for key, value in values.items():
            if isinstance(value, str | bool | int | float | np.integer | np.floating | np.bool_):
                sub.attrs[key] = value
            elif value is None:
                sub.attrs[key] = "None"
            else:
                array = np.asarray(value)
                if array.dtype == object:
                    raise TypeError(
                        f"recorder {name!r}: {key}={value!r} cannot be stored in a run file "
                        "(numbers, strings and numeric arrays can)"
                    )
                sub.create_dataset(key, data=array, compression=compression if array.ndim else None)


def load_records(path: str | Path) -> dict[str, dict[str, Any]]:
    """The recorders' outputs kept in a run file (empty if none were recorded).

    Parameters
    ----------
    path : str or path-like
        A run file written by :func:`save` with ``records``.

    Returns
    -------
    dict of str to dict
        Recorder name -> its values by name (arrays, numbers, strings; a
        value recorded as None reads back as the string ``"None"``).

    Raises
    ------
    FileNotFoundError
        No file at ``path``.
    ValueError
        A damaged run file (the message names it).
    """
    path = Path(path)
    with _open(path) as h5:
        if "records" not in h5:
            return {}
        out: dict[str, dict[str, Any]] = {}
        try:
            for name, sub in h5["records"].items():
                values: dict[str, Any] = {
                    k: _text(v) if isinstance(v, bytes | str) else v for k, v in sub.attrs.items()
                }
                values.update({k: sub[k][()] for k in sub})
                out[name] = values
        except _DAMAGE as exc:
            raise ValueError(f"{path}: damaged run file: {exc}") from None
        return out


@contextlib.contextmanager
def _open(path: Path) -> Iterator[Any]:
    """An HDF5 file opened for reading; a missing, truncated or foreign file names ``path``."""
    import h5py

    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such run file")
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(f"{path}: unreadable run file (truncated or damaged?): {exc}") from None
    with h5:
        yield h5


#: What h5py and the conversions raise on a damaged file (a string where a number
#: belongs, a soft-link loop, a group where a dataset belongs, a truncated chunk).
_DAMAGE = (KeyError, OSError, TypeError, ValueError, RuntimeError, AttributeError, IndexError)


class RunFileError(ValueError):
    """A run file that is damaged or contradicts itself: the message names the file and what is wrong."""


def _text(value: object) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, str):
        return value
    raise TypeError(f"expected a string attribute, found {_plain(value)!r}")


def _plain(value: Any) -> Any:
    """A NumPy scalar as the Python number it holds, for messages (``1.9``, not ``np.float64(1.9)``)."""
    return value.item() if isinstance(value, np.generic) else value


def _integer(h5: Any, name: str, low: int, high: int | None = None) -> int:
    """An integer attribute in ``[low, high]``; anything else (1.9, "7", an array) is damage."""
    value = h5.attrs[name]
    if not isinstance(value, int | np.integer) or isinstance(value, bool | np.bool_):
        raise RunFileError(f"{name}={_plain(value)!r} is not an integer")
    if value < low or (high is not None and value > high):
        raise RunFileError(f"{name}={int(value)} is outside [{low}, {'...' if high is None else high}]")
    return int(value)


def _dataset(h5: Any, name: str, shape: tuple[int, ...], kind: str) -> np.ndarray:
    """The dataset ``name``, checked for ``shape`` and a numeric ``kind`` ("f", "i") before it is read."""
    import h5py

    ds = h5[name]
    if not isinstance(ds, h5py.Dataset):
        raise RunFileError(f"{name} is not a dataset")
    if ds.shape != shape:
        raise RunFileError(f"{name} has the shape {ds.shape}, expected {shape}")
    if ds.dtype.kind not in ({"f", "i", "u"} if kind == "f" else {"i", "u"}):
        raise RunFileError(
            f"{name} has the type {ds.dtype}, expected {'numbers' if kind == 'f' else 'integers'}"
        )
    return np.asarray(ds[()])


def lattice_shape(scene: Scene) -> tuple[int, ...] | None:
    """The shape of ``scene``'s lattice where the scene alone gives it.

    Parameters
    ----------
    scene : Scene
        The scene.

    Returns
    -------
    tuple of int or None
        ``(height, width)`` for a lattice built from the scene's width and height, else None.
    """
    from granular_crack.registry import get_registry

    try:
        cls = get_registry().get("lattice", scene.lattice)
    except ValueError:  # a lattice of a plugin not installed here
        return None
    taken = tuple(getattr(cls, "scene_parameters", ()))
    return (scene.height, scene.width) if {"width", "height"} <= set(taken) else None


def load(path: str | Path) -> Result:
    """Read a run file written by :func:`save` back into the same :class:`Result`.

    Nothing in the file is trusted: a missing, truncated, damaged or
    inconsistent file (a crack map whose shape is not the stored scene's
    lattice, negative crack times, non-finite forces, an unknown stop
    reason, ...), or one of a newer format, is a ``ValueError`` that names
    the file and what is wrong. Shapes are checked before anything is read,
    so a small file that claims a huge map is refused without allocating it.

    Parameters
    ----------
    path : str or path-like
        The run file.

    Returns
    -------
    Result
        The run, its scene included.

    Raises
    ------
    FileNotFoundError
        No file at ``path``.
    ValueError
        A file that is not a readable, consistent run file of a known
        format (:class:`RunFileError` for a damaged one).
    """
    path = Path(path)
    with _open(path) as h5:
        try:
            return _read(h5, path)
        except RunFileError as exc:
            raise RunFileError(f"{path}: damaged run file: {exc}") from None
        except SceneFileError:
            raise
        except MemoryError as exc:
            raise MemoryError(f"{path}: {exc}") from None
        except _DAMAGE as exc:
            raise RunFileError(f"{path}: damaged run file: {exc!r}") from None


def _read(h5: Any, path: Path) -> Result:
    from granular_crack.engine.memory import check_memory
    from granular_crack.engine.trace import STOP_REASONS
    from granular_crack.scene import BACKENDS

    fmt = h5.attrs.get("format", "")
    if not isinstance(fmt, str | bytes) or _text(fmt) != FORMAT:
        raise ValueError(f"{path}: not a granular-crack run file (format={fmt!r}, expected {FORMAT!r})")
    version = h5.attrs.get("format_version")
    if isinstance(version, int | np.integer) and not isinstance(version, bool) and version > FORMAT_VERSION:
        made_by = h5.attrs.get("version", "?")
        raise ValueError(
            f"{path}: run-file format_version={int(version)} is newer than this package reads "
            f"(<= {FORMAT_VERSION}); it was written by granular-crack "
            f"{_text(made_by) if isinstance(made_by, str | bytes) else '?'}, this is {__version__}: "
            "upgrade granular-crack"
        )
    _integer(h5, "format_version", 1, FORMAT_VERSION)
    scene = scene_from_toml(_text(h5.attrs["scene_toml"]), source=f"{path}:scene_toml")
    seed = _integer(h5, "seed", 0)
    if seed != scene.seed:
        raise RunFileError(f"seed={seed} but the stored scene has seed={scene.seed}")
    backend = _text(h5.attrs["backend"])
    update = _text(h5.attrs.get("update", ""))
    if backend not in BACKENDS:
        raise RunFileError(f"backend={backend!r} is not one of {', '.join(BACKENDS)}")
    stop_reason = _text(h5.attrs["stop_reason"])
    if stop_reason not in STOP_REASONS:
        raise RunFileError(f"stop_reason={stop_reason!r} is not one of {', '.join(STOP_REASONS)}")
    wall_time = float(h5.attrs["wall_time"])
    if not (math.isfinite(wall_time) and wall_time >= 0):
        raise RunFileError(f"wall_time={wall_time!r} is not a finite number >= 0")
    made_by = _text(h5.attrs["version"])
    # Each avalanche cracks at least one grain, and at most max_avalanches happen.
    n = _integer(h5, "n_avalanches", 0, scene.max_avalanches)
    table: dict[str, np.ndarray] = {
        name: np.asarray(_dataset(h5, f"avalanches/{name}", (n,), np.dtype(dtype).kind), dtype=dtype)
        for name, dtype in COLUMNS.items()
    }
    shape = lattice_shape(scene)
    # The package's rule and loading crack each grain once and count it in its avalanche's
    # size (check_counts). A component of a user's may heal grains (the count falls) or crack
    # some its avalanches do not count: such a run is checked against the ranges only.
    once = cracks_once(scene)
    if shape is not None:
        # cracked_fraction is a number of grains over the stored scene's, at most all: a cheap
        # check of the columns against the scene before the (possibly large) map is read.
        n_grains = math.prod(shape)
        nu = table["cracked_fraction"]
        whole = np.abs(nu * n_grains - np.round(nu * n_grains)) <= 1e-6  # a number of grains
        if not (whole.all() and (nu <= 1).all()):
            raise RunFileError(
                f"avalanches/cracked_fraction is not a count over the {n_grains} grains of the stored scene"
            )
        if once:
            check_counts(table, n_grains)
    check_memory(scene)  # the map is as large as the scene's lattice: refuse one that cannot fit
    ds = h5["crack_time"]
    if not scene.crack_map:
        expected: tuple[int, ...] | None = (0,)
    elif shape is not None:
        expected = shape
    else:  # a lattice whose size the scene does not give: any 1-D or 2-D map
        expected = ds.shape if len(ds.shape) in (1, 2) else (-1,)
    crack_time = np.asarray(_dataset(h5, "crack_time", expected or (), "i"), dtype=np.int64)
    check_columns(table, n, crack_time, scene, once)
    if scene.crack_map and once:
        check_counts(table, crack_time.size, crack_time)
    snapshots = None
    if "snapshots" in h5:
        k = h5["snapshots/avalanche"].shape
        taken = np.asarray(
            _dataset(h5, "snapshots/avalanche", k if len(k) == 1 else (-1,), "i"), dtype=np.int64
        )
        stress_shape = (
            len(taken),
            *(crack_time.shape if scene.crack_map else h5["snapshots/stress"].shape[1:]),
        )
        stress = np.asarray(_dataset(h5, "snapshots/stress", stress_shape, "f"), dtype=np.float64)
        if taken.size and (taken.min() < 1 or taken.max() > n or np.any(np.diff(taken) <= 0)):
            raise RunFileError(f"snapshots/avalanche={taken.tolist()} must increase within [1, {n}]")
        if not np.isfinite(stress).all():
            raise RunFileError("snapshots/stress holds values that are not finite")
        snapshots = Snapshots(avalanche=taken, stress=stress)
    return Result(
        scene=scene,
        backend=backend,
        update=update,
        stop_reason=stop_reason,
        wall_time=wall_time,
        version=made_by,
        crack_time=crack_time,
        snapshots=snapshots,
        **table,
    )


def check_counts(
    table: Mapping[str, np.ndarray], n_grains: int, crack_time: np.ndarray | None = None
) -> None:
    """Check the counts of a run of the package's rule and loading (:func:`cracks_once`).

    Its cracked fraction is the running total of its avalanche sizes, and its crack map (where
    given) dates each avalanche's grains with its number.

    Parameters
    ----------
    table : mapping of str to ndarray
        The avalanche columns (``sizes``, ``cracked_fraction``), one row per avalanche.
    n_grains : int
        The grains of the pile.
    crack_time : ndarray of int64 or None, optional
        The crack map, its values checked to lie in ``[0, avalanches]`` (:func:`check_columns`).

    Raises
    ------
    RunFileError
        A count that does not add up.
    """
    sizes = table["sizes"]
    if not np.array_equal(np.round(table["cracked_fraction"] * n_grains), np.cumsum(sizes)):
        raise RunFileError(
            "avalanches/cracked_fraction is not the running total of avalanches/sizes over the "
            f"{n_grains} grains of the stored scene"
        )
    if crack_time is not None and crack_time.size:
        dated = np.bincount(crack_time.ravel(), minlength=sizes.size + 1)[1 : sizes.size + 1]
        if not np.array_equal(dated, sizes):
            raise RunFileError("the crack map does not match the avalanche sizes")


def cracks_once(scene: Scene) -> bool:
    """Whether the scene's crack rule and loading are the package's own, which never heal a grain.

    Parameters
    ----------
    scene : Scene
        The run's scene.

    Returns
    -------
    bool
        True where both are named and built in: their counts add up (:func:`check_counts`). A
        user's component may heal grains or crack uncounted ones.
    """
    from granular_crack import builtins

    rules = {cls.name for cls in builtins.register_crack_rules()}
    protocols = {cls.name for cls in builtins.register_loading_protocols()}
    named = isinstance(scene.crack, str) and isinstance(scene.loading, str)  # not objects
    return named and scene.crack in rules and scene.loading in protocols


def check_columns(
    table: Mapping[str, np.ndarray], n: int, crack_time: np.ndarray, scene: Scene, once: bool
) -> None:
    """Check the ranges every run obeys (docs/model.md): damage, not physics, where they fail.

    Parameters
    ----------
    table : mapping of str to ndarray
        The avalanche columns (``granular_crack.columns.NAMES``), ``n`` rows each.
    n : int
        The number of avalanches.
    crack_time : ndarray of int64
        The crack map (empty where the scene keeps none).
    scene : Scene
        The run's scene.
    once : bool
        The grains crack once (:func:`cracks_once`): the cracked fraction does not fall, and
        the crack map holds avalanche numbers (a user's ``crack()`` may write it otherwise).

    Raises
    ------
    RunFileError
        A column or the map out of its range.
    """
    for name in ("force", "force_after"):
        col = table[name]
        if not (np.isfinite(col).all() and (col >= 0).all()):
            raise RunFileError(f"avalanches/{name} holds values that are not finite and >= 0")
    nu = table["cracked_fraction"]
    if not ((nu >= 0).all() and (nu <= 1).all() and (not once or (np.diff(nu) >= 0).all())):
        kind = "a non-decreasing fraction" if once else "a fraction"
        raise RunFileError(f"avalanches/cracked_fraction is not {kind} in [0, 1]")
    if (table["sizes"] < 1).any() or (table["sweeps"] < 1).any():
        raise RunFileError("avalanches/sizes and avalanches/sweeps must be >= 1")
    trigger = table["trigger"]
    if (trigger < 0).any() or (scene.crack_map and n and trigger.max() >= crack_time.size):
        raise RunFileError(f"avalanches/trigger holds grains outside [0, {crack_time.size})")
    # The package's rule dates each crack; a user's crack() may write the map itself (any value).
    if once and crack_time.size and (crack_time.min() < 0 or crack_time.max() > n):
        raise RunFileError(f"crack_time holds avalanches outside [0, {n}]")
