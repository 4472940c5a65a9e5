"""Constrained QEM decimation (Garland & Heckbert 1997) with locked vertices, through OpenMesh.

OpenMesh's decimater collapses halfedges onto existing vertices, ranked by the quadric error, and
never removes a locked vertex; a normal-flipping module rejects collapses that turn a face by more
than `max_normal_deviation` degrees (no fold-overs). Output vertices are therefore a subset of the
input vertices, and every locked vertex survives at exactly its input position.

`constrained_qem` collapses every unlocked vertex it can (the paper's remeshing step: predicted
keypoints snapped to input vertices are locked, everything else goes); collapses that the normal
test refuses are retried with looser bounds (`relax`), so that as few unlocked vertices as possible
remain. `qem` is the unconstrained baseline, to a face count.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pdt.errors import PdtError


@dataclass
class QEMResult:
    vertices: np.ndarray  # (V', 3) float64, a subset of the input vertices
    faces: np.ndarray  # (F', 3) int64
    source_index: np.ndarray  # (V',) index of each output vertex in the input
    locked: np.ndarray  # (K,) output indices of the locked input vertices, in the order given


# The vertex offset OpenMesh decimates with, as a share of the extent (see _one_pass). On the remesh
# profile's 125,184-face input (flat parts split at exact edge midpoints), with its 97 keypoints locked
# and a tolerance of 0.6% of the diagonal: exact positions left 286 input vertices beyond the tolerance,
# up to 2.05 times it, and 1181 output vertices; an offset of 1e-9 to 1e-6 of the extent left none
# beyond it (at most 0.9995 times) and 536-548 vertices (tests/geometry/test_qem.py).
JITTER = 1e-8


def _openmesh():
    try:
        import openmesh
    except ImportError:  # declared as a dependency; a broken install gets a clear line
        raise PdtError("constrained QEM needs the openmesh package: pip install openmesh") from None
    return openmesh


def _check(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise PdtError(f"QEM needs (V, 3) vertices, got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise PdtError("QEM needs a triangle mesh with faces; got none")
    if not np.all(np.isfinite(v)):
        raise PdtError("QEM: vertex coordinates must be finite")
    if f.min() < 0 or f.max() >= len(v):
        raise PdtError("QEM: face indices out of range")
    return v, f


def _one_pass(om, vertices, faces, locked_idx, target_vertices, target_faces, deviation, tolerance=None):
    """One decimation on a fresh OpenMesh mesh (a second decimater on the same mesh crashes OpenMesh).
    tolerance: refuse collapses that leave a removed vertex farther than this from the surface
    (OpenMesh's Hausdorff module).

    OpenMesh sees the vertices moved by a seeded random offset of JITTER times the extent, and the
    output takes its positions from the input by index, so they are exact. The offset breaks exact
    degeneracies (collinear and coplanar vertices, as on subdivided or voxel-aligned flat parts):
    with them, OpenMesh's Hausdorff module has let removed vertices end up 60 times its tolerance
    away, and more vertices stayed (see JITTER)."""
    scale = float(np.ptp(vertices, axis=0).max()) if len(vertices) else 0.0
    moved = vertices + np.random.default_rng(0).uniform(-1.0, 1.0, vertices.shape) * (JITTER * scale)
    mesh = om.TriMesh(moved, faces)
    mesh.set_vertex_property_array("src", np.arange(mesh.n_vertices(), dtype=np.float64))
    mesh.request_face_normals()
    mesh.update_face_normals()
    for i in locked_idx:
        mesh.set_locked(mesh.vertex_handle(int(i)), True)
    dec = om.TriMeshDecimater(mesh)
    hq = om.TriMeshModQuadricHandle()
    dec.add(hq)
    dec.module(hq).unset_max_err()
    hn = om.TriMeshModNormalFlippingHandle()
    dec.add(hn)
    dec.module(hn).set_max_normal_deviation(float(deviation))
    if tolerance is not None and np.isfinite(tolerance):
        hh = om.TriMeshModHausdorffHandle()
        dec.add(hh)
        dec.module(hh).set_tolerance(float(tolerance))
    dec.initialize()
    if target_faces is not None:
        dec.decimate_to_faces(0, int(target_faces))
    else:
        dec.decimate_to(int(target_vertices))
    mesh.garbage_collection()  # renumbers (not order-preserving): the "src" property keeps the input index
    src = np.asarray(mesh.vertex_property_array("src")).reshape(-1).round().astype(np.int64)
    out_v = vertices[src]  # the exact input positions, not the jittered ones OpenMesh worked on
    out_f = np.asarray(mesh.face_vertex_indices(), dtype=np.int64).reshape(-1, 3)
    return out_v, out_f, src


def split_non_manifold(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Give every edge-manifold patch its own copies of its vertices.

    Faces are connected across edges that exactly two faces share, in opposite directions (consistently
    oriented); each connected patch gets its
    own copy of the vertices it uses, so that OpenMesh (which refuses faces that would make an edge
    or vertex non-manifold) accepts every face. Returns (vertices (V2, 3), faces (F, 3), copy_of (V2,)),
    copy_of[i] being the input vertex that copy i duplicates.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nf = len(faces)
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    e = np.sort(directed, axis=1)
    forward = directed[:, 0] < directed[:, 1]
    face_of = np.repeat(np.arange(nf), 3)
    _, inv, counts = np.unique(e, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    two = counts[inv] == 2
    order = np.argsort(inv[two], kind="stable")
    pairs = face_of[two][order].reshape(-1, 2)
    # join only across an edge that the two faces use in opposite directions (consistent orientation):
    # OpenMesh refuses a face whose halfedge is taken already
    opposite = forward[two][order].reshape(-1, 2)
    pairs = pairs[opposite[:, 0] != opposite[:, 1]]
    adj = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(nf, nf))
    _, patch = connected_components(adj, directed=False)
    keys = patch[:, None].astype(np.int64) * (faces.max() + 1) + faces  # (patch, vertex) pairs
    uniq, new_faces = np.unique(keys.ravel(), return_inverse=True)
    copy_of = uniq % (faces.max() + 1)
    return vertices[copy_of], new_faces.reshape(-1, 3).astype(faces.dtype), copy_of


def _decimate(vertices, faces, locked_idx, target_vertices, target_faces, normal_deviations, tolerance=None):
    om = _openmesh()
    v, f, src = split_non_manifold(vertices, faces)
    is_locked = np.isin(src, np.asarray(locked_idx, dtype=np.int64))
    # faces OpenMesh still refuses (a patch that touches itself at a vertex) are kept as they are, with
    # their vertices locked, and put back after the decimation: dropping them would lose their part
    refused = _refused_faces(om, v, f)
    kept_aside = f[refused]
    kept_aside = kept_aside[(kept_aside[:, 0] != kept_aside[:, 1]) & (kept_aside[:, 1] != kept_aside[:, 2])
                            & (kept_aside[:, 0] != kept_aside[:, 2])]
    is_locked[np.unique(kept_aside)] = True
    f = f[~refused]
    target_vertices = target_vertices + int(is_locked.sum()) - len(np.unique(src[is_locked]))  # locked copies
    orig = np.arange(len(v))
    for deviation in normal_deviations:
        v, f, keep = _one_pass(om, v, f.astype(np.int32), np.flatnonzero(is_locked), target_vertices,
                               target_faces, deviation, tolerance)
        src, is_locked, orig = src[keep], is_locked[keep], orig[keep]
        done = len(f) <= target_faces if target_faces is not None else len(v) <= target_vertices
        if done:
            break
    if len(kept_aside):
        where = np.full(int(orig.max(initial=-1)) + 1 if len(orig) else 0, -1, dtype=np.int64)
        where[orig] = np.arange(len(orig))
        back = np.where(kept_aside < len(where), where[np.minimum(kept_aside, len(where) - 1)], -1)
        f = np.concatenate([f.reshape(-1, 3), back[(back >= 0).all(axis=1)]]).astype(np.int64)
    # weld the patch copies back together: one output vertex per surviving input vertex
    src_unique, first, remap = np.unique(src, return_index=True, return_inverse=True)
    return v[first], remap.reshape(-1)[f], src_unique


def _refused_faces(om, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: the faces OpenMesh does not add (it prints a complaint for each)."""
    mesh = om.TriMesh(vertices, faces.astype(np.int32))
    if mesh.n_faces() == len(faces):
        return np.zeros(len(faces), dtype=bool)
    got = np.sort(np.asarray(mesh.face_vertex_indices(), dtype=np.int64).reshape(-1, 3), axis=1)
    key = lambda a: a[:, 0] * (len(vertices) + 1) ** 2 + a[:, 1] * (len(vertices) + 1) + a[:, 2]  # noqa: E731
    return ~np.isin(key(np.sort(faces.astype(np.int64), axis=1)), key(got))


def constrained_qem(vertices: np.ndarray, faces: np.ndarray, locked: np.ndarray, *, target_faces: int | None = None,
                    max_normal_deviation: float = 60.0, relax: tuple[float, ...] = (90.0, 150.0),
                    tolerance: float | None = None) -> QEMResult:
    """Decimate keeping the `locked` (K,) input vertex indices; stop when only locked vertices are left
    (or at `target_faces`, or when every remaining collapse would leave a removed vertex farther than
    `tolerance` from the surface). vertices (V, 3), faces (F, 3)."""
    v, f = _check(vertices, faces)
    locked = np.unique(np.asarray(locked, dtype=np.int64))
    if len(locked) and (locked.min() < 0 or locked.max() >= len(v)):
        raise PdtError("QEM: locked vertex index out of range")
    used = np.zeros(len(v), dtype=bool)
    used[f.ravel()] = True
    target_v = int(np.count_nonzero(used[locked])) if len(locked) else 3
    out_v, out_f, src = _decimate(v, f, locked, target_v, target_faces, (max_normal_deviation, *relax), tolerance)
    where = {int(s): k for k, s in enumerate(src)}
    missing = [int(i) for i in locked if used[i] and int(i) not in where]
    if missing:  # cannot happen with OpenMesh's locks; a loud failure if it ever does
        raise PdtError(f"QEM removed {len(missing)} locked vertices")
    order = np.asarray(locked if locked.ndim else [], dtype=np.int64)
    return QEMResult(out_v, out_f, src, np.array([where[int(i)] for i in order if used[i]], dtype=np.int64))


def qem(vertices: np.ndarray, faces: np.ndarray, target_faces: int, max_normal_deviation: float = 60.0) -> QEMResult:
    """Unconstrained QEM to at most `target_faces` faces (the plain-QEM baseline)."""
    v, f = _check(vertices, faces)
    out_v, out_f, src = _decimate(v, f, [], 3, max(int(target_faces), 1), (max_normal_deviation,))
    return QEMResult(out_v, out_f, src, np.zeros(0, dtype=np.int64))
