"""Runs as pandas and xarray objects: one run as a table or a Dataset, a sweep as one tidy table.

pandas and xarray are optional: install them with the ``data`` extra
(``pip install "granular-crack[data]"``). Nothing here imports them before a
function that needs them is called, so the rest of the package works without.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np

from granular_crack import columns

if TYPE_CHECKING:
    import pandas as pd
    import xarray as xr

    from granular_crack.result import Result

__all__ = ["load_ensemble", "to_dataframe", "to_xarray"]

#: Scene fields every row of :func:`load_ensemble` carries; any other field that
#: differs between the runs is added after them.
ENSEMBLE_KEYS = ("width", "height", "alpha", "beta", "seed")


def require(module: str, what: str) -> Any:
    """Import ``module``, or fail naming the extra that installs it.

    Parameters
    ----------
    module : str
        ``"pandas"`` or ``"xarray"``.
    what : str
        What needs it, for the message.

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    ImportError
        ``module`` is not installed.
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"{what} needs {module}, which is not installed: install the data extra, "
            f'pip install "granular-crack[data]" (or pip install {module})'
        ) from None


def avalanche_columns() -> dict[str, Any]:
    """The per-avalanche columns of a run, in order (:mod:`granular_crack.columns`).

    Returns
    -------
    dict of str to Any
        Name -> dtype.
    """
    return dict(columns.DTYPES)


def to_dataframe(result: Result) -> pd.DataFrame:
    """The per-avalanche table of a run: index ``t`` (avalanche number, ``1..T``), one column each.

    See :meth:`granular_crack.Result.to_dataframe`.

    Parameters
    ----------
    result : Result
        The run.

    Returns
    -------
    pandas.DataFrame
        One row per avalanche, one column per per-avalanche quantity.
    """
    pd = require("pandas", "Result.to_dataframe()")
    index = pd.RangeIndex(1, result.n_avalanches + 1, name="t")
    return pd.DataFrame(
        {name: np.asarray(getattr(result, name), dtype=dtype) for name, dtype in avalanche_columns().items()},
        index=index,
    )


def scene_attrs(result: Result) -> dict[str, Any]:
    """A run's scene and provenance as netCDF-safe attributes (str, int, float; no None, no bool).

    Every scene field that is a number or a string under its own name; a
    field that is None is left out; booleans become 0 or 1; component
    parameters and recorders are in ``scene_toml``, which rebuilds the scene
    exactly (:func:`granular_crack.scenefile.scene_from_toml`). A scene
    given component objects, which no scene file can name, has
    ``scene_repr`` (the scene's ``repr``, to read) instead.

    Parameters
    ----------
    result : Result
        A run.

    Returns
    -------
    dict of str to Any
        Attribute name -> str, int or float.
    """
    from granular_crack.scenefile import COMPONENT_FIELDS, scene_to_toml

    out: dict[str, Any] = {}
    for field in attrs.fields(type(result.scene)):
        value = getattr(result.scene, field.name)
        if isinstance(value, bool):
            out[field.name] = int(value)
        elif isinstance(value, int | float | str):
            out[field.name] = value
    out.update(
        backend=result.backend,  # what ran (the scene's request is in scene_toml)
        update=result.update,  # the field update and plain-Python paths that ran
        stop_reason=result.stop_reason,
        wall_time=float(result.wall_time),
        version=result.version,
        n_avalanches=result.n_avalanches,
    )
    objects = (getattr(result.scene, name) for name in COMPONENT_FIELDS)
    if any(value is not None and not isinstance(value, str) for value in objects):
        out["scene_repr"] = repr(result.scene)  # component objects, which no scene file can name
    else:
        out["scene_toml"] = scene_to_toml(result.scene)
    return out


def _grid_dims(shape: tuple[int, ...]) -> tuple[str, ...]:
    """Dimension names of a lattice-shaped array: ``(row, col)`` for the grid lattices."""
    if len(shape) == 2:
        return ("row", "col")
    if len(shape) == 1:
        return ("grain",)
    return tuple(f"axis_{i}" for i in range(len(shape)))


