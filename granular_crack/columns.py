"""The per-avalanche columns: one definition for the whole package.

Every run records one row per avalanche. The engine's
:class:`~granular_crack.engine.trace.Trace`, :class:`~granular_crack.Result`,
run files (:mod:`granular_crack.io`), checkpoints
(:mod:`granular_crack.engine.checkpoint`) and the ``avalanches`` recorder all
take their columns (names, order, dtypes) from :data:`AVALANCHE_COLUMNS`;
the tests check that the typed attributes of ``Trace`` and ``Result`` are
exactly these. Avalanches are numbered from 1; row ``t - 1`` is avalanche
``t``. The quantities are those of ``docs/model.md`` ("Driving").
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import attrs
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "AVALANCHE_COLUMNS",
    "DTYPES",
    "NAMES",
    "Column",
    "check_fields",
    "coerce",
    "docstring",
    "empty",
    "of",
]


@attrs.frozen
class Column:
    """One per-avalanche quantity.

    Attributes
    ----------
    name : str
        Attribute of ``Trace`` and ``Result``, dataset in a run file.
    dtype : type
        ``numpy.float64`` or ``numpy.int64``.
    unit : str
        The unit of the values (``w_thr``: the crack threshold's); ``"1"`` for
        a pure number, ``""`` for an index.
    description : str
        What the value of row ``t - 1`` is.
    """

    name: str
    dtype: type[np.float64] | type[np.int64]
    unit: str
    description: str


#: The per-avalanche columns, in the order runs record and files store them.
AVALANCHE_COLUMNS: tuple[Column, ...] = (
    Column("force", np.float64, "w_thr", "piston force per column F(t) = mean_k f_k when avalanche t starts"),
    Column("force_after", np.float64, "w_thr", "piston force per column F after avalanche t"),
    Column("sizes", np.int64, "grains", "grains cracked in avalanche t, s(t)"),
    Column("sweeps", np.int64, "sweeps", "sweeps in avalanche t"),
    Column("cracked_fraction", np.float64, "1", "fraction of grains cracked after avalanche t, nu(t)"),
    Column("trigger", np.int64, "", "number of the grain that started avalanche t"),
)

#: The column names, in order.
NAMES: tuple[str, ...] = tuple(c.name for c in AVALANCHE_COLUMNS)

#: Name -> dtype.
DTYPES: dict[str, type[np.float64] | type[np.int64]] = {c.name: c.dtype for c in AVALANCHE_COLUMNS}


def empty(capacity: int) -> dict[str, NDArray[Any]]:
    """Zeroed columns of length ``capacity``.

    Parameters
    ----------
    capacity : int
        Rows (avalanches) to allocate.

    Returns
    -------
    dict of str to numpy.ndarray
        Name -> ``ndarray(dtype, (capacity,))``.
    """
    return {c.name: np.zeros(capacity, dtype=c.dtype) for c in AVALANCHE_COLUMNS}


def of(obj: object) -> dict[str, NDArray[Any]]:
    """The columns of ``obj``, in order.

    Parameters
    ----------
    obj : object
        A ``Trace`` or a ``Result``.

    Returns
    -------
    dict of str to numpy.ndarray
        Name -> array, shape ``(T,)``.
    """
    return {name: getattr(obj, name) for name in NAMES}


def coerce(columns: Mapping[str, object]) -> dict[str, NDArray[Any]]:
    """``columns`` as arrays of the schema's dtypes.

    Parameters
    ----------
    columns : Mapping of str to object
        Every column of the schema, by name.

    Returns
    -------
    dict of str to numpy.ndarray
        Name -> array, in the schema's order.

    Raises
    ------
    KeyError
        A missing column, naming it.
    """
    return {c.name: np.asarray(columns[c.name], dtype=c.dtype) for c in AVALANCHE_COLUMNS}


def docstring(indent: int = 4) -> str:
    """The columns as numpydoc entries, for an ``Attributes`` section of a docstring.

    Parameters
    ----------
    indent : int, default 4
        Spaces before each ``name : ndarray of dtype, shape (T,)`` line; the
        description (``description [unit].``) is indented four more.

    Returns
    -------
    str
        One entry per column, in order, joined by newlines.
    """
    pad = " " * indent
    return "\n".join(
        f"{pad}{c.name} : ndarray of {np.dtype(c.dtype).name}, shape (T,)\n"
        f"{pad}    {c.description[0].upper()}{c.description[1:]}" + (f" [{c.unit}]." if c.unit else ".")
        for c in AVALANCHE_COLUMNS
    )


def check_fields(cls: type, names: tuple[str, ...]) -> None:
    """Raise ``TypeError`` unless ``names`` (a class's column attributes) are exactly :data:`NAMES`.

    ``Trace`` and ``Result`` declare their columns as typed attributes (for
    readers and type checkers); this keeps them from drifting from the schema.
    ``cls`` is the class, named in the error.

    Parameters
    ----------
    names : tuple of str
        Its column attributes, in order.
    """
    if names != NAMES:
        raise TypeError(f"{cls.__qualname__}: columns {names} differ from the schema's {NAMES}")
