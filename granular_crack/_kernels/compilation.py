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
import hashlib
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import attrs
from numba.core import caching, event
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


PACKAGE = Path(__file__).resolve().parent.parent
#: The package's files whose jitted functions call one another, or whose constants they compile
#: in. numba's cache checks only a function's own file, so a kernel loaded from the cache after
#: a change in a function it calls from another file ran the old code (an editable install after
#: ``git pull``): :class:`KernelCacheLocator` adds a digest of all of them to every stamp.
KERNEL_SOURCES = (
    "_kernels/compilation.py", "_kernels/full.py", "_kernels/graph.py", "_kernels/hookcall.py",
    "_kernels/incremental.py", "hooks.py", "engine/state.py",
)  # fmt: skip


def sources_digest(package: Path = PACKAGE, names: tuple[str, ...] = KERNEL_SOURCES) -> str:
    """SHA-256 of the named files' contents, in order (a missing file counts as empty).

    Parameters
    ----------
    package : Path
        The folder the names are relative to.
    names : tuple of str
        The files.

    Returns
    -------
    str
        The hex digest.
    """
    digest = hashlib.sha256()
    for name in names:
        digest.update(name.encode() + b"\0")
        with contextlib.suppress(OSError):
            digest.update((package / name).read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


class KernelCacheLocator(caching._CacheLocator):
    """numba's cache locator for this package's jitted functions: its own, plus the kernels' digest.

    It keeps the cache where numba's own locator for the file would
    (``NUMBA_CACHE_DIR`` or ``__pycache__``), and adds :func:`sources_digest`
    to the stamp that numba compares with the one in the cache's index: a
    change in any of :data:`KERNEL_SOURCES` recompiles every kernel once,
    instead of loading machine code that inlined the old version of a function
    from another file.

    Parameters
    ----------
    inner : numba.core.caching._CacheLocator
        The locator numba would use for the function.
    """

    _digest: str | None = None

    def __init__(self, inner: Any) -> None:
        self._inner = inner

    def ensure_cache_path(self) -> None:
        self._inner.ensure_cache_path()

    def get_cache_path(self) -> Any:
        return self._inner.get_cache_path()

    def get_source_stamp(self) -> Any:
        return (self._inner.get_source_stamp(), KernelCacheLocator.digest())

    @classmethod
    def digest(cls) -> str:
        """:func:`sources_digest` of the installed package, computed once a process."""
        if cls._digest is None:  # the files do not change under a running process
            cls._digest = sources_digest()
        return cls._digest

    def get_disambiguator(self) -> Any:
        return self._inner.get_disambiguator()

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> KernelCacheLocator | None:
        try:
            ours = Path(py_file).resolve().is_relative_to(PACKAGE)
        except (OSError, ValueError):
            return None
        if not ours:
            return None
        others: list[Any] = caching.CacheImpl._locator_classes
        for other in others:
            if other is not cls:
                inner = other.from_function(py_func, py_file)
                if inner is not None:
                    return cls(inner)
        return None


# Before any of the package's kernels is decorated: each kernel module imports this one first.
_locators: list[Any] = caching.CacheImpl._locator_classes
if KernelCacheLocator not in _locators:
    _locators.insert(0, KernelCacheLocator)


def kernels_digest() -> str:
    """The digest :func:`stamp_user_cache` adds to a user's stamp (:meth:`KernelCacheLocator.digest`).

    Returns
    -------
    str
        The hex digest.
    """
    return KernelCacheLocator.digest()


def stamp_user_cache(dispatcher: Any) -> None:
    """Key a user's ``cache=True`` function's numba cache on this package's kernel sources too.

    A user's hook inlines the ``hooks`` helpers it calls, and numba's cache
    checks only the hook's own file: after an upgrade of granular-crack the
    hook would load machine code with the old helpers. This adds
    :func:`kernels_digest` to the stamp numba compares with its cache's
    index, as :class:`KernelCacheLocator` does for the package's kernels, so
    the hook compiles once again after the kernel sources change. Call it
    before the hook's first compilation in the process (the engine does, in
    ``hooks.hook_address``); a function without an on-disk cache, or of this
    package, is left as it is. It reads numba's private cache objects and
    does nothing where they are not there.

    Parameters
    ----------
    dispatcher : numba.core.dispatcher.Dispatcher
        The user's jitted function.
    """
    cache = getattr(dispatcher, "_cache", None)
    cache_file: Any = getattr(cache, "_cache_file", None)
    stamp = getattr(cache_file, "_source_stamp", None)
    if stamp is None or getattr(dispatcher, "_stamped_with_kernels", False):
        return
    if isinstance(getattr(getattr(cache, "_impl", None), "locator", None), KernelCacheLocator):
        return  # the package's own (the built-in hooks): stamped by their locator
    cache_file._source_stamp = (stamp, kernels_digest())
    dispatcher._stamped_with_kernels = True
