"""Stop rules and the per-avalanche record, shared by the backends."""

from __future__ import annotations

import attrs
import numpy as np
from numpy.typing import NDArray

from granular_crack import columns

#: Stop reasons, in the order they are checked before each avalanche; the
#: integer codes are what the compiled kernels return. ``precision_limit`` is a
#: ``no_load`` that the crack rule puts down to float64's range
#: (``CrackRule.load_lost``); the engine names it after the kernels return.
STOP_REASONS = ("all_cracked", "max_cracked_fraction", "max_avalanches", "no_load", "precision_limit")


@attrs.frozen
class Limits:
    """The stop rule of a run. ``None`` means no limit.

    Attributes
    ----------
    max_avalanches : int or None
        Stop after this many avalanches.
    max_cracked_fraction : float or None
        Stop once this fraction of the grains is cracked.
    """

    max_avalanches: int | None = None
    max_cracked_fraction: float | None = None

    def capacity(self, n_grains: int) -> int:
        """Avalanches a run's trace is allocated for: each cracks at least one grain.

        A rule that heals grains (marks them intact again) can have more:
        the trace then grows (:meth:`Trace.grow`).

        Parameters
        ----------
        n_grains : int
            Grains of the lattice.

        Returns
        -------
        int
            ``n_grains``, or ``max_avalanches`` if smaller.
        """
        if self.max_avalanches is None:
            return n_grains
        return min(self.max_avalanches, n_grains)

    def kernel_args(self, n_grains: int) -> tuple[int, float]:
        """The limits as the kernels take them, with sentinels for no limit.

        Parameters
        ----------
        n_grains : int
            Grains of the lattice.

        Returns
        -------
        tuple of (int, float)
            ``(max_avalanches, max_cracked_fraction)``; ``2**62`` and 2.0 for none.
        """
        # Not capped at n_grains: a healing rule can run more avalanches than there are grains.
        # 2**62 at most: the kernels take an int64 (a larger limit is none, in practice).
        max_av = min(self.max_avalanches, 2**62) if self.max_avalanches is not None else 2**62
        frac = self.max_cracked_fraction if self.max_cracked_fraction is not None else 2.0
        return max_av, float(frac)

    def reason(self, t: int, n_cracked: int, n_grains: int) -> str:
        """The stop reason before avalanche ``t + 1``, or ``""`` to go on.

        Parameters
        ----------
        t : int
            Avalanches done.
        n_cracked : int
            Grains cracked.
        n_grains : int
            Grains of the lattice.

        Returns
        -------
        str
            The reason, or ``""``.
        """
        if n_cracked == n_grains:
            return "all_cracked"
        if self.max_cracked_fraction is not None and n_cracked / n_grains >= self.max_cracked_fraction:
            return "max_cracked_fraction"
        if self.max_avalanches is not None and t >= self.max_avalanches:
            return "max_avalanches"
        return ""


@attrs.define
class Trace:
    """Per-avalanche columns, preallocated to the run's capacity; each ``ndarray(dtype, (T,))``.

    The columns are :data:`granular_crack.columns.AVALANCHE_COLUMNS`, declared
    here for the kernels and type checkers; ``check_fields`` keeps them equal to
    the schema.

    Attributes
    ----------
    force : ndarray of float64, shape (T,)
        Piston force per column when avalanche ``t`` starts (units of the threshold).
    force_after : ndarray of float64, shape (T,)
        Piston force per column after it.
    sizes : ndarray of int64, shape (T,)
        Grains cracked in it.
    sweeps : ndarray of int64, shape (T,)
        Sweeps in it.
    cracked_fraction : ndarray of float64, shape (T,)
        Fraction of grains cracked after it, ``nu``.
    trigger : ndarray of int64, shape (T,)
        The grain that started it.
    stop_reason : str
        Why the run stopped (``""`` while it runs).
    """

    force: NDArray[np.float64]
    force_after: NDArray[np.float64]
    sizes: NDArray[np.int64]
    sweeps: NDArray[np.int64]
    cracked_fraction: NDArray[np.float64]
    trigger: NDArray[np.int64]
    stop_reason: str = ""

    @classmethod
    def empty(cls, capacity: int) -> Trace:
        """A trace of zeroed columns for ``capacity`` avalanches.

        Parameters
        ----------
        capacity : int
            Rows to allocate.

        Returns
        -------
        Trace
            The empty trace.
        """
        return cls(**columns.empty(capacity))  # type: ignore[arg-type]

    def grow(self, at_least: int) -> None:
        """Reallocate every column for ``at_least`` avalanches or more, in place, keeping what it holds.

        The capacity at least doubles (16 rows at the least), so that a run that
        outgrows it, one avalanche at a time, reallocates O(log T) times.

        Parameters
        ----------
        at_least : int
            Rows needed.
        """
        bigger = columns.empty(max(at_least, 2 * self.force.shape[0], 16))
        for name, column in columns.of(self).items():
            bigger[name][: column.shape[0]] = column
            setattr(self, name, bigger[name])

    def record(self, t: int, **values: float) -> None:
        """Store avalanche ``t`` (numbered from 1).

        Parameters
        ----------
        t : int
            The avalanche.
        **values : float
            One value per column, by name.
        """
        if values.keys() != set(columns.NAMES):
            raise TypeError(f"Trace.record needs exactly the columns {columns.NAMES}, got {tuple(values)}")
        if t > self.force.shape[0]:  # more avalanches than grains: a rule that heals grains
            self.grow(t)
        for name, value in values.items():
            getattr(self, name)[t - 1] = value

    def finish(self, t: int, reason: str) -> Trace:
        """Truncate to the ``t`` avalanches that ran and set the stop reason.

        Parameters
        ----------
        t : int
            Avalanches that ran.
        reason : str
            The stop reason.

        Returns
        -------
        Trace
            The truncated trace.
        """
        kept = {name: column[:t].copy() for name, column in columns.of(self).items()}
        return Trace(**kept, stop_reason=reason)


columns.check_fields(Trace, tuple(f.name for f in attrs.fields(Trace) if f.name != "stop_reason"))
