"""Checkpoints: a long run saved every so often and resumed, bit for bit.

A checkpoint holds everything the rest of a run depends on: the scene (as
scene-file text), the avalanches done so far, the pile (``f``, shares,
thresholds, cracked grains, crack times), the stress snapshots taken so far
(``Scene.snapshot_every``), and the random state: the generator's state and
the variates drawn but not yet consumed. The stress
field is not stored: it is recomputed on resume, and every backend's field
equals a full recomputation bit for bit, so a resumed run continues exactly
where the killed one was.

Checkpoints are HDF5 files of plain datasets and attributes (nothing
pickled), written atomically, so a process killed at any moment leaves
either the previous checkpoint or the new one, never half of one.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from granular_crack import columns
from granular_crack._version import __version__
from granular_crack.engine.driver import Run, not_chunkable
from granular_crack.registry import Registry
from granular_crack.result import Result
from granular_crack.scene import Scene

FORMAT = "granular-crack-checkpoint"
FORMAT_VERSION = 1
_STATE = ("f", "share", "thresholds", "cracked", "crack_time")


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed: names the file and why."""


class Checkpointed(Run):
    """A :class:`~granular_crack.engine.driver.Run` that can be saved between chunks and restored.

    Args:
        scene: what to run.
        backend: overrides ``scene.backend``; chosen as :func:`simulate` does
            (a component without a compiled path falls back to ``"reference"``).
        registry: where component names are looked up (default: the process-wide one).
        strict: make such a fallback an error.
    """

    # --- saving and restoring ---------------------------------------------------

    def save(self, path: str | Path) -> Path:
        """Write a checkpoint of the run so far, atomically."""
        import h5py

        from granular_crack.io import atomic_path
        from granular_crack.scenefile import scene_to_toml

        path = Path(path)
        with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
            h5.attrs["format"] = FORMAT
            h5.attrs["format_version"] = FORMAT_VERSION
            h5.attrs["version"] = __version__
            h5.attrs["scene_toml"] = scene_to_toml(self.scene)
            h5.attrs["backend"] = self.backend
            h5.attrs["avalanches"] = self.t
            h5.attrs["stop_reason"] = self.stop_reason
            h5.attrs["elapsed"] = self.elapsed
            h5.attrs["rng_state"] = json.dumps(self.stream.rng.bit_generator.state)
            h5.attrs["uniform_rng_state"] = json.dumps(self.stream.uniform_rng.bit_generator.state)
            h5.attrs["scale"] = float(self.state.scale)
            for name in _STATE:
                h5.create_dataset(f"state/{name}", data=getattr(self.state, name))
            h5.create_dataset("state/variates", data=self.stream.buffer[self.stream.pos :])
            for name in columns.NAMES:
                h5.create_dataset(f"trace/{name}", data=getattr(self.trace, name)[: self.t])
            if self.snapshots:
                h5.create_dataset("snapshots/avalanche", data=[t for t, _ in self.snapshots])
                h5.create_dataset("snapshots/stress", data=np.stack([w for _, w in self.snapshots]))
        return path

    @classmethod
    def restore(
        cls,
        path: str | Path,
        scene: Scene,
        backend: str | None = None,
        *,
        registry: Registry | None = None,
        strict: bool = False,
    ) -> Checkpointed:
        """Resume ``scene`` from the checkpoint at ``path``; it must be a checkpoint of that scene."""
        import h5py

        from granular_crack.scenefile import scene_to_toml

        path = Path(path)
        run = cls(scene, backend, registry=registry, strict=strict)
        try:
            h5 = h5py.File(path, "r")
        except OSError as exc:
            raise CheckpointError(f"{path}: unreadable checkpoint (truncated or damaged?): {exc}") from None
        with h5:
            fmt = h5.attrs.get("format", "")
            if fmt != FORMAT:
                raise CheckpointError(f"{path}: not a granular-crack checkpoint (format={fmt!r})")
            try:
                version = int(h5.attrs["format_version"])
                made_by = h5.attrs.get("version", "?")
                same_scene = h5.attrs["scene_toml"] == scene_to_toml(scene)
            except (KeyError, ValueError, TypeError) as exc:
                raise CheckpointError(f"{path}: damaged checkpoint: {exc!r}") from None
            if version > FORMAT_VERSION:
                raise CheckpointError(
                    f"{path}: checkpoint format_version={version} is newer than this package reads "
                    f"(<= {FORMAT_VERSION}); written by granular-crack {made_by}, this is {__version__}"
                )
            if not same_scene:
                raise CheckpointError(
                    f"{path}: the checkpoint belongs to another scene; remove it to start afresh"
                )
            try:
                for name in _STATE:
                    getattr(run.state, name)[...] = h5[f"state/{name}"][()]
                t = int(h5.attrs["avalanches"])
                for name in columns.NAMES:
                    getattr(run.trace, name)[:t] = h5[f"trace/{name}"][()]
                variates = np.asarray(h5["state/variates"][()], dtype=np.float64)
                rng_state = json.loads(h5.attrs["rng_state"])
                # Older checkpoints have neither: their runs drew no uniforms, and only a
                # plain-Python loading protocol reads the scale before setting it.
                uniform_state = json.loads(h5.attrs.get("uniform_rng_state", "null"))
                scale = float(h5.attrs.get("scale", 1.0))
                stop_reason = str(h5.attrs["stop_reason"])
                elapsed = float(h5.attrs["elapsed"])
                if "snapshots" in h5:
                    stacked = np.asarray(h5["snapshots/stress"][()], dtype=np.float64)
                    taken = [int(k) for k in h5["snapshots/avalanche"][()]]
                    run.snapshots = list(zip(taken, stacked, strict=True))
            except (KeyError, ValueError, TypeError, OSError) as exc:
                raise CheckpointError(f"{path}: damaged checkpoint: {exc}") from None
        run.t = t
        run.stop_reason = stop_reason
        run.elapsed = elapsed
        run.stream.rng.bit_generator.state = rng_state
        if uniform_state is not None:
            run.stream.uniform_rng.bit_generator.state = uniform_state
        run.state.scale = scale
        run.stream.buffer = variates
        run.stream.pos = 0
        return run


