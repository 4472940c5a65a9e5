"""Closest points on, and inside/outside tests against, a fixed triangle mesh.

Closest points come from fcpw's BVH (single precision, vectorised and multi-threaded). fcpw replaced
libigl's AABB tree for closest points because SGA queries every guided sampling step: on a
20,480-face sphere, 2048 queries took 33-38 ms with libigl and 11-14 ms with fcpw (measured side by
side; `tests/geometry/test_geometry_proximity.py` checks the two agree).

Inside tests mean "generalised winding number above 0.5" (libigl's fast winding number), which is
robust to holes, overlapping parts and self-intersections. libigl rebuilds its tree on every call,
which made the test most of the cost of an inward-SGA step. On a mesh where the winding number can
only be 0 or 1 it equals the parity of ray crossings, which fcpw answers from the BVH it already
holds: 2 to 9 times faster on the procedural characters (2048 to 512 queries), 28 to 72 times
on a 327,680-face sphere (`benchmarks/closest_points.py`). pdt takes that path only for a mesh that
is closed and consistently oriented (every edge in exactly two faces, once in each direction, after
welding identical positions), one connected component, of positive volume (outward normals), and
whose parity agrees with the winding number on a fixed set of probe points; any other mesh keeps the
winding number. On that path a point within 1e-6 of the bounding-box diagonal of the surface counts
as on it, hence not inside (the winding number is 0.5 there).
"""

from __future__ import annotations

import fcpw
import igl
import numpy as np
from trimesh.triangles import closest_point as closest_point_on_triangles

from pdt.errors import PdtError
from pdt.geometry.sampling import face_areas_normals


WINDING_PROXY_FACES = 200_000  # above this, inside tests use a decimated proxy (see `inside`)
PARITY_PROBES = 512  # probe points on which ray parity must match the winding number (see `inside`)
NEAR_SURFACE = 1e-6  # of the bounding-box diagonal: points closer to the surface are not inside (ray parity)


