"""Moving keypoints onto the sharp features (corners, creases) of a dense surface.

A keypoint predicted near a corner of a scanned or marching-cubes mesh lands a few hundredths of the
unit box away from it: close enough to say "this corner", not close enough to be on it. Here each
keypoint is moved to the point that best fits the planes of the faces around it, in the least-squares
sense of QEM's quadrics (Garland and Heckbert 1997) and of dual contouring (Ju et al. 2002):

    minimise  sum_f a_f w_f (n_f . x - n_f . c_f)^2     over faces f with centroid within `radius`,

with a_f the face area, n_f its unit normal, c_f its centroid and w_f a Gaussian falloff (standard
deviation `falloff` times the radius) of the distance from the current estimate to c_f. The 3 x 3
system is solved in its eigenbasis with the directions whose eigenvalue is below `rank_tol` of the
largest dropped (they keep the current coordinate). So a keypoint over a flat patch only moves
onto the plane, one near a crease moves onto the crease line, and one near a corner moves to the
corner (the three planes' intersection, which for a rounded corner lies just off the surface).
The estimate is re-centred and solved again `iterations` times, each with the radius shrunk by
`shrink`, which pulls a keypoint between two features toward the nearer one. A move longer than `radius` is refused (the keypoint stays): near
nearly parallel planes the solution is ill-conditioned.

`feature_rank` reads the same quadric the other way: how many plane directions the faces around a
point span (1 on a flat patch, 2 on a crease, 3 at a corner), which `pdt.remesh` uses to keep only
the keypoints at corners.

All lengths are in the mesh's own units (`pdt.remesh` works in the unit-box frame).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.spatial import cKDTree

from pdt.errors import PdtError

FEATURE_SNAP = 0.08  # radius (unit box) of the feature snapping of predicted keypoints; see the README


def face_planes(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centroids (F, 3), unit normals (F, 3), areas (F,)) of the non-degenerate faces."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cross = np.cross(b - a, c - a)
    norm = np.linalg.norm(cross, axis=1)
    keep = norm > 1e-14 * max(1.0, float(np.abs(v).max(initial=0.0))) ** 2
    return ((a + b + c)[keep] / 3.0, cross[keep] / norm[keep, None], 0.5 * norm[keep])


MAX_FACES = 200_000  # larger meshes are represented by this many faces drawn by area (see snap_to_features)
CHUNK = 2048  # points solved at once (bounds the gathered face lists)


def snap_to_features(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, radius: float,
                     iterations: int = 3, shrink: float = 0.7, rank_tol: float = 0.02, falloff: float = 0.3,
                     max_faces: int = MAX_FACES) -> np.ndarray:
    """(K, 3) points -> (K, 3) points moved onto the nearest sharp feature of the mesh (see module).

    radius: the first search radius (mesh units), about the expected error of the points.
    Points with no face within the radius stay where they are. The defaults were chosen on the
    training meshes of the shipped set (README, remeshing). A mesh with more than `max_faces`
    faces is represented by `max_faces` faces drawn with probability proportional to area (fixed
    seed) and weighted equally, which keeps time and memory bounded on multi-million-face inputs. Raises PdtError for a mesh without
    faces or a non-positive radius."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not (0 < shrink <= 1) or iterations < 1 or not (0 < rank_tol < 1) or not falloff > 0:
        raise PdtError("feature snapping: need iterations >= 1, 0 < shrink <= 1, 0 < rank_tol < 1 and falloff > 0")
    if not np.all(np.isfinite(pts)):
        raise PdtError("feature snapping: the points must be finite")
    cen, nrm, area, tree = _planes_tree(vertices, faces, radius, max_faces)
    out = pts.copy()
    for lo in range(0, len(pts), CHUNK):
        part, r = pts[lo:lo + CHUNK], float(radius)
        x = part.copy()
        for _ in range(iterations):
            x = _solve_step(x, part, tree, cen, nrm, area, r, float(radius), rank_tol, falloff)
            r *= shrink
        out[lo:lo + CHUNK] = x
    return out


