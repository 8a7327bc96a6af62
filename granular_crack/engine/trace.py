"""Stop rules and the per-avalanche record, shared by the backends."""

from __future__ import annotations

import attrs
import numpy as np
from numpy.typing import NDArray

#: Stop reasons, in the order they are checked before each avalanche; the
#: integer codes are what the compiled kernels return.
STOP_REASONS = ("all_cracked", "max_cracked_fraction", "max_avalanches", "no_load")


@attrs.frozen
class Limits:
    """The stop rule of a run. ``None`` means no limit."""

    max_avalanches: int | None = None
    max_cracked_fraction: float | None = None

    def capacity(self, n_grains: int) -> int:
        """Avalanches a run can have: each cracks at least one grain."""
        if self.max_avalanches is None:
            return n_grains
        return min(self.max_avalanches, n_grains)

    def kernel_args(self, n_grains: int) -> tuple[int, float]:
        """``(max_avalanches, max_cracked_fraction)`` with sentinels for no limit."""
        max_av = self.capacity(n_grains) if self.max_avalanches is not None else n_grains + 1
        frac = self.max_cracked_fraction if self.max_cracked_fraction is not None else 2.0
        return max_av, float(frac)

    def reason(self, t: int, n_cracked: int, n_grains: int) -> str:
        """The stop reason before avalanche ``t + 1``, or ``""`` to go on."""
        if n_cracked == n_grains:
            return "all_cracked"
        if self.max_cracked_fraction is not None and n_cracked / n_grains >= self.max_cracked_fraction:
            return "max_cracked_fraction"
        if self.max_avalanches is not None and t >= self.max_avalanches:
            return "max_avalanches"
        return ""


@attrs.define
class Trace:
    """Per-avalanche columns, preallocated to the run's capacity.

    ``force``, ``force_after``, ``cracked_fraction``: ``float64 (T,)``;
    ``sizes``, ``sweeps``, ``trigger``: ``int64 (T,)``.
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
        f = lambda: np.zeros(capacity, dtype=np.float64)  # noqa: E731
        i = lambda: np.zeros(capacity, dtype=np.int64)  # noqa: E731
        return cls(f(), f(), i(), i(), f(), i())

    def record(
        self, t: int, force: float, force_after: float, size: int, sweeps: int, nu: float, trigger: int
    ) -> None:
        """Store avalanche ``t`` (numbered from 1)."""
        j = t - 1
        self.force[j] = force
        self.force_after[j] = force_after
        self.sizes[j] = size
        self.sweeps[j] = sweeps
        self.cracked_fraction[j] = nu
        self.trigger[j] = trigger

    def finish(self, t: int, reason: str) -> Trace:
        """Truncate to the ``t`` avalanches that ran and set the stop reason."""
        return Trace(
            self.force[:t].copy(),
            self.force_after[:t].copy(),
            self.sizes[:t].copy(),
            self.sweeps[:t].copy(),
            self.cracked_fraction[:t].copy(),
            self.trigger[:t].copy(),
            reason,
        )
