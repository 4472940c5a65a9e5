"""Closest points on, and inside/outside tests against, a fixed triangle mesh.

Closest points come from fcpw's BVH (single precision, vectorised and multi-threaded); inside tests
from libigl's fast winding number. fcpw replaced libigl's AABB tree for closest points because SGA
queries every guided sampling step: on a 20,480-face sphere, 2048 queries took 33-38 ms with libigl
and 11-14 ms with fcpw (measured side by side; `tests/test_proximity.py` checks the two agree).
"""

from __future__ import annotations

import fcpw
import igl
import numpy as np
from trimesh.triangles import closest_point as closest_point_on_triangles

from pdt.errors import PdtError
from pdt.geometry.sampling import face_areas_normals


WINDING_PROXY_FACES = 200_000  # above this, inside tests use a decimated proxy (see `inside`)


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
