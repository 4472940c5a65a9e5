"""How far a simplified mesh strays from its input, and what it broke: the measurements behind
`pdt remesh --max-error`.

`hausdorff` is the two-sided Hausdorff distance, estimated on samples: every vertex, edge midpoint
and face centre of each mesh plus area-uniform surface samples, each measured to the other mesh's surface (exact closest points,
libigl). `self_intersections` counts pairs of faces that cross each other without sharing
a vertex (an edge of one passes through the other). `components` counts edge-connected pieces.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pdt.geometry.sampling import sample_surface


@dataclass
class Deviation:
    forward: float  # max distance from the input to the output (lost parts show here)
    backward: float  # max distance from the output to the input (surface that cuts through air)
    far_input: np.ndarray  # (K,) input points farther than the bound from the output, worst first
    far_input_d: np.ndarray  # (K,) their distances
    far_output: np.ndarray  # (M, 3) output points farther than the bound from the input, worst first
    far_output_on_input: np.ndarray  # (M, 3) their closest points on the input

    @property
    def distance(self) -> float:
        return max(self.forward, self.backward)


def _samples(vertices, faces, n: int, seed: int) -> np.ndarray:
    """Vertices, edge midpoints and face centres (where a thin part or a face over air shows first),
    then `n` area-uniform samples."""
    v = np.asarray(vertices, dtype=np.float64)
    pts = [v]
    if len(faces):
        tri = v[np.asarray(faces, dtype=np.int64)]
        pts.append(tri.mean(axis=1))
        if len(faces) <= 50000:  # edge midpoints too (a dense mesh's samples are dense already)
            pts.append((tri + tri[:, [1, 2, 0]]).reshape(-1, 3) / 2)
        if len(faces) <= 50000:  # a low-poly mesh: a few more points inside each face, where air shows
            w = np.array([[4, 1, 1], [1, 4, 1], [1, 1, 4], [2, 2, 1], [2, 1, 2], [1, 2, 2]], dtype=np.float64)
            w /= w.sum(axis=1, keepdims=True)
            pts.append(np.einsum("kj,fjd->fkd", w, tri).reshape(-1, 3))
        if n > 0:
            pts.append(sample_surface(v, faces, n, np.random.default_rng(seed))[0])
    return np.concatenate(pts)


def _closest(points: np.ndarray, vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """Exact distances (P,) and closest points (P, 3) from points to a triangle mesh in float64
    (libigl's AABB tree). Not fcpw, which SGA uses for speed: its float32 BVH has returned faces far
    from the closest one beside slivers (0.4 units on a 26-unit mesh, measured against brute force)."""
    import igl

    d2, _, c = igl.point_mesh_squared_distance(np.ascontiguousarray(points, dtype=np.float64),
                                               np.ascontiguousarray(vertices, dtype=np.float64),
                                               np.ascontiguousarray(faces, dtype=np.int64))
    d = np.sqrt(np.maximum(np.asarray(d2, dtype=np.float64).reshape(-1), 0.0))
    return d, np.asarray(c, dtype=np.float64).reshape(-1, 3)


def _distances(points: np.ndarray, vertices, faces) -> np.ndarray:
    """Exact distances from points to a triangle mesh (see _closest)."""
    return _closest(points, vertices, faces)[0]


def _proper(vertices, faces) -> np.ndarray:
    """The faces with an area: a zero-area (needle or repeated-vertex) face adds no surface, and its
    closest points are ill-defined."""
    from pdt.geometry.sampling import face_areas_normals

    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return f
    area = face_areas_normals(vertices, f)[0]
    scale = float(np.ptp(np.asarray(vertices, dtype=np.float64), axis=0).max()) or 1.0
    keep = area > 1e-12 * scale * scale
    return f[keep] if keep.any() else f


def hausdorff(in_vertices, in_faces, out_vertices, out_faces, bound: float = np.inf, samples: int = 20000,
              seed: int = 0) -> Deviation:
    """Two-sided Hausdorff distance between the input and output meshes (see the module docstring),
    with the input points (vertices first, then samples) and output points farther than `bound`, and
    the closest input points of the latter."""
    in_faces, out_faces = _proper(in_vertices, in_faces), _proper(out_vertices, out_faces)
    a = _samples(in_vertices, in_faces, samples, seed)
    b = _samples(out_vertices, out_faces, samples, seed + 1)
    da = _distances(a, out_vertices, out_faces)
    db, on_input = _closest(b, in_vertices, in_faces)
    fa = np.flatnonzero(da > bound)
    fa = fa[np.argsort(-da[fa], kind="stable")]
    fb = np.flatnonzero(db > bound)
    fb = fb[np.argsort(-db[fb], kind="stable")]
    return Deviation(float(da.max(initial=0.0)), float(db.max(initial=0.0)), a[fa], da[fa], b[fb], on_input[fb])


def components(faces: np.ndarray, n_vertices: int) -> int:
    """The number of edge-connected pieces of a triangle mesh (vertices joined by edges; unused
    vertices not counted)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return 0
    e = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    adj = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    _, label = connected_components(adj, directed=False)
    return int(len(np.unique(label[np.unique(f)])))


def _segments_cross(p, q, tri, eps: float) -> np.ndarray:
    """(P,) whether segment p->q (P, 3) passes through triangle tri (P, 3, 3), strictly inside."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    d = q - p
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > eps
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = p - a
    u = inv * np.einsum("ij,ij->i", s, h)
    qv = np.cross(s, e1)
    v = inv * np.einsum("ij,ij->i", d, qv)
    t = inv * np.einsum("ij,ij->i", e2, qv)
    tol = 1e-9
    return ok & (u > tol) & (v > tol) & (u + v < 1 - tol) & (t > tol) & (t < 1 - tol)


def self_intersections(vertices: np.ndarray, faces: np.ndarray, chunk: int = 200000) -> np.ndarray:
    """(P, 2) pairs of faces that intersect without sharing a vertex: an edge of one crosses the
    interior of the other (touching and coplanar overlaps are not counted). Candidate pairs are
    those whose bounding boxes overlap (found with a KD-tree on face centres)."""
    from scipy.spatial import cKDTree

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    tri = v[f]
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    centre, radius = (lo + hi) / 2, np.linalg.norm(hi - lo, axis=1) / 2
    scale = float(np.ptp(v, axis=0).max()) or 1.0
    eps = 1e-12 * scale * scale
    tree = cKDTree(centre)
    found = []
    # an overlapping pair's centres lie within r_i + r_j <= 2 max(r_i, r_j): the larger face finds it
    for start in range(0, len(f), 4096):
        idx = np.arange(start, min(start + 4096, len(f)))
        lists = tree.query_ball_point(centre[idx], 2 * radius[idx])
        i = np.repeat(idx, [len(x) for x in lists])
        j = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists])
        keep = (radius[j] < radius[i]) | ((radius[j] == radius[i]) & (i < j))
        i, j = i[keep], j[keep]
        keep = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
        i, j = i[keep], j[keep]
        shared = (f[i][:, :, None] == f[j][:, None, :]).any(axis=(1, 2))
        i, j = i[~shared], j[~shared]
        for s in range(0, len(i), chunk):
            a, b = i[s:s + chunk], j[s:s + chunk]
            hit = np.zeros(len(a), dtype=bool)
            for (x, y) in ((a, b), (b, a)):
                for k in range(3):
                    p, q = tri[x, k], tri[x, (k + 1) % 3]
                    hit |= _segments_cross(p, q, tri[y], eps)
            found.append(np.stack([a[hit], b[hit]], axis=1))
    return np.concatenate(found) if found else np.zeros((0, 2), dtype=np.int64)
