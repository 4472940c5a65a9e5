"""Reference points inside the body: each surface sample moved to the middle of the body along its
normal (`data.reference=medial`, not in the paper).

For joints the paper's reference points lie on the surface, so F(ref) is a long move (from the skin
to the bone). Here each surface sample p with unit face normal n casts a ray into the body, along
-n; the first surface it meets at distance d is the other side, and p - n d / 2 is the middle of
the body's cross-section through p. On a limb (a tube) that is near its axis, on a torso near its
mid-plane: a cheap approximation of the medial axis that is robust at sharp edges, where the
medial axis proper reaches out to the surface. The normal's sign is not trusted (many meshes are
wound inside out): the ray is cast both ways and the midpoint that lies inside the body (winding
number above 0.5) is kept; a sample with neither (an open sheet, a ray that leaves through a hole)
keeps its surface position. Exact under rotation, translation and uniform scale of the mesh.
"""

from __future__ import annotations

import fcpw
import numpy as np

from pdt.errors import PdtError

RAY_OFFSET = 1e-5  # of the bounding-box diagonal: rays start this far off the surface (no self-hit)


def _first_hits(scene, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """(M,) distance along each ray to its first hit, inf where it hits nothing."""
    hits = fcpw.interaction_3D_list()
    scene.intersect(np.asfortranarray(origins, dtype=np.float32), np.asfortranarray(directions, dtype=np.float32),
                    np.full(len(origins), np.inf, dtype=np.float32), hits)
    d = np.fromiter((h.d if h.primitive_index >= 0 else np.inf for h in hits), dtype=np.float64,
                    count=len(origins))
    return d


def medial_points(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray,
                  normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """points (M, 3) on the surface with unit normals (M, 3) -> (medial (M, 3) float64, moved (M,)
    bool): each point moved to the middle of the body along its normal (module notes); `moved` is
    False where it stayed on the surface. Inside means |fast winding number| > 0.5 (libigl), so
    that inside-out meshes count as solid, in training and in sampling alike."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    if len(f) == 0:
        raise PdtError("medial reference points need a mesh with faces")
    if len(p) == 0:
        return p.copy(), np.zeros(0, dtype=bool)
    import igl

    def inside(q):
        return np.abs(igl.fast_winding_number(v, f, np.ascontiguousarray(q, dtype=np.float64))) > 0.5
    scene = fcpw.scene_3D()
    scene.set_object_count(1)
    scene.set_object_vertices(np.asfortranarray(v, dtype=np.float32), 0)
    scene.set_object_triangles(np.asfortranarray(f, dtype=np.int32), 0)
    scene.build(fcpw.aggregate_type.bvh_surface_area, True)
    eps = RAY_OFFSET * float(np.linalg.norm(np.ptp(v, axis=0)))
    best = p.copy()
    moved = np.zeros(len(p), dtype=bool)
    for sign in (-1.0, 1.0):  # -n first: the body's side for outward normals
        todo = ~moved
        if not todo.any():
            break
        d_dir = sign * n[todo]
        d = _first_hits(scene, p[todo] + eps * d_dir, d_dir)
        ok = np.isfinite(d) & (d > 0)
        mid = p[todo] + d_dir * (eps + 0.5 * np.where(ok, d, 0.0))[:, None]
        ok[ok] = inside(mid[ok])
        idx = np.flatnonzero(todo)[ok]
        best[idx], moved[idx] = mid[ok], True
    return best, moved
