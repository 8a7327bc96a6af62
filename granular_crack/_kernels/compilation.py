"""Compiling and loading the kernels, told apart from running them.

numba compiles a kernel on its first call with new argument types, or loads
it from its on-disk cache (``NUMBA_CACHE_DIR``, by default ``__pycache__``
next to the sources) when the cache holds it for these sources. Both happen
with numba's compiler lock held, and a compilation (not a cache load) is
announced by numba's ``"numba:compile"`` event
(:mod:`numba.core.event`). :func:`kernel_time` listens to both, so a caller
can report compilation separately from the run and say, before the wait,
that it is compiling.
"""

from __future__ import annotations

import contextlib
import time
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import attrs
from numba.core import event
from numba.core.dispatcher import Dispatcher


@attrs.define
class KernelTime:
    """What :func:`kernel_time` measured.

    Attributes
    ----------
    seconds : float
        Wall seconds spent compiling kernels or loading them from the cache.
    compiled : list of str
        Names of the functions numba compiled (not loaded from its cache).
    """

    seconds: float = 0.0
    compiled: list[str] = attrs.field(factory=list)


class _Listener(event.Listener):
    """Sums the outermost spans of one event kind (the compiler lock is re-entrant)."""

    def __init__(self, on_start: Callable[[event.Event], None] | None = None) -> None:
        self.depth = 0
        self.since = 0.0
        self.seconds = 0.0
        self.on_start_hook = on_start

    def on_start(self, ev: event.Event) -> None:
        if self.on_start_hook is not None:
            self.on_start_hook(ev)
        if self.depth == 0:
            self.since = time.perf_counter()
        self.depth += 1

    def on_end(self, ev: event.Event) -> None:
        self.depth -= 1
        if self.depth == 0:
            self.seconds += time.perf_counter() - self.since


@contextlib.contextmanager
def kernel_time(on_first_compile: Callable[[], None] | None = None) -> Iterator[KernelTime]:
    """Measure the kernels' compilation and cache loads inside the ``with`` block.

    Parameters
    ----------
    on_first_compile : callable or None, default None
        Called once, when numba starts compiling a function
        that its cache did not hold (an empty or stale cache), before the
        compilation: the moment to tell a user why the run pauses.

    Yields
    ------
    KernelTime
        Filled in when the block ends. numba's events are process-wide:
        anything compiled in another thread meanwhile counts too.
    """
    out = KernelTime()

    def compiling(ev: event.Event) -> None:
        dispatcher = (ev.data or {}).get("dispatcher")
        out.compiled.append(getattr(getattr(dispatcher, "py_func", None), "__qualname__", "?"))
        if len(out.compiled) == 1 and on_first_compile is not None:
            on_first_compile()

    lock = _Listener()
    compile_events = _Listener(compiling)
    with (
        event.install_listener("numba:compiler_lock", lock),
        event.install_listener("numba:compile", compile_events),
    ):
        try:
            yield out
        finally:
            out.seconds = lock.seconds


class CacheWriteWarning(RuntimeWarning):
    """numba could not write a kernel to its on-disk cache; the kernel runs, compiled in memory."""


_warned: list[str] = []  # the first failed cache write of this process, warned about once


def _tolerant_save(dispatcher: Dispatcher) -> None:
    """Make a failed write of ``dispatcher``'s cache (full disk, quota, file size limit) a warning.

    numba saves a kernel to its cache inside the compilation, and an
    ``OSError`` there (``ENOSPC``, ``EDQUOT``, ``EFBIG``, ``EROFS``...) aborts the
    compilation of the kernel and of every kernel calling it: a first run on
    a full disk would fail. The kernel is compiled by then; only the copy for
    later processes is missing. numba writes cache files to a temporary name
    and renames them, so a failed write leaves no damaged entry.
    """
    cache: Any = getattr(dispatcher, "_cache", None)
    save = getattr(cache, "save_overload", None)
    if save is None or getattr(save, "tolerant", False):
        return

    def save_overload(sig: Any, data: Any) -> None:
        try:
            save(sig, data)
        except OSError as err:
            if not _warned:
                _warned.append(dispatcher.py_func.__qualname__)
                warnings.warn(
                    f"numba could not write the compiled kernels to its cache ({err}; cache folder "
                    f"{getattr(cache, '_cache_path', '?')}): they run, compiled for this process only, "
                    "and the next process compiles them again",
                    CacheWriteWarning,
                    stacklevel=2,
                )

    save_overload.tolerant = True  # type: ignore[attr-defined]
    cache.save_overload = save_overload


def cache_write_failed() -> bool:
    """Whether numba failed to write a kernel of this package to its cache in this process."""
    return bool(_warned)


def tolerate_cache_failures(namespace: dict[str, Any]) -> None:
    """Let the numba functions of a module (its ``globals()``) compile when their cache cannot be written.

    Dispatchers held in a dict of the module (``incremental.RUNS``) count too.

    Parameters
    ----------
    namespace : dict
        The module's globals.
    """
    for value in list(namespace.values()):
        for item in value.values() if isinstance(value, dict) else (value,):
            if isinstance(item, Dispatcher):
                _tolerant_save(item)
