"""Compiled kernels (numba). Plain arrays and scalars in, preallocated arrays out.

Nothing here knows about the object model; ``granular_crack.engine`` validates
and prepares the arrays. Every kernel has a plain NumPy twin in
``granular_crack.engine.reference`` that the tests compare it with.

Importing this package also keeps scipy out of numba's start-up (see
:class:`_SkipNumbaBlasProbe`): a run needs no scipy, and importing it was a
fifth of a tiny warm run.
"""

from __future__ import annotations

import importlib.abc
import sys
from collections.abc import Sequence
from importlib.machinery import ModuleSpec
from types import ModuleType

# numba's module whose import probes for scipy's BLAS, and the flag it sets when done.
_PROBE = "numba.np.arraymath"
_PROBE_DONE = "_HAVE_BLAS"
# What the probe imports (``import numba`` itself imports only the top-level ``scipy``, cheaply).
_BLOCKED = "scipy.linalg"


class _SkipNumbaBlasProbe(importlib.abc.MetaPathFinder):
    """Lets numba's one-time BLAS probe find no ``scipy.linalg``, unless it is already imported.

    When numba first compiles or loads a kernel it imports ``numba.np.arraymath``,
    which tries ``import scipy.linalg.cython_blas`` to decide whether
    ``np.correlate`` and ``np.convolve`` may call BLAS (numba 0.68: its only
    effect is that flag). That import pulls in about 85 scipy modules: 0.4 s of
    CPU of a 2 s tiny warm run, for code the kernels never use. This finder
    refuses ``scipy.linalg`` and its submodules only while that module executes
    (it is in ``sys.modules`` without its flag yet) and removes itself at the
    first import after it. numba's linear algebra still works: ``np.dot`` and
    ``np.linalg`` import scipy themselves when a function using them is
    compiled; only ``np.correlate`` and ``np.convolve`` in numba code of the
    same process then use numba's own loop instead of BLAS.
    """

    def find_spec(
        self, fullname: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        probe = sys.modules.get(_PROBE)
        if probe is not None and hasattr(probe, _PROBE_DONE):
            _remove()
            return None
        if probe is not None and fullname.startswith(_BLOCKED) and _BLOCKED not in sys.modules:
            raise ModuleNotFoundError(f"{fullname} skipped for numba's BLAS probe (granular_crack._kernels)")
        return None


def _remove() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _SkipNumbaBlasProbe)]


if _PROBE not in sys.modules and _BLOCKED not in sys.modules:
    sys.meta_path.insert(0, _SkipNumbaBlasProbe())
