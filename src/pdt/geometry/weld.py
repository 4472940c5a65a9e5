"""Welding of near-duplicate vertex positions (absolute tolerance)."""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def weld_positions(vertices: np.ndarray, faces: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices within `tol` (connected components of the tol-graph, first index kept);
    drop faces that become degenerate and vertices no face uses."""
    pairs = cKDTree(vertices).query_pairs(tol, output_type="ndarray")
    n = len(vertices)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    comp = connected_components(graph, directed=False)[1]
    faces = comp[faces]
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    used = np.unique(faces)
    first = np.full(comp.max() + 1, n)
    np.minimum.at(first, comp, np.arange(n))
    remap = np.full(comp.max() + 1, -1)
    remap[used] = np.arange(len(used))
    return vertices[first[used]], remap[faces].astype(np.int64)