def run_with_checkpoints(
    scene: Scene,
    checkpoint: str | Path,
    *,
    every_avalanches: int | None = None,
    every_seconds: float | None = None,
    backend: str | None = None,
    chunk: int = 100,
    on_chunk: Callable[[Checkpointed], None] | None = None,
    registry: Registry | None = None,
    strict: bool = False,
) -> Result:
    """Run ``scene`` to its stop rule, saving ``checkpoint`` as it goes; resume if it exists.

    Args:
        every_avalanches: save after this many avalanches since the last save.
        every_seconds: save once this many seconds have passed since the last save.
        chunk: avalanches per kernel call when saving by time.
        on_chunk: called after every chunk (for progress reports).

    Returns the :class:`~granular_crack.result.Result`, identical, array for
    array, to an uninterrupted ``simulate(scene)``. The checkpoint is left in
    place; remove it once the result is safely written.
    """
    if every_avalanches is not None and every_avalanches < 1:
        raise ValueError(f"every_avalanches={every_avalanches!r} is not allowed: it must be >= 1")
    if every_seconds is not None and not every_seconds > 0:
        raise ValueError(f"every_seconds={every_seconds!r} is not allowed: it must be > 0")
    why = not_chunkable(scene)
    if why:
        raise CheckpointError(f"{why}: checkpoints resume bit for bit only for exact runs")
    path = Path(checkpoint)
    if path.exists():
        run = Checkpointed.restore(path, scene, backend, registry=registry, strict=strict)
    else:
        run = Checkpointed(scene, backend, registry=registry, strict=strict)
    step = every_avalanches if every_avalanches is not None else chunk
    last_save_t, last_save_clock = run.t, time.monotonic()
    while not run.done:
        run.advance_to_snapshot(step)
        if on_chunk:
            on_chunk(run)
        due = every_avalanches is not None and run.t - last_save_t >= every_avalanches
        due |= every_seconds is not None and time.monotonic() - last_save_clock >= every_seconds
        if due and not run.done:
            run.save(path)
            last_save_t, last_save_clock = run.t, time.monotonic()
    return run.result()
