"""The kernels of a plain run on square rows, compiled ahead of time (``granular-crack compile``).

Just-in-time compilation makes a first run slow (numba compiles some thirty
functions, half a minute on a small machine) and costs every run numba's
compiler set-up (most of a second) even when its cache holds the kernels.
``granular-crack compile`` (:func:`build`) compiles, once, what the most
common run needs into a CPython extension module with ``numba.pycc``:

- ``run_square``: ``incremental.RUNS["square"]`` with the built-in hooks
  (``hooks.threshold_crack_hook``, ``hooks.extremal_load_hook``) called
  directly instead of at the addresses numba gives them (the same functions,
  bound when the module is built);
- ``propagate`` (the initial field) and ``build_blocks`` (its max structure).

A run uses a function of the module where its arguments have exactly the
types it was compiled for (``numba.typeof``, checked on every call) and,
for ``run_square``, where the run is a plain one on square rows with those
two hooks: a float64 field, no plain-Python component, no debug check.
Everything else runs just in time, as without the module; so does every
run where the module is missing, was built from other sources, another
numba, NumPy, Python or CPU (all in :func:`key`), or cannot be loaded.
Both give the same avalanches bit for bit (tests/test_aot.py).

The module lives in :func:`folder`: ``$GRANULAR_CRACK_AOT_DIR``, or
``granular-crack/aot`` in the user's cache folder. Like numba's own cache
it is machine code loaded from a folder of the user's: keep it where only
the user can write.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.machinery
import importlib.util
import json
import os
import platform
import shutil
import sys
import tempfile
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numba
import numpy as np

PACKAGE = Path(__file__).resolve().parent.parent
#: The sources compiled into the module: any change to one gives another key.
SOURCES = (
    "_kernels/aot.py", "_kernels/compilation.py", "_kernels/full.py", "_kernels/hookcall.py",
    "_kernels/incremental.py", "hooks.py",
    "engine/state.py",  # the renormalisation constants full.py takes, which numba compiles in
    "errors.py",  # hooks.py imports its error class (no kernel code; listed so the key covers imports)
)  # fmt: skip
#: The functions of the module, in the order :func:`build` compiles them.
FUNCTIONS = ("run_square", "propagate", "build_blocks")
ENV = "GRANULAR_CRACK_AOT_DIR"


def key() -> str:
    """What the module must have been built from to be used: sources, versions, CPU (a hex digest).

    Returns
    -------
    str
        A SHA-256 hex digest.
    """
    import llvmlite
    from llvmlite import binding

    h = hashlib.sha256()
    for name in SOURCES:
        h.update(name.encode() + b"\0" + (PACKAGE / name).read_bytes() + b"\0")
    for part in (
        numba.__version__, llvmlite.__version__, np.__version__, sys.version, platform.machine(),
        binding.get_host_cpu_name(), binding.get_host_cpu_features().flatten(),
    ):  # fmt: skip
        h.update(str(part).encode() + b"\0")
    return h.hexdigest()


def folder() -> Path:
    """Where the module is built and looked for: ``$GRANULAR_CRACK_AOT_DIR`` or the user's cache.

    Returns
    -------
    Path
        The folder (not created).
    """
    if os.environ.get(ENV):
        return Path(os.environ[ENV])
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "granular-crack" / "aot"


def module_name(digest: str) -> str:
    """The extension module's name for key ``digest``.

    Parameters
    ----------
    digest : str
        A :func:`key`.

    Returns
    -------
    str
        A Python module name (its file adds the extension suffix).
    """
    return f"granular_crack_kernels_{digest[:20]}"


class Module:
    """A loaded module: its functions and the argument types each was compiled for."""

    def __init__(self, functions: dict[str, Any], signatures: dict[str, str], path: Path) -> None:
        self.functions = functions
        self.signatures = signatures
        self.path = path

    def function(self, name: str, args: tuple[Any, ...]) -> Any:
        """The compiled ``name`` if ``args`` have exactly its argument types, else None.

        Parameters
        ----------
        name : str
            One of :data:`FUNCTIONS`.
        args : tuple
            The arguments it would be called with.

        Returns
        -------
        callable or None
            The module's function, or None where it was compiled for other types.
        """
        if str(tuple(numba.typeof(a) for a in args)) != self.signatures.get(name):
            return None
        return self.functions[name]


@functools.cache
def loaded() -> Module | None:
    """The module for this :func:`key` in :func:`folder`, loaded once per process (or None).

    Returns
    -------
    Module or None
        As :func:`load_from`.
    """
    try:
        return load_from(folder())
    except Exception as error:  # no home folder, an unreadable one, sources not installed ...
        warnings.warn(
            f"looking for the ahead-of-time kernels failed ({type(error).__name__}: {error}); "
            f"compiling just in time instead",
            RuntimeWarning,
            stacklevel=2,
        )
        return None


def load_from(base: Path) -> Module | None:
    """The module for this :func:`key` in ``base``, loaded; None where there is none.

    A module that is there but cannot be loaded (a damaged file) gives a
    warning and None: the run compiles just in time.

    Parameters
    ----------
    base : Path
        The folder to look in.

    Returns
    -------
    Module or None
        The module, or None where there is none for this key (or it cannot be loaded).
    """
    digest = key()
    name = module_name(digest)
    meta = base / f"{name}.json"
    path = base / f"{name}{importlib.machinery.EXTENSION_SUFFIXES[0]}"
    if not (meta.is_file() and path.is_file()):
        return None
    try:
        info = json.loads(meta.read_text())
        if info.get("key") != digest or sorted(info.get("signatures", {})) != sorted(FUNCTIONS):
            return None
        # A damaged library can crash the process as it loads (a truncated one maps pages past
        # its end): its digest, recorded when it was built, is checked first.
        if hashlib.sha256(path.read_bytes()).hexdigest() != info.get("sha256"):
            raise ValueError("the library's digest is not the one recorded when it was built")
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        functions = {f: getattr(module, f) for f in FUNCTIONS}
    except Exception as error:  # a damaged module must not stop a run: it compiles just in time
        warnings.warn(
            f"the ahead-of-time kernels in {path} could not be loaded ({type(error).__name__}: {error}); "
            f"compiling just in time instead (run `granular-crack compile` to rebuild them)",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    return Module(functions, dict(info["signatures"]), path)


#: Whether :func:`pick` may answer with the module (off while :func:`build` takes its examples).
ENABLED = True


def pick(name: str, jitted: Any, args: tuple[Any, ...]) -> Any:
    """The module's ``name`` where it is loaded and ``args`` have its types, else ``jitted``.

    Parameters
    ----------
    name : str
        One of :data:`FUNCTIONS`.
    jitted : callable
        The just-in-time kernel (a numba dispatcher), or None.
    args : tuple
        The arguments of the call.

    Returns
    -------
    callable
        What to call them with (``jitted`` where the module does not serve them).
    """
    module = usable()
    compiled = None if module is None else module.function(name, args)
    return jitted if compiled is None else compiled


def usable() -> Module | None:
    """The module where runs may take it now: loaded, :data:`ENABLED`, no numba debugging switch on.

    Returns
    -------
    Module or None
        :func:`loaded`'s module, or None.
    """
    # numba's debugging switches change what its kernels do: the module has none of them.
    config: Any = numba.config
    return loaded() if ENABLED and not config.DISABLE_JIT and not config.BOUNDSCHECK else None


def _examples() -> dict[str, tuple[Any, ...]]:
    """Arguments of each function as a plain square run passes them (a tiny scene, not run)."""
    import granular_crack as gc
    from granular_crack._kernels import full, incremental

    captured: dict[str, tuple[Any, ...]] = {}

    class CapturedError(Exception):
        """Stops the tiny run once the kernel's arguments are taken."""

    def capture(name: str, jitted: Any) -> Any:
        def call(*args: Any) -> Any:
            captured[name] = args
            if name == "run_square":
                raise CapturedError
            return jitted(*args)

        return call

    global ENABLED
    saved = (full.propagate, incremental.build_blocks, incremental.RUNS["square"], ENABLED)
    full.propagate = capture("propagate", full.propagate)
    incremental.build_blocks = capture("build_blocks", incremental.build_blocks)
    incremental.RUNS["square"] = capture("run_square", incremental.RUNS["square"])
    ENABLED = False  # an existing module would take the calls: the jitted path's arguments
    try:
        gc.simulate(gc.Scene(width=8, height=4, alpha=0.9, beta=0.25, seed=1, max_avalanches=2))
    except CapturedError:
        pass
    finally:
        full.propagate, incremental.build_blocks, incremental.RUNS["square"], ENABLED = saved
    return captured


