"""Uniform (area-weighted) sampling of points on a triangle mesh surface."""

from __future__ import annotations

import numpy as np

from pdt.errors import PdtError


def face_areas_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-face area (F,) float64 and unit normal (F, 3) float64 (zero for zero-area faces)."""
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    double_area = np.linalg.norm(cross, axis=1)
    normals = np.zeros_like(cross)
    ok = double_area > 0
    normals[ok] = cross[ok] / double_area[ok, None]
    return 0.5 * double_area, normals


def sample_surface(
    vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Draw `n` points uniformly on the surface: a face with probability proportional to its
    area, then a uniform point in it (square-root barycentric trick).

    vertices: (V, 3) float; faces: (F, 3) int. Returns points (n, 3) float64, normals (n, 3)
    float64 (unit face normals, right-hand rule on the face order), face_index (n,) int64.
    Zero-area faces are never chosen. Deterministic given the state of `rng`.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if n < 0:
        raise PdtError(f"cannot sample a negative number of points ({n})")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise PdtError(f"cannot sample a surface without triangles (faces shape {faces.shape})")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise PdtError("cannot sample: face indices out of range")
    areas, normals = face_areas_normals(vertices, faces)
    cdf = np.cumsum(areas)
    total = cdf[-1]
    if not (np.isfinite(total) and total > 0):
        raise PdtError(f"cannot sample a surface of total area {total} (all faces degenerate)")
    # side="right" maps u in [cdf[j-1], cdf[j]) to j: an empty interval (zero area) is never hit.
    face_index = np.searchsorted(cdf, rng.random(n) * total, side="right")
    face_index = np.minimum(face_index, np.flatnonzero(areas > 0)[-1])  # guard u*total rounding up
    r1 = np.sqrt(rng.random(n))[:, None]
    r2 = rng.random(n)[:, None]
    tri = vertices[faces[face_index]]
    points = (1.0 - r1) * tri[:, 0] + r1 * (1.0 - r2) * tri[:, 1] + r1 * r2 * tri[:, 2]
    return points, normals[face_index], face_index.astype(np.int64)
