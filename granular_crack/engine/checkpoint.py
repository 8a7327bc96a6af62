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

import hashlib
import json
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from granular_crack import columns
from granular_crack._version import __version__
from granular_crack.engine.driver import Run, not_chunkable
from granular_crack.registry import Registry
from granular_crack.result import Result
from granular_crack.scene import BACKENDS, Scene

FORMAT = "granular-crack-checkpoint"
#: 2: a checksum of the state (version 1 files, which have none, still resume).
FORMAT_VERSION = 2
_STATE = ("f", "share", "thresholds", "cracked", "crack_time")


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed: names the file and why."""


class CheckpointWarning(UserWarning):
    """A checkpoint could not be written (a full disk, say); the run goes on, the last one is kept."""


class Checkpointed(Run):
    """A :class:`~granular_crack.engine.driver.Run` that can be saved between chunks and restored.

    Parameters
    ----------
    scene : Scene
        What to run.
    backend : str or None, optional
        Overrides ``scene.backend``; chosen as :func:`simulate` does
        (a component the compiled engine refused would fall back to ``"reference"``; none is now).
    registry : Registry or None, optional
        Where component names are looked up (default: the process-wide one).
    strict : bool, optional
        Make such a fallback an error.
    """

    # --- saving and restoring ---------------------------------------------------

    def save(self, path: str | Path) -> Path:
        """Write a checkpoint of the run so far, atomically.

        A full disk is an ``OSError`` naming the file; the previous checkpoint
        is then left as it was, and this run goes on in memory.

        Parameters
        ----------
        path : str or Path
            The checkpoint file.

        Returns
        -------
        Path
            ``path``.
        """
        from granular_crack.io import write_hdf5
        from granular_crack.scenefile import scene_to_toml

        stored: dict[str, Any] = {
            "avalanches": self.t,
            "stop_reason": self.stop_reason,
            "elapsed": self.elapsed,
            "rng_state": json.dumps(self.stream.rng.bit_generator.state),
            "uniform_rng_state": json.dumps(self.stream.uniform_rng.bit_generator.state),
            "scale": float(self.state.scale),
            **{f"state/{name}": getattr(self.state, name) for name in _STATE},
            "state/variates": self.stream.buffer[self.stream.pos :],
            **{f"trace/{name}": getattr(self.trace, name)[: self.t] for name in columns.NAMES},
        }
        if self.snapshots:
            stored["snapshots/avalanche"] = np.array([t for t, _ in self.snapshots], dtype=np.int64)
            stored["snapshots/stress"] = np.stack([w for _, w in self.snapshots])

        def fill(h5: Any) -> None:
            h5.attrs["format"] = FORMAT
            h5.attrs["format_version"] = FORMAT_VERSION
            h5.attrs["version"] = __version__
            h5.attrs["scene_toml"] = scene_to_toml(self.scene)
            # The lattice itself: a scene may name only a file its graph is read from.
            h5.attrs["lattice_digest"] = _lattice_digest(self.state.graph)
            h5.attrs["backend"] = self.backend
            # What the run's result names as its update (metadata, outside the checksum): a
            # finished run restored and not advanced again would report none.
            h5.attrs["update"] = self.info.get("update", "")
            # A checksum of everything the rest of the run depends on: a damaged file
            # must not resume silently into another run.
            h5.attrs["checksum"] = _checksum(stored)
            for key, value in stored.items():
                if isinstance(value, np.ndarray):
                    h5.create_dataset(key, data=value)
                else:
                    h5.attrs[key] = value

        return write_hdf5(path, fill)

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
        """Resume ``scene`` from the checkpoint at ``path``; it must be a checkpoint of that scene.

        Nothing in the file is trusted: every array must have the shape this
        run's own has, the stored checksum must match what was read, and the
        random state must be one the generator accepts; otherwise a
        :class:`CheckpointError` names the file and what is wrong.

        Parameters
        ----------
        path : str or Path
            The checkpoint file.
        scene : Scene
            The scene it was written for.
        backend : str or None, optional
            Overrides ``scene.backend``.
        registry : Registry or None, optional
            Where component names are looked up (default: the process-wide one).
        strict : bool, optional
            Make a backend fallback an error.

        Returns
        -------
        Checkpointed
            The run, ready to advance.
        """
        import h5py

        from granular_crack.scenefile import scene_to_toml

        path = Path(path)
        run = cls(scene, backend, registry=registry, strict=strict)
        if path.is_dir():
            raise CheckpointError(f"{path}: is a folder, not a checkpoint file")
        try:
            h5 = h5py.File(path, "r")
        except OSError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise CheckpointError(f"{path}: unreadable checkpoint (truncated or damaged?): {first}") from None
        with h5:
            fmt = h5.attrs.get("format", "")
            if fmt != FORMAT:
                raise CheckpointError(f"{path}: not a granular-crack checkpoint (format={fmt!r})")
            try:
                version = h5.attrs["format_version"]
                made_by = h5.attrs.get("version", "?")
                same_scene = h5.attrs["scene_toml"] == scene_to_toml(scene)
            except (KeyError, ValueError, TypeError) as exc:
                raise CheckpointError(f"{path}: damaged checkpoint: {exc!r}") from None
            if not isinstance(version, int | np.integer) or version < 1:
                shown = version.item() if isinstance(version, np.generic) else version
                raise CheckpointError(f"{path}: damaged checkpoint: format_version={shown!r}")
            if version > FORMAT_VERSION:
                raise CheckpointError(
                    f"{path}: checkpoint format_version={version} is newer than this package reads "
                    f"(<= {FORMAT_VERSION}); written by granular-crack {made_by}, this is {__version__}"
                )
            if not same_scene:
                raise CheckpointError(
                    f"{path}: the checkpoint belongs to another scene; remove it to start afresh"
                )
            digest = h5.attrs.get("lattice_digest")  # absent from checkpoints written before it
            if digest is not None and digest != _lattice_digest(run.state.graph):
                raise CheckpointError(
                    f"{path}: the checkpoint was written on another lattice than this scene's (was the "
                    "graph file it reads changed?); remove it to start afresh"
                )
            try:
                stored = _read_checked(h5, run)
            except CheckpointError as exc:
                raise CheckpointError(f"{path}: damaged checkpoint: {exc}") from None
            except (KeyError, ValueError, TypeError, OSError, RuntimeError, AttributeError) as exc:
                raise CheckpointError(f"{path}: damaged checkpoint: {exc!r}") from None
            checksum = stored.pop("checksum")
            update = h5.attrs.get("update")  # absent from checkpoints written before it
            if isinstance(update, str | bytes) and update:
                run.info["update"] = update.decode() if isinstance(update, bytes) else update
            # A finished run runs no more: its result names the backend that ran it, beside that
            # backend's update (a run resumed on another backend is that one's from its next chunk).
            ran_on = h5.attrs.get("backend")
            ran_on = ran_on.decode() if isinstance(ran_on, bytes) else ran_on
            if stored["stop_reason"] and ran_on in BACKENDS:
                run.backend = ran_on
            if version >= 2 and checksum != _checksum(stored):
                raise CheckpointError(
                    f"{path}: damaged checkpoint: its contents do not match its checksum; "
                    "remove it to start afresh"
                )
        t = int(stored["avalanches"])
        for name in _STATE:
            getattr(run.state, name)[...] = stored[f"state/{name}"]
        if t > run.trace.force.shape[0]:  # more avalanches than grains (healing)
            run.trace.grow(t)
        for name in columns.NAMES:
            getattr(run.trace, name)[:t] = stored[f"trace/{name}"]
        if "snapshots/avalanche" in stored:
            taken = [int(k) for k in stored["snapshots/avalanche"]]
            run.snapshots = list(zip(taken, stored["snapshots/stress"], strict=True))
        run.t = t
        run.stop_reason = str(stored["stop_reason"])
        run.elapsed = float(stored["elapsed"])
        try:
            run.stream.rng.bit_generator.state = json.loads(str(stored["rng_state"]))
        except (ValueError, TypeError, KeyError) as exc:
            raise CheckpointError(
                f"{path}: damaged checkpoint: its random state is not one of PCG64: {exc}"
            ) from None
        # Older checkpoints have neither: their runs drew no uniforms, and only a
        # plain-Python loading protocol reads the scale before setting it.
        if stored["uniform_rng_state"] is not None:
            try:
                run.stream.uniform_rng.bit_generator.state = json.loads(stored["uniform_rng_state"])
            except (ValueError, TypeError, KeyError) as exc:
                raise CheckpointError(
                    f"{path}: damaged checkpoint: its uniform random state is not one of PCG64: {exc}"
                ) from None
        run.state.scale = float(stored["scale"])
        run.stream.buffer = np.asarray(stored["state/variates"], dtype=np.float64)
        run.stream.pos = 0
        return run


def _lattice_digest(graph: Any) -> str:
    """SHA-256 of a lattice's graph: its shape, column count and arrays (as :func:`_checksum`)."""
    arrays = ("child_ptr", "child_idx", "parent_ptr", "parent_idx", "parent_edge", "column")
    return _checksum(
        {"shape": graph.shape, "n_columns": graph.n_columns, **{a: getattr(graph, a) for a in arrays}}
    )


