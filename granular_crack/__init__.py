"""granular-crack: cracking avalanches in piles of brittle grains (Slanina's model).

Quick start::

    import granular_crack as gc
    result = gc.simulate(gc.Scene(width=200, height=200, alpha=0.9, beta=0.25,
                                  seed=1, max_avalanches=5000))
"""

from granular_crack._version import __version__
from granular_crack.data import load_ensemble
from granular_crack.engine import simulate, stress_field
from granular_crack.engine.progress import ProgressBar
from granular_crack.hookspecs import hookimpl
from granular_crack.io import load, save
from granular_crack.result import Result
from granular_crack.scene import Scene

# isort: split
# After the engine, which imports it through the crack rules (hooks -> kernels -> engine).
from granular_crack import hooks

__all__ = [
    "ProgressBar",
    "Result",
    "Scene",
    "__version__",
    "hookimpl",
    "hooks",
    "load",
    "load_ensemble",
    "save",
    "simulate",
    "stress_field",
]
