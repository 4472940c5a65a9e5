"""Normals for point clouds without faces: PCA of the k nearest neighbours, oriented outward."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def estimate_normals(points: np.ndarray, k: int = 16) -> np.ndarray:
    """(M, 3) points -> (M, 3) unit normals: the least-variance direction of each point's k-NN,
    flipped to point away from the centroid (right for star-shaped clouds, a guess otherwise)."""
    pts = np.asarray(points, dtype=np.float64)
    m = len(pts)
    if m < 3:
        return np.tile([0.0, 0.0, 1.0], (m, 1))
    k = min(k, m)
    _, idx = cKDTree(pts).query(pts, k=k)
    nb = pts[idx] - pts[idx].mean(axis=1, keepdims=True)  # (M, k, 3)
    _, vecs = np.linalg.eigh(np.einsum("mki,mkj->mij", nb, nb))
    n = vecs[:, :, 0]  # eigenvector of the smallest eigenvalue
    flip = np.einsum("mi,mi->m", n, pts - pts.mean(axis=0)) < 0
    n[flip] *= -1
    return n / np.linalg.norm(n, axis=1, keepdims=True).clip(1e-12)
