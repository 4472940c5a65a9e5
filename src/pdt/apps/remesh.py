"""Remeshing (paper 5.1): dense mesh -> PDT keypoints -> snapped, locked vertices -> constrained QEM.

A small model leaves its transformed points a few hundredths of the unit box off the corners and
creases they head for. So, before clustering, every transformed point is moved onto the nearest
sharp feature of the input within `feature_snap` (`pdt.geometry.features.snap_to_features`):
points that head for the same corner then coincide, and clustering with the checkpoint's threshold
and minimum size turns them into one keypoint on the corner. Of these keypoints only those at a
corner of the input are kept (`feature_rank` 3: the faces around span three plane directions).
Artist low-poly meshes have their vertices at corners (85% of those of the shipped training
meshes, densified, are), while a small model also leaves clumps on flat patches and along
creases, where a vertex only adds faces; on the training meshes this filter lifts precision from
0.28 to 0.74 for a loss of 0.02 in recall (README). An input with fewer than CORNER_SHARE of its
keypoints at corners (a sphere, a torus) counts as smooth and keeps every keypoint; smooth inputs
with a few folds or rims (cloth) do not count as smooth, and need `corners=False`. Given keypoints
are taken as exact (no feature snapping unless asked for). The keypoints are then snapped to their nearest input
vertices (deduplicated); those vertices are locked and QEM collapses every other vertex, so the
output's vertices are a subset of the input's and its faces follow the input surface. Everything
is in the input's own coordinates.

Vertices at exactly the same position are welded first: STL files store a triangle soup, and
GLB/glTF (and many OBJ exporters) split vertices along texture and normal seams. Unwelded, QEM
would see every seam as an open boundary and could not collapse across it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from pdt.errors import PdtError
from pdt.geometry.features import feature_rank, snap_to_features
from pdt.geometry.io import Mesh
from pdt.geometry.qem import constrained_qem
from pdt.geometry.weld import weld


@dataclass
class RemeshResult:
    mesh: Mesh | None  # the low-poly mesh (None for a point-cloud input)
    keypoints: np.ndarray  # (K, 3) the keypoints that were snapped to vertices, input coordinates
    locked: np.ndarray  # (L,) input vertex indices the keypoints snapped to (deduplicated; the first
    # of each set of coincident input vertices)
    notes: list[str] = field(default_factory=list)


FEATURE_SNAP = 0.08  # radius (unit box) of the feature snapping of predicted keypoints; see the README
CORNER_SHARE = 0.05  # below this share of keypoints at corners, an input counts as smooth (all are kept)


def snap_to_vertices(keypoints: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(K, 3) points -> sorted unique indices of their nearest vertices among (V, 3)."""
    if len(keypoints) == 0:
        return np.zeros(0, dtype=np.int64)
    _, idx = cKDTree(vertices).query(keypoints)
    return np.unique(idx).astype(np.int64)


def snapped_clusters(points: np.ndarray, mesh: Mesh, norm, radius: float, threshold: float,
                     min_cluster: int, corners: bool = True) -> tuple[np.ndarray, list[str]]:
    """(keypoints, notes) from transformed points (input coordinates): every point feature-snapped
    onto `mesh` within `radius`, then clustered, both in the unit-box frame `norm` (where the
    threshold is). With `corners` (and radius > 0), only the keypoints at corners of the input are
    kept (feature_rank 3 at `radius`) where the input has any (at least CORNER_SHARE of the
    keypoints): see the module docstring."""
    from pdt.geometry.clustering import cluster

    unit = norm.apply(points)
    if radius <= 0:
        return norm.undo(cluster(unit, threshold, min_cluster).centroids), []
    verts = norm.apply(mesh.vertices)
    unit = snap_to_features(unit, verts, mesh.faces, radius)
    kp = cluster(unit, threshold, min_cluster).centroids
    notes: list[str] = []
    if corners and len(kp):
        at_corner = feature_rank(kp, verts, mesh.faces, radius) == 3
        if at_corner.mean() >= CORNER_SHARE and at_corner.sum() >= 4:
            if not at_corner.all():
                notes.append(f"kept the {int(at_corner.sum())} of {len(kp)} keypoints that lie at corners of the "
                             "input (--all-keypoints keeps every one)")
            kp = kp[at_corner]
        else:
            notes.append(f"only {int(at_corner.sum())} of {len(kp)} keypoints lie at corners: the input looks "
                         f"smooth, so all are kept")
    return norm.undo(kp), notes