def to_xarray(result: Result) -> xr.Dataset:
    """A run as an :class:`xarray.Dataset`.

    See :meth:`granular_crack.Result.to_xarray`.

    Parameters
    ----------
    result : Result
        The run.

    Returns
    -------
    xarray.Dataset
        The per-avalanche variables on ``t``, the crack map on ``(row, col)``
        and the scene as attributes.
    """
    xr = require("xarray", "Result.to_xarray()")
    t = np.arange(1, result.n_avalanches + 1, dtype=np.int64)
    data: dict[str, Any] = {
        c.name: xr.Variable(
            ("t",),
            np.asarray(getattr(result, c.name), dtype=c.dtype),
            attrs={"units": c.unit or "1", "long_name": c.description},
        )
        for c in columns.AVALANCHE_COLUMNS
    }
    coords: dict[str, Any] = {"t": xr.Variable(("t",), t, attrs={"long_name": "avalanche number"})}
    crack_time = np.asarray(result.crack_time)
    dims = _grid_dims(crack_time.shape)
    if crack_time.size:
        data["crack_time"] = xr.Variable(
            dims, crack_time, attrs={"long_name": "avalanche that cracked the grain (0: intact)"}
        )
        coords.update({d: np.arange(n) for d, n in zip(dims, crack_time.shape, strict=True)})
    if result.snapshots is not None:
        stress = np.asarray(result.snapshots.stress)
        snap_dims = _grid_dims(stress.shape[1:])
        data["stress"] = xr.Variable(
            ("snapshot", *snap_dims), stress, attrs={"units": "threshold", "long_name": "stress"}
        )
        coords["snapshot"] = xr.Variable(
            ("snapshot",),
            np.asarray(result.snapshots.avalanche),
            attrs={"long_name": "taken after avalanche"},
        )
        coords.update({d: np.arange(n) for d, n in zip(snap_dims, stress.shape[1:], strict=True)})
    return xr.Dataset(data, coords=coords, attrs=scene_attrs(result))


def _run_files(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise FileNotFoundError(f"load_ensemble: {str(folder)!r} is not a folder")
    # A sweep's output folder keeps its runs in runs/; a plain folder of run files works too.
    where = folder / "runs" if (folder / "runs").is_dir() else folder
    files = sorted(p for p in where.glob("*.h5") if not p.name.startswith("."))
    if not files:
        raise FileNotFoundError(
            f"load_ensemble: no run files (*.h5) in {str(where)!r}: give a sweep's output folder "
            "(the one holding runs/) or a folder of run files"
        )
    return files


def load_ensemble(folder: str | Path) -> pd.DataFrame:
    """A sweep's runs as one tidy table: one row per avalanche of every run.

    Parameters
    ----------
    folder : str or path-like
        A sweep's output folder (the one holding ``runs/``, see
        :mod:`granular_crack.sweep`), or any folder of run files (``*.h5``).

    Returns
    -------
    DataFrame
        A :class:`pandas.DataFrame` with a default integer index and the
        columns ``run`` (the run file's name without ``.h5``), the scene
        fields ``width``, ``height``, ``alpha``, ``beta``, ``seed`` and any
        other scene field whose value differs between the runs, then ``t``
        (the avalanche number, ``1..T``) and the per-avalanche columns of
        :meth:`Result.to_dataframe`. Rows are ordered by the scene fields,
        then ``t``. For example
        ``df.groupby(["beta", "seed"]).force.mean()``.

    Raises
    ------
    FileNotFoundError
        ``folder`` is not a folder or holds no run files.
    ValueError
        A file is not a readable run file (the message names it).
    """
    pd = require("pandas", "load_ensemble()")
    from granular_crack.io import load

    results = {path.stem: load(path) for path in _run_files(Path(folder))}
    names = [f.name for f in attrs.fields(next(iter(results.values())).scene.__class__)]
    values = {name: {repr(getattr(r.scene, name)) for r in results.values()} for name in names}
    extra = [n for n in names if n not in ENSEMBLE_KEYS and len(values[n]) > 1]
    keys = [*ENSEMBLE_KEYS, *extra]
    frames = []
    for run, result in results.items():
        table = to_dataframe(result).reset_index()
        for key in reversed(keys):
            value = getattr(result.scene, key)
            # Component parameters (mappings) and recorder lists are kept as text: hashable, sortable.
            table.insert(
                0, key, value if value is None or isinstance(value, int | float | str) else repr(value)
            )
        table.insert(0, "run", run)
        frames.append(table)
    out = pd.concat(frames, ignore_index=True)
    return out.sort_values([*keys, "run", "t"], kind="stable", na_position="first").reset_index(drop=True)