def _python_functions() -> dict[str, Any]:
    """The Python functions :func:`build` compiles, by name."""
    from numba import njit

    from granular_crack import hooks
    from granular_crack._kernels import full, incremental

    @njit(cache=False, nogil=True)
    def crack_hook(addr, grains, params, pile, log):  # type: ignore[no-untyped-def]
        hooks.threshold_crack_hook(grains, params, pile, log)

    @njit(cache=False, nogil=True)
    def load_hook(addr, scale, params, pile, log):  # type: ignore[no-untyped-def]
        return hooks.extremal_load_hook(scale, params, pile, log)

    run = incremental.RUNS["square"].py_func
    return {
        "run_square": incremental.with_globals(
            run, "run_square_builtin_hooks", call_crack_hook=crack_hook, call_load_hook=load_hook
        ),
        "propagate": full.propagate.py_func,
        "build_blocks": incremental.build_blocks.py_func,
    }


def build(target: Path | None = None) -> Path:
    """Compile the module for this machine into ``target`` (default :func:`folder`); return its path.

    Written atomically: built in a temporary folder beside it, then moved
    into place, the signatures last (a module without them is not used).

    Parameters
    ----------
    target : Path or None, optional
        The folder.

    Returns
    -------
    Path
        The extension module's file.

    Raises
    ------
    RuntimeError
        The build failed (for example no C compiler: ``numba.pycc`` needs one).
    """
    base = Path(target) if target is not None else folder()
    base.mkdir(parents=True, exist_ok=True)
    with _locked(base):
        return _build(base)


