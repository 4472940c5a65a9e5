"""Writing a skinned mesh as GLB (four influences per vertex, normals, one skin)."""
from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.io import atomic_write
from pdt.rigging.checks import checked_weights, cycle_member
from pdt.rigging.gltf.container import CHUNK_BIN, CHUNK_JSON, GLB_MAGIC
from pdt.rigging.rig import Rig


def write_glb(
    path: str | os.PathLike,
    vertices: np.ndarray,
    faces: np.ndarray,
    rig: Rig,
    normals: bool = True,
) -> Path:
    """Write a skinned mesh and its armature as a binary glTF 2.0 (.glb), atomically.

    Layout: node 0 "Armature" (identity) holds the joint roots; nodes 1..J are the joints
    (name = joint name, translation = joint - parent joint, identity rotation, so every joint's
    world bind matrix is a pure translation); node J+1 holds the mesh and references the skin.
    The scene's roots are the armature and the mesh node: a skinned mesh node is a root of its
    own, as the glTF spec asks (its transform and its parents' are ignored, the joints place
    it; the Khronos validator warns NODE_SKINNED_MESH_NON_ROOT otherwise). The skin lists the
    joint nodes in rig order, with inverseBindMatrices = inverse(world bind matrix); its
    `skeleton` is the root joint when the rig has one root and omitted otherwise (several
    roots are written as they are, no fake joint added).
    The mesh has POSITION (float32, with min/max), NORMAL (area-weighted vertex normals,
    unless `normals` is False), JOINTS_0 (UNSIGNED_SHORT) and WEIGHTS_0 (FLOAT) with each
    vertex's 4 largest weights renormalised to sum 1, and uint32 indices. Chunks and buffer
    views are 4-byte aligned.

    `rig.weights` must be (V, J) for the V vertices; a vertex without any weight is bound to
    its nearest joint with weight 1.
    """
    path = Path(path)
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise PdtError(f"{path}: vertices must be a non-empty (V, 3) array, got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise PdtError(f"{path}: faces must be a non-empty (F, 3) array, got {f.shape}")
    if not np.isfinite(v).all():
        raise PdtError(f"{path}: refusing to write NaN or infinite vertices")
    if f.min() < 0 or f.max() >= len(v):
        raise PdtError(f"{path}: face indices out of range for {len(v)} vertices")
    nj = len(rig.names)
    if nj == 0:
        raise PdtError(f"{path}: the rig has no joints")
    if nj > 65535:
        raise PdtError(f"{path}: {nj} joints do not fit UNSIGNED_SHORT joint indices")
    if rig.weights is None:
        raise PdtError(f"{path}: the rig has no skin weights; a skinned glTF needs them")
    if rig.weights.shape[0] != len(v):
        raise PdtError(f"{path}: the rig has weights for {rig.weights.shape[0]} vertices, the mesh has {len(v)}")
    if cycle_member(rig.parents) is not None or not (rig.parents < 0).any():
        raise PdtError(f"{path}: the rig's hierarchy has a cycle")
    joint_idx, joint_w = _top4(v, rig.joints, checked_weights(path, rig))

    roots = [int(r) for r in np.flatnonzero(rig.parents < 0)]
    mesh_node = nj + 1
    nodes = [{"name": "Armature", "children": [r + 1 for r in roots]}]
    for k in range(nj):
        p = int(rig.parents[k])
        t = rig.joints[k] - (rig.joints[p] if p >= 0 else 0.0)
        node = {"name": rig.names[k], "translation": [float(x) for x in t]}
        kids = [int(c) + 1 for c in np.flatnonzero(rig.parents == k)]
        if kids:
            node["children"] = kids
        nodes.append(node)
    nodes.append({"name": "Mesh", "mesh": 0, "skin": 0})

    ibm = np.tile(np.eye(4), (nj, 1, 1))
    ibm[:, :3, 3] = -rig.joints
    pos32 = v.astype(np.float32)
    blobs = [
        ("POSITION", pos32, 5126, "VEC3", 34962),
        ("NORMAL", _vertex_normals(v, f).astype(np.float32), 5126, "VEC3", 34962) if normals else None,
        ("JOINTS_0", joint_idx.astype("<u2"), 5123, "VEC4", 34962),
        ("WEIGHTS_0", joint_w.astype("<f4"), 5126, "VEC4", 34962),
        ("indices", f.astype("<u4").reshape(-1, 1), 5125, "SCALAR", 34963),
        ("ibm", ibm.transpose(0, 2, 1).reshape(nj, 16).astype("<f4"), 5126, "MAT4", None),
    ]
    bin_parts, views, accessors, attrs = [], [], [], {}
    offset = 0
    for item in blobs:
        if item is None:
            continue
        key, arr, ctype, typ, target = item
        data = np.ascontiguousarray(arr).tobytes()
        view = {"buffer": 0, "byteOffset": offset, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        views.append(view)
        acc = {"bufferView": len(views) - 1, "componentType": ctype, "count": int(arr.shape[0]), "type": typ}
        if key == "POSITION":
            acc["min"] = [float(x) for x in pos32.min(axis=0)]
            acc["max"] = [float(x) for x in pos32.max(axis=0)]
        accessors.append(acc)
        attrs[key] = len(accessors) - 1
        pad = (-len(data)) % 4
        bin_parts.append(data + b"\0" * pad)
        offset += len(data) + pad
    binary = b"".join(bin_parts)
    skin = {"joints": list(range(1, nj + 1)), "inverseBindMatrices": attrs["ibm"]}
    if len(roots) == 1:
        skin["skeleton"] = roots[0] + 1
    prim_attrs = {k: attrs[k] for k in ("POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0") if k in attrs}
    doc = {
        "asset": {"version": "2.0", "generator": "pdt"},
        "scene": 0,
        "scenes": [{"nodes": [0, mesh_node]}],
        "nodes": nodes,
        "meshes": [{"name": "Mesh", "primitives": [{"attributes": prim_attrs, "indices": attrs["indices"], "mode": 4}]}],
        "skins": [skin],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(binary)}],
    }
    js = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    js += b" " * ((-len(js)) % 4)
    total = 12 + 8 + len(js) + 8 + len(binary)
    out = b"".join([
        struct.pack("<4sII", GLB_MAGIC, 2, total),
        struct.pack("<II", len(js), CHUNK_JSON), js,
        struct.pack("<II", len(binary), CHUNK_BIN), binary,
    ])
    return atomic_write(path, lambda tmp: tmp.write_bytes(out))


def _top4(vertices: np.ndarray, joints: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each vertex's 4 largest weights (indices (V, 4), weights (V, 4) summing to 1)."""
    v, j = weights.shape
    w = weights
    if j < 4:
        w = np.pad(w, ((0, 0), (0, 4 - j)))
    idx = np.argsort(-w, axis=1, kind="stable")[:, :4]
    top = np.take_along_axis(w, idx, axis=1)
    s = top.sum(axis=1)
    empty = s <= 0
    if empty.any():  # bind weightless vertices to their nearest joint
        from scipy.spatial import cKDTree

        _, near = cKDTree(joints).query(vertices[empty])
        idx[empty] = 0
        idx[empty, 0] = near
        top[empty] = 0.0
        top[empty, 0] = 1.0
        s = top.sum(axis=1)
    top = top / s[:, None]
    idx = np.where(top > 0, idx, 0)  # unused slots: joint 0, weight 0
    return idx, top


def _vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # area-weighted
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    length = np.linalg.norm(n, axis=1)
    bad = length <= 1e-30
    n[bad] = (0.0, 0.0, 1.0)
    length[bad] = 1.0
    return n / length[:, None]
