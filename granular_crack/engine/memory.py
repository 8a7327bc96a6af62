"""Refuse a scene whose arrays would not fit in this machine's memory, before allocating them."""

from __future__ import annotations

import os

from granular_crack.scene import Scene

#: Bytes the engine holds per grain at its peak: the lattice's CSR arrays
#: (about 80), the pile's state (about 45), a backend's work arrays (about
#: 60) and the temporaries of building the lattice (about 120), rounded up.
BYTES_PER_GRAIN = 320
#: Bytes per avalanche of the trace (six 8-byte columns).
BYTES_PER_AVALANCHE = 48


def required_bytes(scene: Scene) -> int:
    """An upper estimate of the memory a run of ``scene`` needs.

    Parameters
    ----------
    scene : Scene
        The scene.

    Returns
    -------
    int
        Bytes.
    """
    n = scene.n_grains
    capacity = n if scene.max_avalanches is None else min(n, scene.max_avalanches)
    return n * BYTES_PER_GRAIN + capacity * BYTES_PER_AVALANCHE


def available_bytes() -> int | None:
    """Memory available to a new allocation (``MemAvailable``).

    Returns
    -------
    int or None
        Bytes, or None where unknown.
    """
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(scene: Scene, available: int | None = None) -> None:
    """Raise ``MemoryError`` naming the sizes if ``scene`` would not fit in memory.

    Parameters
    ----------
    scene : Scene
        The scene.
    available : int or None, optional
        Bytes available; default :func:`available_bytes` (no check where unknown).
    """
    available = available_bytes() if available is None else available
    need = required_bytes(scene)
    if available is not None and need > available:
        raise MemoryError(
            f"width={scene.width} x height={scene.height} ({scene.n_grains} grains) needs about "
            f"{need / 2**30:.1f} GiB, but this machine has {available / 2**30:.1f} GiB available; "
            "refused before allocating anything"
        )
