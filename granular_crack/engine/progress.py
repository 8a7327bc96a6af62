"""Progress reports of a running simulation, read from the pile without touching the run.

The compiled backend runs many avalanches inside one kernel call, which
cannot call back into Python. Instead a daemon thread *reads* the run's
``sizes`` column and the pile's ``cracked`` flags (which every backend
updates in place) a few times a second and reports what it sees; the kernels release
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
from typing import Any

import attrs
import numpy as np
from numpy.typing import NDArray

__all__ = ["Progress", "ProgressBar", "ProgressCallback"]


@attrs.frozen
class Progress:
    """One progress report.

    Attributes
    ----------
    avalanches : int
        Avalanches done so far (the rows of ``sizes`` filled in).
    cracked_fraction : float
        Fraction ``nu`` of grains cracked so far.
    elapsed : float
        Seconds since the run started.
    max_avalanches : int or None
        The scene's avalanche limit, or None.
    max_cracked_fraction : float or None
        The scene's cracked-fraction limit, or None.
    done : bool
        True for the last report, sent once the run has finished.
    """

    avalanches: int
    cracked_fraction: float
    elapsed: float
    max_avalanches: int | None = None
    max_cracked_fraction: float | None = None
    done: bool = False


ProgressCallback = Callable[[Progress], None]


class ProgressBar:
    """A progress callback that draws a :mod:`tqdm.auto` bar of the avalanches done.

    In Jupyter the bar is a widget (with the ``notebook`` extra's
    ipywidgets; plain text without), elsewhere text on stderr. Pass it, or
    ``progress=True``, to :func:`granular_crack.simulate`::

        result = gc.simulate(scene, progress=gc.ProgressBar())

    The bar counts avalanches out of the scene's ``max_avalanches`` (just a
    count without that limit), shows the cracked fraction ``nu``, and
    closes itself on the run's last report.

    Parameters
    ----------
    **tqdm_options
        Go to :class:`tqdm.auto.tqdm` (``file``, ``ncols``, ``leave``, ...);
        ``unit="aval"`` and ``leave=True`` unless given.
    """

    def __init__(self, **tqdm_options: Any) -> None:
        self._options = {"unit": "aval", "leave": True, **tqdm_options}
        self._bar: Any = None

    def __call__(self, report: Progress) -> None:
        """Draw ``report`` (the bar opens on the first one and closes on the last)."""
        if self._bar is None:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=report.max_avalanches, **self._options)
        self._bar.n = report.avalanches
        self._bar.set_postfix_str(f"nu={report.cracked_fraction:.3f}", refresh=False)
        self._bar.refresh()
        if report.done:
            self.close()

    def close(self) -> None:
        """Close the bar (also done by the run's last report); a closed bar starts anew."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def as_callback(progress: ProgressCallback | bool | None) -> ProgressCallback | None:
    """The progress callback a ``progress`` argument asks for.

    Parameters
    ----------
    progress : callable or bool or None
        ``True``: a new :class:`ProgressBar`; ``False`` or None: none; a callable: itself.

    Returns
    -------
    callable or None
        The callback.
    """
    if progress is True:
        return ProgressBar()
    if progress is False or progress is None:
        return None
    if not callable(progress):
        raise ValueError(
            f"progress={progress!r} is not allowed: progress must be True, False, None or a callable "
            "taking a Progress"
        )
    return progress


@contextmanager
def watch(
    sizes: NDArray[np.int64],
    cracked: NDArray[np.bool_],
    callback: ProgressCallback | bool | None,
    *,
    max_avalanches: int | None = None,
    max_cracked_fraction: float | None = None,
    interval: float = 0.25,
) -> Iterator[Callable[[int, float], None]]:
    """Report progress to ``callback`` every ``interval`` s while the block runs.

    Without a callback it does nothing.

    Parameters
    ----------
    sizes : ndarray of int64, shape (T,)
        The run's per-avalanche size column, preallocated with zeros and filled
        in order as avalanches end (each cracks at least one grain), so its
        nonzero entries count the avalanches done, whether or not the scene
        keeps a crack map.
    cracked : ndarray of bool, shape (N,)
        The run's crack flags.
    callback : callable or bool or None
        As for :func:`as_callback`; ``True`` draws a :class:`ProgressBar`.
    max_avalanches : int or None, optional
        The stop rule, for the report's total.
    max_cracked_fraction : float or None, optional
        The stop rule, for the report's total.
    interval : float, optional
        Seconds between reports.

    Yields
    ------
    callable
        ``finish(avalanches, nu)``, which sends the final report (``done=True``)
        once the run's true totals are known.
    """
    callback = as_callback(callback)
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
            callback(make(np.count_nonzero(sizes), np.count_nonzero(cracked) / n))

    callback(make(np.count_nonzero(sizes), np.count_nonzero(cracked) / n))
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
