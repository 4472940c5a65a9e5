"""Clustering by threshold: merge sampled points into structure points.

Two points are linked when their distance is <= `threshold`; clusters are the connected
components of that radius graph (single linkage cut at `threshold`). Each cluster is reported
by its centroid and size, ordered by size (largest first, ties by lowest point index);
clusters smaller than `min_size` are dropped and their points labelled -1.

`cluster` is the fast version; `cluster_naive` is an O(N^2) union-find twin kept for tests.
The fast version has two exact algorithms, picked by `method`:
  "pairs":    all linked pairs from a KD-tree (scipy `query_pairs`) -> connected components.
              Fast when clumps are small, but memory grows with the square of a clump's size
              (8192 points in one clump is 33M pairs).
  "delaunay": only Delaunay edges no longer than `threshold`. The Euclidean minimum spanning
              tree is a subgraph of the Delaunay graph, so these edges connect exactly the same
              components, with O(N) edges whatever the clumping.
  "auto":     counts the linked pairs first (cheap dual-tree count) and uses "pairs" below
              `PAIR_BUDGET` pairs, else "delaunay".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree, Delaunay, QhullError

from pdt.errors import PdtError

PAIR_BUDGET = 2_000_000  # "auto" switches from "pairs" to "delaunay" above this many linked pairs


@dataclass
class Clusters:
    """centroids: (K, 3) float64; sizes: (K,) int64, descending; labels: (N,) int64 cluster
    index per input point, -1 for points in dropped (too small) clusters."""

    centroids: np.ndarray
    sizes: np.ndarray
    labels: np.ndarray

    def __len__(self) -> int:
        return len(self.sizes)


def cluster(points: np.ndarray, threshold: float, min_size: int = 1, method: str = "auto") -> Clusters:
    """Connected components of the `threshold`-radius graph on `points` (N, 3).

    method: "auto" (default), "pairs" or "delaunay"; all give identical results (see module
    docstring). Raises PdtError for a negative or non-finite threshold or min_size < 1.
    """
    points = _check(points, threshold, min_size)
    if method not in ("auto", "pairs", "delaunay"):
        raise PdtError(f"unknown clustering method {method!r}; use 'auto', 'pairs' or 'delaunay'")
    n = len(points)
    if n == 0:
        return _empty()
    if method == "auto":
        tree = cKDTree(points)
        linked = (int(tree.count_neighbors(tree, threshold)) - n) // 2
        method = "pairs" if linked <= PAIR_BUDGET else "delaunay"
    if method == "pairs":
        edges = cKDTree(points).query_pairs(threshold, output_type="ndarray")
        labels = _components(n, edges)
    else:
        labels = _delaunay_components(points, threshold)
    return _summarise(points, labels, min_size)


def _check(points, threshold, min_size) -> np.ndarray:
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise PdtError(f"clustering needs points of shape (N, 3), got {points.shape}")
    if not np.isfinite(points).all():
        raise PdtError("clustering: points contain NaN or infinite coordinates")
    if not (np.isfinite(threshold) and threshold >= 0):
        raise PdtError(f"clustering threshold must be a finite number >= 0, got {threshold}")
    if int(min_size) != min_size or min_size < 1:
        raise PdtError(f"clustering min_size must be an integer >= 1, got {min_size}")
    return points


def _empty() -> Clusters:
    return Clusters(np.zeros((0, 3)), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))


def _components(n: int, edges: np.ndarray) -> np.ndarray:
    """Component id (n,) int64 of each node of the undirected graph with `edges` (E, 2)."""
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(edges), dtype=np.int8), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1].astype(np.int64)


def _delaunay_components(points: np.ndarray, threshold: float) -> np.ndarray:
    """Radius-graph components via the Delaunay graph (falls back to pairs when degenerate)."""
    unique, inverse = np.unique(points, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    try:
        if len(unique) < 5:
            raise QhullError("too few points")
        tri = Delaunay(unique)
    except QhullError:  # flat or collinear input: no 3D triangulation exists
        return _components(len(unique), cKDTree(unique).query_pairs(threshold, output_type="ndarray"))[inverse]
    s = tri.simplices
    edges = np.concatenate([s[:, [i, j]] for i in range(4) for j in range(i + 1, 4)])
    lengths = np.linalg.norm(unique[edges[:, 0]] - unique[edges[:, 1]], axis=1)
    edges = [edges[lengths <= threshold]]
    if len(tri.coplanar):  # points qhull left out of the triangulation: link them explicitly
        tree = cKDTree(unique)
        for p in np.unique(tri.coplanar[:, 0]):
            nbrs = np.asarray(tree.query_ball_point(unique[p], threshold), dtype=np.int64)
            edges.append(np.stack([np.full(len(nbrs), p), nbrs], axis=1))
    return _components(len(unique), np.concatenate(edges))[inverse]


def _summarise(points: np.ndarray, components: np.ndarray, min_size: int) -> Clusters:
    """Order components by (size desc, first point index), drop small ones, compute centroids."""
    n_comp = int(components.max()) + 1
    sizes = np.bincount(components, minlength=n_comp)
    first = np.full(n_comp, len(points), dtype=np.int64)
    np.minimum.at(first, components, np.arange(len(points)))
    order = np.lexsort((first, -sizes))
    order = order[sizes[order] >= min_size]
    new_id = np.full(n_comp, -1, dtype=np.int64)
    new_id[order] = np.arange(len(order))
    labels = new_id[components]
    kept = labels >= 0
    sums = np.zeros((len(order), 3))
    np.add.at(sums, labels[kept], points[kept])
    sizes = sizes[order].astype(np.int64)
    return Clusters(sums / np.maximum(sizes, 1)[:, None], sizes, labels)


def cluster_naive(points: np.ndarray, threshold: float, min_size: int = 1) -> Clusters:
    """Reference twin of `cluster`: all N^2 distances and a pure-Python union-find.

    Same conventions and output; O(N^2) time and O(N) memory per row. For tests only."""
    points = _check(points, threshold, min_size)
    n = len(points)
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(n):
        d2 = ((points[i + 1:] - points[i]) ** 2).sum(axis=1)
        for j in np.flatnonzero(d2 <= threshold * threshold) + i + 1:
            ri, rj = find(i), find(int(j))
            if ri != rj:
                parent[max(ri, rj)] = min(ri, rj)
    members: dict[int, list[int]] = {}
    for i in range(n):
        members.setdefault(find(i), []).append(i)
    groups = sorted(members.values(), key=lambda g: (-len(g), g[0]))
    groups = [g for g in groups if len(g) >= min_size]
    labels = np.full(n, -1, dtype=np.int64)
    for k, g in enumerate(groups):
        labels[g] = k
    centroids = np.array([points[g].mean(axis=0) for g in groups]).reshape(-1, 3)
    return Clusters(centroids, np.array([len(g) for g in groups], dtype=np.int64), labels)
