"""Morphology of the cracked regions: clusters of cracked grains and where cracks sit.

A cluster is a connected set of cracked grains on the lattice's *contact
graph*: two grains touch when one passes load to the other (parent and
child). On the paper's rotated square lattice these are a grain's four
diagonal neighbours; grains side by side in a row do not touch.

Two implementations give the same labels: any lattice through
``Lattice.to_networkx()`` and :mod:`networkx`, and a fast path for the
rotated square lattice, which places row ``i`` at the half-integer offset
``x = 2 k + (i mod 2)`` of a grid ``2 L`` wide, labels it with
:func:`scipy.ndimage.label` using diagonal contacts only, and joins the
clusters that touch across the periodic side.

Labels are canonical: clusters are numbered ``1, 2, ...`` in the order of
their first grain (row-major), 0 marks an intact grain.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from granular_crack.lattice.base import Lattice
    from granular_crack.result import Result

__all__ = ["cluster_labels", "cluster_sizes", "depth_profile", "mean_crack_depth", "morphology"]


def _canonical(labels: NDArray[np.int64]) -> NDArray[np.int64]:
    """Renumber cluster labels in order of each cluster's first (smallest-index) grain."""
    flat = labels.ravel()
    ids, first = np.unique(flat, return_index=True)
    keep = ids != 0
    ids, first = ids[keep], first[keep]
    order = ids[np.argsort(first)]
    mapping = np.zeros(int(flat.max()) + 1 if flat.size else 1, dtype=np.int64)
    mapping[order] = np.arange(1, order.size + 1)
    return mapping[labels]


def _rotated_square_labels(cracked: NDArray[np.bool_]) -> NDArray[np.int64]:
    from scipy import ndimage
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    h, w = cracked.shape
    grid = np.zeros((h, 2 * w), dtype=bool)
    rows = np.arange(h)
    cols = 2 * np.arange(w)[None, :] + (rows % 2)[:, None]
    grid[rows[:, None], cols] = cracked
    diagonal = np.array([[1, 0, 1], [0, 1, 0], [1, 0, 1]], dtype=bool)
    labels, n = ndimage.label(grid, structure=diagonal)
    if n and h > 1:
        # Periodic side: x = 0 touches x = 2L-1 in the rows above and below.
        a = np.concatenate([labels[:-1, 0], labels[1:, 0]])
        b = np.concatenate([labels[1:, -1], labels[:-1, -1]])
        both = (a > 0) & (b > 0)
        if both.any():
            a, b = a[both], b[both]
            graph = coo_matrix((np.ones(a.size), (a, b)), shape=(n + 1, n + 1))
            _, comp = connected_components(graph, directed=False)
            labels = np.where(labels > 0, comp[labels] + 1, 0)
    return labels[rows[:, None], cols].astype(np.int64)


def _networkx_labels(cracked: NDArray[np.bool_], lattice: Lattice) -> NDArray[np.int64]:
    import networkx as nx

    graph = lattice.to_networkx().to_undirected()
    flat = cracked.ravel()
    sub = graph.subgraph(np.nonzero(flat)[0].tolist())
    labels = np.zeros(flat.size, dtype=np.int64)
    for j, component in enumerate(nx.connected_components(sub), start=1):
        labels[list(component)] = j
    return labels.reshape(cracked.shape)


def cluster_labels(
    crack_time: ArrayLike, lattice: Lattice | None = None, *, method: str = "auto"
) -> NDArray[np.int64]:
    """Label the clusters of cracked grains (``crack_time > 0``), lattice shape.

    Parameters
    ----------
    crack_time : array_like
        The crack map, ``(H, W)`` for grid lattices (any shape for
        ``method="networkx"``, as long as its size is the lattice's).
    lattice : Lattice or None, optional
        The lattice; None means the rotated square lattice of that shape.
    method : {"auto", "fast", "networkx"}, optional
        ``"auto"`` (fast path for the rotated square lattice, else
        networkx), ``"fast"`` or ``"networkx"``.

    Returns
    -------
    ndarray of int64
        The crack map's shape: 0 for intact grains, ``1 .. n_clusters`` for the clusters.

    Raises
    ------
    ValueError
        An unknown ``method``, or a crack map of the wrong shape.
    """
    from granular_crack.lattice.rotated_square import RotatedSquareLattice

    cracked = np.asarray(crack_time) > 0
    rotated = lattice is None or (
        isinstance(lattice, RotatedSquareLattice) and cracked.shape == (lattice.height, lattice.width)
    )
    if method not in ("auto", "fast", "networkx"):
        raise ValueError(f"method={method!r} is not allowed: method must be one of auto, fast, networkx")
    if method == "fast" and not rotated:
        raise ValueError("method='fast' is only for the rotated square lattice")
    if method == "networkx" or (method == "auto" and not rotated):
        if lattice is None:
            if cracked.ndim != 2:
                raise ValueError("give the lattice: crack_time is not (H, W)")
            lattice = RotatedSquareLattice(width=cracked.shape[1], height=cracked.shape[0])
        labels = _networkx_labels(cracked, lattice)
    else:
        if cracked.ndim != 2:
            raise ValueError(f"crack_time must be (H, W) for the rotated square lattice, not {cracked.shape}")
        labels = _rotated_square_labels(cracked)
    return _canonical(labels)


