"""Welding of near-duplicate vertex positions: one mechanism, a relative or an absolute tolerance."""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from pdt.errors import PdtError


def weld(vertices: np.ndarray, faces: np.ndarray, tol_rel: float = 1e-5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge vertices closer than tol_rel * extent (connected components of the "within tol" graph).

    vertices: (V, 3) float; faces: (F, 3) int into `vertices`; extent = largest side of the
    vertices' bounding box (tol 0 when the extent is 0: exact duplicates only).
    Returns unique_vertices (U, 3) float64, ordered by first occurrence and holding the
    coordinates of each group's first vertex; faces (F', 3) int64 remapped into them, with the
    F - F' faces that became degenerate (a repeated index) dropped; inverse (V,) int64 with
    unique_vertices[inverse[i]] the welded position of vertex i. Unused vertices are kept.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if v.ndim != 2 or v.shape[1] != 3:
        raise PdtError(f"weld: vertices must have shape (V, 3), got {v.shape}")
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise PdtError("weld: face indices out of range")
    if not tol_rel >= 0:
        raise PdtError(f"weld: tol_rel must be >= 0, got {tol_rel}")
    if len(v) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64)
    extent = float((v.max(axis=0) - v.min(axis=0)).max())
    tol = tol_rel * extent
    if tol > 0:
        pairs = cKDTree(v).query_pairs(tol, output_type="ndarray")
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(v), len(v)))
        _, labels = connected_components(graph, directed=False)
    else:
        _, labels = np.unique(v, axis=0, return_inverse=True)
        labels = labels.reshape(-1)
    # renumber the groups by first occurrence
    _, first = np.unique(labels, return_index=True)  # first vertex of each label, by label
    order = np.argsort(first, kind="stable")  # labels sorted by first occurrence
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    inverse = rank[labels].astype(np.int64)
    unique = v[first[order]]
    new_faces = inverse[f]
    keep = (new_faces[:, 0] != new_faces[:, 1]) & (new_faces[:, 1] != new_faces[:, 2]) & (new_faces[:, 2] != new_faces[:, 0])
    return unique, new_faces[keep], inverse


def weld_positions(vertices: np.ndarray, faces: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """`weld` with an absolute tolerance `tol`, also dropping the vertices that no face uses."""
    v = np.asarray(vertices, dtype=np.float64)
    extent = float((v.max(axis=0) - v.min(axis=0)).max()) if len(v) else 0.0
    unique, new_faces, _ = weld(v, faces, tol / extent if extent > 0 else 0.0)
    used = np.unique(new_faces)
    remap = np.full(len(unique), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return unique[used], remap[new_faces]