def remesh(mesh: Mesh, *, model=None, keypoints: np.ndarray | None = None, num_points: int | None = None,
           steps: int | None = None, threshold: float | None = None, min_cluster: int | None = None,
           seed: int = 0, target_faces: int | None = None, feature_snap: float | None = None,
           corners: bool = True, progress: bool = False) -> RemeshResult:
    """Remesh `mesh` from PDT keypoints (a loaded model) or from given `keypoints` (K, 3).

    feature_snap: a radius in the input's unit-box frame; points are moved onto the nearest corner
    or crease of the input within it (predicted: every transformed point, before clustering; given:
    the keypoints), then snapped to its vertices; 0 turns it off. None: FEATURE_SNAP for predicted
    keypoints, 0 for given ones (taken as exact).
    corners: keep only the predicted keypoints at corners of the input (where it has corners; see
    the module docstring); False keeps every keypoint (`--all-keypoints`)."""
    if feature_snap is None:
        feature_snap = FEATURE_SNAP if keypoints is None else 0.0
    if min_cluster is not None and min_cluster < 1:
        raise PdtError(f"min_cluster (--min-cluster) must be at least 1, got {min_cluster}")
    if not (feature_snap >= 0 and np.isfinite(feature_snap)):
        raise PdtError(f"feature_snap (--feature-snap) must be a radius >= 0, got {feature_snap}")
    has_faces = mesh.faces is not None and len(mesh.faces) > 0
    if keypoints is None:
        if model is None:
            raise PdtError("remeshing needs a checkpoint (--checkpoint) or keypoints (--keypoints)")
        from pdt.api import sample

        res = sample(model, mesh, num_points=num_points, steps=steps, sga="surface", threshold=threshold,
                     min_cluster=min_cluster, seed=seed, progress=progress)
        keypoints, notes = res.structure, list(res.notes)
        if feature_snap > 0 and has_faces:
            sc = model.config.sample
            keypoints, more = snapped_clusters(res.points, mesh, res.normalization, feature_snap,
                                               threshold or sc.threshold, min_cluster or sc.min_cluster, corners)
            notes += more
    else:
        keypoints = np.asarray(keypoints, dtype=np.float64).reshape(-1, 3)
        notes = []
        if not np.all(np.isfinite(keypoints)):
            raise PdtError("keypoints must be finite")
        if feature_snap > 0 and has_faces:
            extent = float(np.ptp(mesh.vertices, axis=0).max())
            keypoints = snap_to_features(keypoints, mesh.vertices, mesh.faces, feature_snap * extent)
    if mesh.faces is None or len(mesh.faces) == 0:
        return RemeshResult(None, keypoints, np.zeros(0, dtype=np.int64),
                            notes + ["the input is a point cloud: remeshing needs faces; only keypoints were predicted"])
    if len(keypoints) < 3:
        raise PdtError(f"only {len(keypoints)} keypoints: a mesh needs at least 3 (is the checkpoint trained?)")
    vertices, faces, inverse = weld(mesh.vertices, mesh.faces, 0.0)  # exact duplicates only
    if len(vertices) < len(mesh.vertices):
        notes.append(f"welded {len(mesh.vertices) - len(vertices)} vertices that duplicate another's position "
                     "(triangle soup or texture/normal seams)")
    if len(faces) == 0:
        raise PdtError("every face is degenerate (repeated vertices): nothing to remesh")
    locked = snap_to_vertices(keypoints, vertices)
    q = constrained_qem(vertices, faces, locked, target_faces=target_faces)
    extra = len(q.vertices) - len(q.locked)
    if extra:
        notes.append(f"{extra} unlocked vertices could not be collapsed without a fold-over or a topology change")
    first = np.empty(len(vertices), dtype=np.int64)  # welded vertex -> its first input vertex
    first[inverse[::-1]] = np.arange(len(inverse))[::-1]
    return RemeshResult(Mesh(q.vertices, q.faces), keypoints, first[locked], notes)
