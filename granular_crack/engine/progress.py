"""Progress reports of a running simulation, read from the pile without touching the run.

The compiled backend runs many avalanches inside one kernel call, which
cannot call back into Python. Instead a daemon thread *reads* the pile's
``crack_time`` and ``cracked`` arrays (which every backend updates in
place) a few times a second and reports what it sees; the kernels release
the GIL (``nogil=True``), so the thread gets to run while they work. The
thread only reads, so a run gives the same result with or without a
progress callback; a reading taken mid-sweep may be a few grains stale,
which a progress bar does not mind. A backend that holds the GIL would
only report at the start and the end.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import attrs
import numpy as np
from numpy.typing import NDArray


@attrs.frozen
class Progress:
    """One progress report.

    Attributes:
        avalanches: avalanches done so far (the largest crack time seen).
        cracked_fraction: fraction ``nu`` of grains cracked so far.
        elapsed: seconds since the run started.
        max_avalanches: the scene's avalanche limit, or None.
        max_cracked_fraction: the scene's cracked-fraction limit, or None.
        done: True for the last report, sent once the run has finished.
    """

    avalanches: int
    cracked_fraction: float
    elapsed: float
    max_avalanches: int | None = None
    max_cracked_fraction: float | None = None
    done: bool = False


ProgressCallback = Callable[[Progress], None]


@contextmanager
def watch(
    crack_time: NDArray[np.int64],
    cracked: NDArray[np.bool_],
    callback: ProgressCallback | None,
    *,
    max_avalanches: int | None = None,
    max_cracked_fraction: float | None = None,
    interval: float = 0.25,
) -> Iterator[Callable[[int, float], None]]:
    """Report progress to ``callback`` every ``interval`` s while the block runs.

    Yields ``finish(avalanches, nu)``, which sends the final report (``done=True``)
    once the run's true totals are known. Without a callback it does nothing.
    """
    start = time.perf_counter()
    n = max(int(cracked.size), 1)
    make = lambda t, nu, done=False: Progress(  # noqa: E731
        avalanches=int(t),
        cracked_fraction=float(nu),
        elapsed=time.perf_counter() - start,
        max_avalanches=max_avalanches,
        max_cracked_fraction=max_cracked_fraction,
        done=done,
    )
    if callback is None:
        yield lambda t, nu: None
        return
    stop = threading.Event()

    def poll() -> None:
        while not stop.wait(interval):
            callback(make(crack_time.max(initial=0), np.count_nonzero(cracked) / n))

    callback(make(0, np.count_nonzero(cracked) / n))
    thread = threading.Thread(target=poll, name="granular-crack-progress", daemon=True)
    thread.start()
    finished: list[tuple[int, float]] = []
    try:
        yield lambda t, nu: finished.append((t, nu))
    finally:
        stop.set()
        thread.join()
    if finished:
        callback(make(*finished[-1], done=True))