def cluster_sizes(labels: ArrayLike) -> NDArray[np.int64]:
    """Grains in each cluster, largest first.

    Parameters
    ----------
    labels : array_like
        Cluster labels of the grains (0: not in a cluster), as
        :func:`cluster_labels` gives them.

    Returns
    -------
    ndarray of int64, shape (n_clusters,)
        The cluster sizes, in descending order.
    """
    flat = np.asarray(labels).ravel()
    counts = np.bincount(flat)[1:] if flat.size else np.zeros(0, dtype=np.int64)
    return np.sort(counts[counts > 0])[::-1].astype(np.int64)


def depth_profile(crack_time: ArrayLike) -> NDArray[np.float64]:
    """Fraction of cracked grains in each row ``i`` (0 at the top).

    Parameters
    ----------
    crack_time : array_like, shape (H, W)
        The crack map (0: intact).

    Returns
    -------
    ndarray of float64, shape (H,)
        The cracked fraction of each row.
    """
    c = np.asarray(crack_time) > 0
    return c.mean(axis=1)


def mean_crack_depth(crack_time: ArrayLike) -> float:
    """Mean row of the cracked grains over ``H - 1``: 0 all at the top, 1 all at the bottom, 0.5 even.

    Parameters
    ----------
    crack_time : array_like, shape (H, W)
        The crack map (0: intact).

    Returns
    -------
    float
        The mean relative depth of the cracked grains; NaN when none is
        cracked or the pile has one row.
    """
    c = np.asarray(crack_time) > 0
    if not c.any() or c.shape[0] < 2:
        return float("nan")
    rows = np.nonzero(c)[0]
    return float(rows.mean() / (c.shape[0] - 1))


def morphology(run: Result | ArrayLike, lattice: Lattice | None = None) -> dict[str, Any]:
    """Headline morphology numbers of a run: clusters, their sizes, where cracks sit.

    Parameters
    ----------
    run : Result or array_like
        A :class:`~granular_crack.Result`, or its crack map
        (``crack_time``, ``(H, W)`` for the rotated square lattice; any
        shape of the lattice's size with ``lattice``).
    lattice : Lattice or None, optional
        Whose contacts join grains into clusters. For a result it
        defaults to the lattice its scene names (so a plugin lattice's
        own contacts are used), built alone through the registry: the
        scene's other components (a plugin q law, say) need not be
        installed. For an array it defaults to the rotated square lattice
        of the array's shape.

    Returns
    -------
    dict of str to object
        ``cracked`` (grains), ``clusters``, ``largest`` (grains),
        ``largest_fraction``, ``mean_size``, ``weighted_mean_size`` (the
        size of the cluster a random cracked grain belongs to) and
        ``mean_depth`` (:func:`mean_crack_depth`).
    """
    if hasattr(run, "crack_time") and hasattr(run, "scene"):
        crack_time = np.asarray(run.crack_time)
        if crack_time.size == 0:
            raise ValueError("the run kept no crack map (its scene set crack_map = false): no morphology")
        if lattice is None:
            lattice = _scene_lattice(run.scene)
    else:
        crack_time = np.asarray(run)
        if crack_time.dtype.kind not in "biuf" or crack_time.size == 0:
            raise ValueError(
                f"morphology: expected a Result or a non-empty numeric crack map, not an array of "
                f"shape {crack_time.shape} and dtype {crack_time.dtype}"
            )
    labels = cluster_labels(crack_time, lattice)
    sizes = cluster_sizes(labels)
    cracked = int(sizes.sum())
    return {
        "cracked": cracked,
        "clusters": int(sizes.size),
        "largest": int(sizes[0]) if sizes.size else 0,
        "largest_fraction": float(sizes[0] / cracked) if cracked else float("nan"),
        "mean_size": float(sizes.mean()) if sizes.size else float("nan"),
        # The size of the cluster a random cracked grain belongs to.
        "weighted_mean_size": float((sizes.astype(float) ** 2).sum() / cracked) if cracked else float("nan"),
        "mean_depth": mean_crack_depth(crack_time),
    }


def _scene_lattice(scene: Any) -> Lattice:
    """The lattice a scene names, and only it: no other component is looked up."""
    from granular_crack.registry import get_registry

    registry = get_registry()
    return registry.get("lattice", scene.lattice).from_scene(scene, registry)  # type: ignore[no-any-return]
