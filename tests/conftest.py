"""Shared test settings: hypothesis without deadlines (numba compiles on first use), no AOT module."""

import os

from hypothesis import HealthCheck, settings

settings.register_profile("ci", deadline=None, max_examples=60, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", deadline=None, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# The kernels compiled ahead of time (`granular-crack compile`) are tested in test_aot.py, which
# builds its own: elsewhere, runs (and the processes the tests start) take the just-in-time
# kernels whether or not this machine has built a module, so that what a test sees is its own.
os.environ["GRANULAR_CRACK_AOT_DIR"] = os.path.join(
    os.environ.get("TMPDIR", "/tmp"), f"granular-crack-tests-no-aot-{os.getpid()}"
)
