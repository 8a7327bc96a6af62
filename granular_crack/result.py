"""The result of a run: per-avalanche columns and the crack map."""

from __future__ import annotations

from typing import TYPE_CHECKING

import attrs
import numpy as np
from numpy.typing import NDArray

from granular_crack import columns
from granular_crack.scene import Scene

if TYPE_CHECKING:
    import pandas as pd
    import xarray as xr

    from granular_crack.engine.trace import Trace

__all__ = ["Result", "Snapshots"]


@attrs.frozen(eq=False)
class Snapshots:
    """Stress fields kept during a run (``Scene.snapshot_every``).

    Attributes
    ----------
    avalanche : ndarray of int64, shape (K,)
        The avalanche after which each was taken.
    stress : ndarray of float64, shape (K, ...)
        The true stress (units of the threshold) of every grain, cracked
        ones included; ``...`` is the lattice shape.
    """

    avalanche: NDArray[np.int64]
    stress: NDArray[np.float64]

    def __repr__(self) -> str:
        after = np.asarray(self.avalanche).tolist()
        shown = ", ".join(map(str, after[:5])) + (", ..." if len(after) > 5 else "")
        return f"Snapshots({len(after)} after avalanches [{shown}], stress {tuple(np.shape(self.stress))})"


@attrs.frozen(eq=False)
class Result:
    """What a run produced. Avalanches are numbered from 1; index ``t-1`` is avalanche ``t``.

    The per-avalanche columns are those of
    :data:`granular_crack.columns.AVALANCHE_COLUMNS`.

    Attributes
    ----------
    scene : Scene
        The scene that was run (its ``seed`` reproduces the run).
    backend : str
        The backend that ran it.
    {columns}
    crack_time : ndarray of int64, lattice shape
        The avalanche that cracked each grain, 0 if intact; e.g. of shape
        ``(H, W)``.
    stop_reason : str
        ``all_cracked``, ``max_cracked_fraction``, ``max_avalanches``, ``no_load``
        or ``precision_limit`` (docs/model.md, "Stopping").
    wall_time : float
        Seconds the run took (set-up and compilation included).
    version : str
        Package version that produced it.
    snapshots : Snapshots or None
        Stress fields kept during the run (``Scene.snapshot_every``), or None.
    update : str
        How the field was kept up to date: ``"square"``, ``"band"``
        or ``"graph"`` (the compiled engine's incremental update modes),
        ``"full"`` (the reference backend), with ``", python at_threshold()/select()"``,
        ``", python crack()"``, ``", python load()"`` where a plain-Python
        component ran at its events; ``""`` for a run file written before it was recorded.
    """

    scene: Scene
    backend: str
    force: NDArray[np.float64]
    force_after: NDArray[np.float64]
    sizes: NDArray[np.int64]
    sweeps: NDArray[np.int64]
    cracked_fraction: NDArray[np.float64]
    trigger: NDArray[np.int64]
    crack_time: NDArray[np.int64]
    stop_reason: str
    wall_time: float
    version: str
    snapshots: Snapshots | None = None
    update: str = ""

    @classmethod
    def from_trace(
        cls,
        scene: Scene,
        backend: str,
        trace: Trace,
        crack_time: NDArray[np.int64],
        wall_time: float,
        snapshots: Snapshots | None = None,
        update: str = "",
    ) -> Result:
        """A result from a backend's finished trace and the pile's crack times.

        Parameters
        ----------
        scene : Scene
            The scene that was run.
        backend : str
            The backend that ran it.
        trace : Trace
            The finished per-avalanche trace (its columns and stop reason).
        crack_time : ndarray of int64, lattice shape
            The avalanche that cracked each grain, 0 if intact.
        wall_time : float
            Seconds the run took.
        snapshots : Snapshots or None, default None
            Stress fields kept during the run.
        update : str, default ""
            How the field was kept up to date (see :class:`Result`).

        Returns
        -------
        Result
            The result, stamped with this package's version.
        """
        from granular_crack._version import __version__

        return cls(
            scene=scene,
            backend=backend,
            **columns.of(trace),
            crack_time=crack_time,
            stop_reason=trace.stop_reason,
            wall_time=wall_time,
            version=__version__,
            snapshots=snapshots,
            update=update,
        )

    def __repr__(self) -> str:
        nu = float(self.cracked_fraction[-1]) if self.n_avalanches else 0.0
        snaps = f", {len(self.snapshots.avalanche)} snapshots" if self.snapshots is not None else ""
        return (
            f"<Result: {self.n_avalanches} avalanches, nu={nu:.4f}, stop_reason={self.stop_reason!r}, "
            f"backend={self.backend!r}, {self.wall_time:.2f} s{snaps}; {self.scene!r}>"
        )

    def _repr_html_(self) -> str:
        """The scene, the headline numbers and the crack map coloured by crack time (notebooks)."""
        from granular_crack import _repr

        nu = float(self.cracked_fraction[-1]) if self.n_avalanches else 0.0
        rows = [
            ("avalanches", self.n_avalanches),
            ("cracked fraction nu", f"{nu:.4f}"),
            ("F(t) first, last", f"{self.force[0]:.4f}, {self.force[-1]:.4f}" if self.n_avalanches else "-"),
            ("largest avalanche", int(self.sizes.max()) if self.n_avalanches else 0),
            ("stop reason", self.stop_reason),
            ("backend", self.backend),
            ("wall time", f"{self.wall_time:.2f} s"),
            ("version", self.version),
        ]
        if self.snapshots is not None:
            rows.append(("snapshots", repr(self.snapshots)))
        image = ""
        crack_time = np.asarray(self.crack_time)
        if crack_time.ndim == 2 and crack_time.size:
            # Grains two pixels wide, odd rows shifted by one: the rotated lattice's geometry.
            img = np.repeat(np.where(crack_time > 0, crack_time, np.nan), 2, axis=1).astype(float)
            img[1::2] = np.roll(img[1::2], 1, axis=1)
            image = "<div>crack map, coloured by crack time (white: intact)</div>" + _repr.png_image(
                img, cmap="viridis", vmin=1, vmax=max(self.n_avalanches, 1)
            )
        return _repr.block("Result", _repr.table(rows) + image, self.scene._repr_html_())

    def to_dataframe(self) -> pd.DataFrame:
        """The per-avalanche columns as a :class:`pandas.DataFrame`.

        Returns
        -------
        DataFrame
            One row per avalanche, indexed by ``t`` (the avalanche number,
            ``1..T``), one column per per-avalanche quantity: ``force``,
            ``force_after``, ``cracked_fraction`` (float64), ``sizes``,
            ``sweeps``, ``trigger`` (int64), as described in :class:`Result`.

        Raises
        ------
        ImportError
            pandas is not installed (the ``data`` extra installs it).
        """
        from granular_crack.data import to_dataframe

        return to_dataframe(self)

    def to_xarray(self) -> xr.Dataset:
        """The run as an :class:`xarray.Dataset`.

        Returns
        -------
        Dataset
            The per-avalanche columns as variables on the dimension ``t``
            (coordinate ``1..T``); ``crack_time`` on ``(row, col)`` (the
            lattice shape; absent when the scene kept no crack map); with
            snapshots, ``stress`` on ``(snapshot, row, col)`` (coordinate
            ``snapshot``: the avalanche after which each was taken). The
            attributes hold the scene (each number or string field, booleans
            as 0 or 1, and ``scene_toml``, the whole scene as a scene file, or
            ``scene_repr`` where it holds component objects)
            and the run's ``backend``, ``update``, ``stop_reason``,
            ``wall_time``, ``version`` and ``n_avalanches``.

        Raises
        ------
        ImportError
            xarray is not installed (the ``data`` extra installs it).
        """
        from granular_crack.data import to_xarray

        return to_xarray(self)

    @property
    def n_avalanches(self) -> int:
        """Number of avalanches ``T``."""
        return int(self.force.shape[0])

    @property
    def seed(self) -> int:
        """The seed of the run."""
        return self.scene.seed

    def stationary_window(self) -> tuple[int, int]:
        """The stationary window (first, last avalanche).

        As detected by :func:`granular_crack.analysis.stationary_window`; the
        last 80 % of the run where it is too short for the detection.

        Returns
        -------
        tuple of (int, int)
            The first and last avalanche of the window (1-based, inclusive).
        """
        from granular_crack.analysis import stationary_window

        t = self.n_avalanches
        try:
            w = stationary_window(self.force, self.cracked_fraction)
        except ValueError:
            return (t // 5 + 1, t)
        return (w.start, w.stop)

    def summary(self, window: tuple[int, int] | None = None) -> dict[str, object]:
        """Headline numbers: avalanches, final ``nu``, mean force over ``window``, stop reason.

        Parameters
        ----------
        window : tuple of (int, int) or None, default None
            An inclusive range of avalanche numbers; None: the detected
            stationary window (:meth:`stationary_window`).

        Returns
        -------
        dict of str to object
            ``avalanches``, ``cracked_fraction`` (final ``nu``), ``mean_force``
            (NaN over an empty window), ``mean_force_window`` (the window used,
            clipped to the run), ``stop_reason`` and ``wall_time``.
        """
        t = self.n_avalanches
        lo, hi = window if window else self.stationary_window()
        part = self.force[max(lo, 1) - 1 : hi]
        return {
            "avalanches": t,
            "cracked_fraction": float(self.cracked_fraction[-1]) if t else 0.0,
            "mean_force": float(part.mean()) if part.size else float("nan"),
            "mean_force_window": (max(lo, 1), min(hi, t)),
            "stop_reason": self.stop_reason,
            "wall_time": self.wall_time,
        }


# The columns' documentation comes from the schema, and the declared attributes must match it.
Result.__doc__ = (Result.__doc__ or "").replace("    {columns}", columns.docstring(indent=4))
columns.check_fields(Result, tuple(f.name for f in attrs.fields(Result) if f.name in columns.NAMES))