def _planes_tree(vertices, faces, radius: float, max_faces: int):
    """The face planes (see face_planes) and a k-d tree of their centroids, checked; a mesh with more
    than max_faces faces is represented by max_faces faces drawn by area (fixed seed), weighted equally."""
    if faces is None or len(faces) == 0:
        raise PdtError("feature snapping needs a mesh with faces")
    if not (radius > 0 and np.isfinite(radius)):
        raise PdtError(f"feature snapping radius must be positive, got {radius}")
    cen, nrm, area = face_planes(vertices, faces)
    if len(cen) == 0:
        raise PdtError("feature snapping: every face is degenerate")
    if len(cen) > max_faces:  # an unbiased, area-proportional stand-in for the whole surface
        pick = np.random.default_rng(0).choice(len(cen), max_faces, p=area / area.sum())
        cen, nrm, area = cen[pick], nrm[pick], np.full(max_faces, area.sum() / max_faces)
    return cen, nrm, area, cKDTree(cen)


def _quadrics(x: np.ndarray, tree: cKDTree, cen, nrm, area, r: float, falloff: float):
    """(A (K, 3, 3), b (K, 3), counts (K,)): each point's weighted plane quadric around its current
    estimate x, in residual form (A dx = b minimises the summed squared plane distances of x + dx).
    The point-face pairs within r come as arrays from one dual-tree query; the sums over them are one
    sparse product with the faces' area-weighted plane terms (n n^T and n (n . c) per face)."""
    k = len(x)
    pairs = cKDTree(x).sparse_distance_matrix(tree, r, output_type="ndarray")
    counts = np.bincount(pairs["i"], minlength=k)
    if len(pairs) == 0:
        return np.zeros((k, 3, 3)), np.zeros((k, 3)), counts
    falloff_w = np.exp(-pairs["v"] ** 2 / (2.0 * (falloff * r) ** 2))
    weights = coo_matrix((falloff_w, (pairs["i"], pairs["j"])), shape=(k, len(cen)))
    offset = (nrm * cen).sum(axis=1)  # plane: n . y = offset
    upper = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    terms = np.column_stack([nrm[:, i] * nrm[:, j] for i, j in upper] + [nrm * offset[:, None]]) * area[:, None]
    sums = np.asarray(weights @ terms)
    A = np.zeros((k, 3, 3))
    for c, (i, j) in enumerate(upper):
        A[:, i, j] = A[:, j, i] = sums[:, c]
    b = sums[:, 6:9] - np.einsum("kij,kj->ki", A, x)
    return A, b, counts


def _solve_step(x: np.ndarray, start: np.ndarray, tree: cKDTree, cen, nrm, area, r: float, max_move: float,
                rank_tol: float, falloff: float) -> np.ndarray:
    """One re-centred least-squares solve for every point (vectorised over the gathered faces)."""
    A, b, counts = _quadrics(x, tree, cen, nrm, area, r, falloff)
    has = counts > 0
    if not has.any():
        return x
    evals, evecs = np.linalg.eigh(A[has])
    top = evals[:, -1:]
    inv = np.where(evals > rank_tol * top, 1.0 / np.where(evals > 0, evals, 1.0), 0.0)
    coeff = np.einsum("kji,kj->ki", evecs, b[has]) * inv
    dx = np.einsum("kij,kj->ki", evecs, coeff)
    new = x.copy()
    new[has] = x[has] + dx
    too_far = np.linalg.norm(new - start, axis=1) > max_move
    new[too_far] = x[too_far]
    return new


def feature_rank(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, radius: float,
                 rank_tol: float = 0.02, falloff: float = 0.3, max_faces: int = MAX_FACES) -> np.ndarray:
    """(K,) int: how many independent plane directions the faces within `radius` of each point span
    (0: no face near; 1: a flat patch; 2: a crease or a curved strip; 3: a corner), counted as the
    eigenvalues of the point's plane quadric (weighted as in snap_to_features) above `rank_tol` of
    the largest. A keypoint of rank 1 sits in the middle of a flat region, where an artist mesh
    has no vertex."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cen, nrm, area, tree = _planes_tree(vertices, faces, radius, max_faces)
    out = np.zeros(len(pts), dtype=np.int64)
    for lo in range(0, len(pts), CHUNK):
        A, _, counts = _quadrics(pts[lo:lo + CHUNK], tree, cen, nrm, area, float(radius), falloff)
        ev = np.linalg.eigvalsh(A)
        rank = (ev > rank_tol * ev[:, -1:]).sum(axis=1)
        out[lo:lo + CHUNK] = np.where(counts > 0, rank, 0)
    return out