def _checksum(stored: dict[str, Any]) -> str:
    """SHA-256 of a checkpoint's contents: every array's name, type, shape and bytes, every number's text."""
    digest = hashlib.sha256()
    for key in sorted(stored):
        value = stored[key]
        digest.update(key.encode())
        if isinstance(value, np.ndarray):
            value = np.ascontiguousarray(value)
            digest.update(f"{value.dtype.str}{value.shape}".encode())
            digest.update(value.tobytes())
        else:
            digest.update(repr(value).encode())
    return digest.hexdigest()


def _read_checked(h5: Any, run: Checkpointed) -> dict[str, Any]:
    """A checkpoint's contents, each array checked against ``run``'s own shapes before it is read."""
    import h5py

    from granular_crack.engine.trace import STOP_REASONS
    from granular_crack.io import RunFileError, check_columns, check_counts, cracks_once
    from granular_crack.scene import THRESHOLD_RANGE

    def number(value: Any) -> Any:
        return value.item() if isinstance(value, np.generic) else value

    def dataset(key: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
        ds = h5[key]
        if not isinstance(ds, h5py.Dataset) or ds.shape != shape:
            found = ds.shape if isinstance(ds, h5py.Dataset) else "a group"
            raise CheckpointError(f"{key} has the shape {found}, this run's is {shape}")
        return np.asarray(ds[()], dtype=dtype)

    # At most the scene's max_avalanches; without one, any number (a rule that heals grains runs
    # more avalanches than there are grains): the trace datasets must then hold that many.
    limit = run.scene.max_avalanches
    t = number(h5.attrs["avalanches"])
    if not isinstance(t, int) or t < 0 or (limit is not None and t > limit):
        allowed = f"[0, {limit}]" if limit is not None else ">= 0"
        raise CheckpointError(f"avalanches={t!r} is not an integer in {allowed}")
    stop_reason = h5.attrs["stop_reason"]
    stop_reason = stop_reason.decode() if isinstance(stop_reason, bytes) else stop_reason
    if stop_reason not in ("", *STOP_REASONS):
        raise CheckpointError(f"stop_reason={stop_reason!r} is not one of {', '.join(STOP_REASONS)}")
    stored: dict[str, Any] = {
        "avalanches": t,
        "stop_reason": stop_reason,
        "elapsed": float(h5.attrs["elapsed"]),
        "rng_state": str(h5.attrs["rng_state"]),
        "checksum": h5.attrs.get("checksum"),
    }
    uniform = h5.attrs.get("uniform_rng_state")
    stored["uniform_rng_state"] = None if uniform is None else str(uniform)
    scale = number(h5.attrs.get("scale", 1.0))
    if not (isinstance(scale, float) and np.isfinite(scale) and scale >= 0):
        raise CheckpointError(f"scale={scale!r} is not a finite number >= 0")
    stored["scale"] = scale
    for name in _STATE:
        own = getattr(run.state, name)
        stored[f"state/{name}"] = dataset(f"state/{name}", own.shape, own.dtype)
    n_variates = h5["state/variates"].shape
    stored["state/variates"] = dataset(
        "state/variates", n_variates if len(n_variates) == 1 else (-1,), np.float64
    )
    for name in columns.NAMES:
        stored[f"trace/{name}"] = dataset(f"trace/{name}", (t,), getattr(run.trace, name).dtype)
    if "snapshots" in h5:
        k = h5["snapshots/avalanche"].shape
        stored["snapshots/avalanche"] = dataset("snapshots/avalanche", k if len(k) == 1 else (-1,), np.int64)
        shape = (len(stored["snapshots/avalanche"]), *run.state.graph.shape)
        stored["snapshots/stress"] = dataset("snapshots/stress", shape, np.float64)
    # The ranges every run keeps, checked whatever the format version (version 1 has no
    # checksum): a value out of them would run on as a meaningless pile, or write a run file
    # that io.load refuses after the checkpoint was removed.
    for name in ("f", "share"):
        values = stored[f"state/{name}"]
        if not (np.isfinite(values).all() and (values >= 0).all()):
            raise CheckpointError(f"state/{name} holds values that are not finite and >= 0")
    low, high = THRESHOLD_RANGE
    thresholds = stored["state/thresholds"]
    if not ((thresholds >= low) & (thresholds <= high)).all():  # NaN fails too
        raise CheckpointError(f"state/thresholds holds values outside [{low:g}, {high:g}]")
    if not np.isfinite(stored["state/variates"]).all():
        raise CheckpointError("state/variates holds values that are not finite")
    if not (np.isfinite(stored["elapsed"]) and stored["elapsed"] >= 0):
        raise CheckpointError(f"elapsed={stored['elapsed']!r} is not a finite number >= 0")
    if "snapshots/stress" in stored and not np.isfinite(stored["snapshots/stress"]).all():
        raise CheckpointError("snapshots/stress holds values that are not finite")
    table = {name: stored[f"trace/{name}"] for name in columns.NAMES}
    once = cracks_once(run.scene)
    try:  # the trace's and the crack map's ranges, as a run file's are checked
        check_columns(table, t, stored["state/crack_time"], run.scene, once)
    except RunFileError as exc:
        raise CheckpointError(str(exc)) from None
    cracked = stored["state/cracked"]
    if once:  # the package's rule and loading: the trace adds up, and the pile is what it counts
        try:
            check_counts(table, cracked.size, stored["state/crack_time"])
        except RunFileError as exc:
            raise CheckpointError(str(exc)) from None
        counted = round(float(table["cracked_fraction"][-1]) * cracked.size) if t else 0
        if int(cracked.sum()) != counted:
            raise CheckpointError(
                f"state/cracked marks {int(cracked.sum())} grains, and the trace counts {counted} cracked"
            )
        crack_time = stored["state/crack_time"]
        if crack_time.size and not np.array_equal(crack_time > 0, cracked):
            raise CheckpointError("state/cracked and state/crack_time do not mark the same grains")
    # A user's crack rule may mark more grains cracked than its avalanches count, and one that
    # heals grains leaves fewer: their counts are checked only where the grains crack once.
    return stored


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

    Parameters
    ----------
    scene : Scene
        What to run (an exact run: no ``tolerance`` or ``force_step``).
    checkpoint : str or path-like
        The checkpoint file: resumed from when it exists, written as the
        run goes on (atomically).
    every_avalanches : int or None, default None
        Save after this many avalanches since the last save.
    every_seconds : float or None, default None
        Save once this many seconds have passed since the last save.
    backend : str or None, default None
        Overrides ``scene.backend``, as for :func:`~granular_crack.simulate`.
    chunk : int, default 100
        Avalanches per kernel call when saving by time.
    on_chunk : callable or None, default None
        Called after every chunk (for progress reports).
    registry : Registry or None, default None
        Where component names are looked up (None: the process-wide one).
    strict : bool, default False
        Make a fallback to the reference backend an error.

    Returns
    -------
    Result
        Identical, array for array, to an uninterrupted ``simulate(scene)``.
        The checkpoint is left in place; remove it once the result is safely
        written.

    Raises
    ------
    ValueError
        ``every_avalanches`` < 1 or ``every_seconds`` <= 0.
    CheckpointError
        A scene that is not an exact run, or a checkpoint that is damaged,
        of a newer format or of another scene (the message names the file).
    """
    if every_avalanches is not None and every_avalanches < 1:
        raise ValueError(f"every_avalanches={every_avalanches!r} is not allowed: it must be >= 1")
    if every_seconds is not None and not every_seconds > 0:
        raise ValueError(f"every_seconds={every_seconds!r} is not allowed: it must be > 0")
    why = not_chunkable(scene)
    if why:
        raise CheckpointError(f"{why}: checkpoints resume bit for bit only for exact runs")
    from granular_crack.scenefile import scene_to_toml

    try:  # a checkpoint stores its scene as a file: refused now, not at the first save
        scene_to_toml(scene)
    except ValueError as err:
        raise CheckpointError(f"the scene cannot be checkpointed: {err}") from None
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
            try:
                run.save(path)
            except OSError as exc:  # a full disk must not end a run that is fine in memory
                warnings.warn(
                    f"{exc}; the run goes on and the previous checkpoint is kept",
                    CheckpointWarning,
                    stacklevel=2,
                )
            last_save_t, last_save_clock = run.t, time.monotonic()
    return run.result()