class SurfaceQuery:
    """Nearest-surface queries against one mesh; the BVH is built once at construction.

    vertices: (V, 3) float; faces: (F, 3) int. Copies are kept as C-contiguous float64 / int64
    (the layout igl requires). The closest-point BVH holds a float32 copy and picks the closest
    face; the point on that face is then computed in float64. Only near-ties between faces (within
    float32 rounding of the distance) can resolve differently from an exact float64 search.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3 or len(self.vertices) == 0:
            raise PdtError(f"surface query needs (V, 3) vertices, got shape {self.vertices.shape}")
        if self.faces.ndim != 2 or self.faces.shape[1] != 3 or len(self.faces) == 0:
            raise PdtError(f"surface query needs (F, 3) triangles, got shape {self.faces.shape}")
        if self.faces.min() < 0 or self.faces.max() >= len(self.vertices):
            raise PdtError("surface query: face indices out of range")
        self._scene = fcpw.scene_3D()
        self._scene.set_object_count(1)
        self._scene.set_object_vertices(np.asfortranarray(self.vertices, dtype=np.float32), 0)
        self._scene.set_object_triangles(np.asfortranarray(self.faces, dtype=np.int32), 0)
        self._scene.build(fcpw.aggregate_type.bvh_surface_area, True)  # True: vectorised BVH
        self._normals: np.ndarray | None = None
        self._wn: tuple[np.ndarray, np.ndarray] | None = None
        self._parity: bool | None = None
        self._near_radius: float | None = None

    @property
    def face_normals(self) -> np.ndarray:
        """(F, 3) float64 unit normals (zero rows for zero-area faces), computed once."""
        if self._normals is None:
            self._normals = face_areas_normals(self.vertices, self.faces)[1]
        return self._normals

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """points (M, 3) -> closest surface points (M, 3) float64, squared distances (M,)
        float64, index of the closest face (M,) int64."""
        q = self._queries(points)
        if len(q) == 0:
            return np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64)
        hits = fcpw.interaction_3D_list()
        self._scene.find_closest_points(np.asfortranarray(q, dtype=np.float32),
                                        np.full(len(q), np.inf, dtype=np.float32), hits)
        face_index = np.fromiter((h.primitive_index for h in hits), dtype=np.int64, count=len(q))
        # the BVH picks the face in float32; the point on that face is recomputed in float64
        closest = closest_point_on_triangles(self.vertices[self.faces[face_index]], q)
        return closest, ((q - closest) ** 2).sum(axis=1), face_index

    def closest_with_normals(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """points (M, 3) -> closest surface points (M, 3) and the unit normal of the closest
        face (M, 3), both float64."""
        closest, _, face_index = self.closest(points)
        return closest, self.face_normals[face_index]

    def inside(self, points: np.ndarray) -> np.ndarray:
        """points (M, 3) -> (M,) bool, True where the fast winding number exceeds 0.5.

        Meaningful for closed, consistently oriented meshes; robust to small holes."""
        q = self._queries(points)
        if len(q) == 0:
            return np.zeros(0, dtype=bool)
        if self.uses_ray_parity:
            return self._parity_inside(q)
        return self._winding_inside(q)

    @property
    def uses_ray_parity(self) -> bool:
        """Whether `inside` answers by ray parity through fcpw (decided once; see the module notes)."""
        if self._parity is None:
            self._parity = _simple_closed_surface(self.vertices, self.faces)
            if self._parity:
                lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
                probes = np.random.default_rng(0).uniform(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo),
                                                          size=(PARITY_PROBES, 3))
                probes = probes[~self._on_surface(probes)]  # (where the two may differ by design)
                # against the winding number of the mesh itself (not the proxy of a huge one): one tree build
                exact = igl.fast_winding_number(self.vertices, self.faces, probes) > 0.5
                self._parity = bool(np.array_equal(self._parity_inside(probes), exact))
        return self._parity

    def _parity_inside(self, q: np.ndarray) -> np.ndarray:
        # fcpw's numpy overload of `contains` does not write its result back; its list overload does
        out = fcpw.uint32_list()
        self._scene.contains(fcpw.float_3D_list(np.ascontiguousarray(q, dtype=np.float32)), out)
        inside = np.asarray(out, dtype=bool)
        # On the surface itself parity is undefined (and float32 rays are unreliable within a hair of
        # it), while the winding number is 0.5 there: such points are not inside.
        inside[self._on_surface(q)] = False
        return inside

    def _on_surface(self, q: np.ndarray) -> np.ndarray:
        """(M,) bool: within NEAR_SURFACE of the bounding-box diagonal of the surface (a closest-point
        search limited to that radius, nearly free)."""
        if self._near_radius is None:
            self._near_radius = NEAR_SURFACE * float(np.linalg.norm(np.ptp(self.vertices, axis=0)))
        hits = fcpw.interaction_3D_list()
        self._scene.find_closest_points(np.asfortranarray(q, dtype=np.float32),
                                        np.full(len(q), self._near_radius**2, dtype=np.float32), hits)
        return np.fromiter((h.primitive_index >= 0 for h in hits), dtype=bool, count=len(q))

    def _winding_inside(self, q: np.ndarray) -> np.ndarray:
        v, f = self._winding_mesh()
        return igl.fast_winding_number(v, f, q) > 0.5

    def _winding_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """The mesh the winding number is evaluated on. libigl's fast winding number rebuilds its
        tree on every call (about 2 s for 1.2M faces): per-step SGA on a huge mesh would take
        minutes. Above WINDING_PROXY_FACES faces a decimated proxy of ~60k faces is built once (a
        few seconds); it changes the answer only within about an edge length of the surface."""
        if self._wn is None:
            self._wn = (self.vertices, self.faces)
            if len(self.faces) > WINDING_PROXY_FACES:
                from pdt.geometry.proxy import decimated_proxy

                pv, pf = decimated_proxy(self.vertices, self.faces, 30_000)
                if len(pf):
                    self._wn = (np.ascontiguousarray(pv, dtype=np.float64), np.ascontiguousarray(pf, dtype=np.int64))
        return self._wn

    @staticmethod
    def _queries(points: np.ndarray) -> np.ndarray:
        q = np.ascontiguousarray(points, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 3:
            raise PdtError(f"query points must have shape (M, 3), got {q.shape}")
        return q


def _simple_closed_surface(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Closed, consistently oriented, one connected component, positive volume (identical positions
    welded first): the meshes whose winding number is 1 inside and 0 outside, unless they
    self-intersect (which the probe comparison in `SurfaceQuery.uses_ray_parity` is there to catch)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from pdt.geometry.weld import weld

    welded, f, _ = weld(vertices, faces, 0.0)  # exact duplicates only
    if len(f) != len(faces):  # a face with a repeated vertex
        return False
    n = len(welded)
    a, b = f[:, [0, 1, 2]].reshape(-1), f[:, [1, 2, 0]].reshape(-1)
    directed = a * n + b
    # every directed edge once (manifold, consistently oriented) and its reverse present (closed)
    if len(np.unique(directed)) != len(directed) or not np.isin(b * n + a, directed).all():
        return False
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    used = np.zeros(n, dtype=bool)
    used[f.reshape(-1)] = True
    labels = connected_components(graph, directed=False)[1]
    if len(np.unique(labels[used])) != 1:
        return False
    v = vertices[faces]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum()) > 0.0