@contextlib.contextmanager
def _locked(base: Path) -> Iterator[None]:
    """Hold ``base``'s lock: one build or clean at a time (where the platform has ``fcntl``)."""
    try:
        import fcntl
    except ImportError:  # Windows: no lock; the files are still replaced atomically
        yield
        return
    with open(base / ".lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX)
            held = True
        except OSError:  # a file system without locks (NFS mounted nolock): atomic replaces only
            held = False
        try:
            yield
        finally:
            if held:
                fcntl.flock(lock, fcntl.LOCK_UN)


def _build(base: Path) -> Path:
    from numba.core import types
    from numba.core.typing import signature

    with warnings.catch_warnings():  # pycc is "pending deprecation" in numba; its replacement is not out
        warnings.simplefilter("ignore", numba.NumbaPendingDeprecationWarning)
        from numba.pycc import CC, compiler

    digest = key()
    name = module_name(digest)
    examples = _examples()
    python = _python_functions()
    returns = {"run_square": types.int64, "propagate": types.none, "build_blocks": types.none}
    signatures = {}
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(dir=base, prefix=".build-") as tmp:
        cc = CC(name)
        cc.output_dir = tmp
        cc.target_cpu = "host"
        cc.verbose = False
        for f in FUNCTIONS:
            argtypes = tuple(numba.typeof(a) for a in examples[f])
            signatures[f] = str(argtypes)
            cc.export(f, signature(returns[f], *argtypes))(python[f])

        pycc: Any = compiler
        plain_flags = pycc.Flags

        class Flags(plain_flags):  # type: ignore[misc,valid-type]
            """pycc's flags, with the GIL released as @njit(nogil=True) does (progress reports poll)."""

            def __init__(self, *args: Any, **kwargs: Any) -> None:
                super().__init__(*args, **kwargs)
                self.release_gil = True

        pycc.Flags = Flags
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", numba.NumbaPendingDeprecationWarning)
                cc.compile()
        except Exception as error:
            raise RuntimeError(
                f"compiling the kernels ahead of time failed: {type(error).__name__}: {error}"
            ) from error
        finally:
            pycc.Flags = plain_flags
        (built,) = Path(tmp).glob(f"{name}*")
        path = base / f"{name}{importlib.machinery.EXTENSION_SUFFIXES[0]}"
        os.replace(built, path)
        meta = {
            "key": digest, "signatures": signatures, "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            "numba": numba.__version__, "numpy": np.__version__, "python": sys.version,
            "seconds": round(time.perf_counter() - start, 1),
        }  # fmt: skip
        staged = Path(tmp) / "meta.json"
        staged.write_text(json.dumps(meta, indent=1))
        os.replace(staged, base / f"{name}.json")
    loaded.cache_clear()
    return path


def clean(target: Path | None = None) -> int:
    """Remove every module built in ``target`` (default :func:`folder`); return how many files went.

    Parameters
    ----------
    target : Path or None, optional
        The folder.

    Returns
    -------
    int
        Files removed.
    """
    base = Path(target) if target is not None else folder()
    if not base.is_dir():
        return 0
    removed = 0
    with _locked(base):  # not while a build is under way (its .build-* folder is its own)
        for path in base.glob("granular_crack_kernels_*"):
            path.unlink(missing_ok=True)
            removed += 1
        for path in base.glob(".build-*"):  # left by a build that was killed
            shutil.rmtree(path, ignore_errors=True)
    loaded.cache_clear()
    return removed
