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
from collections.abc import Callable, Iterator

import attrs
from numba.core import event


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
