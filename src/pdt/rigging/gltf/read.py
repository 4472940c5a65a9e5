"""Reading a skin from a glTF 2.0 file: mesh primitives, joints, weights and bind matrices."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.io import Mesh
from pdt.rigging.checks import normalise_rows
from pdt.rigging.gltf.container import GltfDocument, node_parents, scene_nodes, world_matrices
from pdt.rigging.rig import Rig


def read_gltf_skin(
    path: str | os.PathLike,
    weld: bool = True,
    weld_tol: float = 1e-5,
    rigid_parts: bool = True,
    align_skins: bool = False,
    frame: str = "bind",
) -> tuple[Mesh, Rig]:
    """Read the skinned character of a .glb/.gltf: its bind-pose mesh and its rig.

    Joints: the union of the joints of every skin used by a mesh node of the default scene, in
    order of first appearance (skin 0's order first); a joint's name is its node name (or
    `node<i>`), its position the translation of inverse(inverseBindMatrix) from the first skin
    listing it (the node's world transform when the skin has no inverseBindMatrices). Parent:
    the nearest ancestor node that is itself a joint, else -1 (artist rigs may have several
    roots; they are all kept as -1).

    Mesh: every triangle primitive of every skinned mesh node, concatenated in node order, with
    POSITION as stored: skinned vertices are already in bind space, so the node transforms (often
    a x100 scale) are NOT applied. With `rigid_parts`, mesh nodes without a skin that hang below a
    joint (horns, a gun in a fist) are added too, rigidly bound: placed by the joint's bind matrix
    times the node's transform relative to that joint, with weight 1 on that joint.
    With `align_skins`, primitives of a second skin whose inverse bind matrices differ from the
    reference ones are moved into the reference bind space by linear blend skinning
    (sum_j w_j inv(IBM_ref_j) IBM_s_j v); the default keeps them as stored, like the oracle files.
    With `weld`, vertices falling in the same cell of a grid of spacing `weld_tol` * (largest
    bounding-box side) are merged (key = round(v / spacing); merged vertices in the
    lexicographic order of their keys, at their first member's position, with mean weights),
    faces relabelled and faces that became degenerate dropped; this reproduces the `_bind.obj`
    oracle files exactly, vertex order included. `weld=False` keeps every stored vertex.

    frame: "bind" (the default) returns vertices and joints in bind space, as stored. "scene" moves
    both by the world transform of the first skinned mesh node, the frame in which `load_mesh`
    (trimesh) and so `pdt rig` see the file: files converted from FBX store their bind space Z-up and
    x100, with the turn to glTF's Y-up and the scale in the nodes above the mesh, so that in bind
    space most characters lie on their back or stand on their nose. `rig.meta["scene_transform"]`
    is that 4 x 4 matrix (the identity under "bind").

    Weights: JOINTS_n / WEIGHTS_n (every set present; normalised integer weights allowed) summed
    into a (V, J) matrix, rows renormalised to 1 (assimp-converted files store sums of 0.86-1).
    NaN weights, which real assets contain, count as 0; a vertex with nothing else keeps a zero
    row. `deforming` = the joint has some non-zero weight. `rig.meta` holds "source", "nodes"
    (the joint node indices), "skins" (the skins used) and "nan_weights" (vertices with NaN).

    Raises PdtError for a missing, truncated or malformed file, no skin, a skin joint index or
    accessor out of range, sparse accessors, non-triangle primitives, and non-finite values.
    """
    path = Path(path)
    doc = GltfDocument(path)
    nodes = doc.json.get("nodes", [])
    parent = node_parents(path, nodes)
    world = world_matrices(nodes, parent)
    in_scene = scene_nodes(doc, parent)
    skinned = [i for i in in_scene if "mesh" in nodes[i] and "skin" in nodes[i]]
    if not skinned:
        raise PdtError(f"{path}: no skinned mesh (no node with both a mesh and a skin)")
    skin_ids = list(dict.fromkeys(nodes[i]["skin"] for i in skinned))

    # --- joints: union over the used skins, bind matrices from the first skin listing each
    joint_nodes: list[int] = []
    bind: dict[int, np.ndarray] = {}
    skin_ibm: dict[int, np.ndarray] = {}
    for s in skin_ids:
        skin = doc.get("skins", s, "a mesh node")
        jn = skin.get("joints", [])
        if not jn:
            raise PdtError(f"{path}: skin {s} has no joints")
        for n in jn:
            if not isinstance(n, int) or not 0 <= n < len(nodes):
                raise PdtError(f"{path}: skin {s} lists joint node {n!r}, which does not exist")
        if "inverseBindMatrices" in skin:
            m = doc.accessor(skin["inverseBindMatrices"], f"skin {s} inverseBindMatrices")
            if m.shape != (len(jn), 16):
                raise PdtError(f"{path}: skin {s} inverseBindMatrices has {m.shape[0]} x {m.shape[1]} values for {len(jn)} joints")
            ibm = m.reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major storage
            if not np.isfinite(ibm).all():
                raise PdtError(f"{path}: skin {s} has non-finite inverse bind matrices")
            try:
                joint_bind = np.linalg.inv(ibm)
            except np.linalg.LinAlgError:
                raise PdtError(f"{path}: skin {s} has a singular inverse bind matrix") from None
        else:
            joint_bind = np.stack([world[n] for n in jn])
            ibm = np.linalg.inv(joint_bind)
        skin_ibm[s] = ibm
        for k, n in enumerate(jn):
            if n not in bind:
                bind[n] = joint_bind[k]
                joint_nodes.append(n)
    jindex = {n: k for k, n in enumerate(joint_nodes)}
    nj = len(joint_nodes)
    joints = np.array([bind[n][:3, 3] for n in joint_nodes])
    parents = np.full(nj, -1, dtype=np.int64)
    for k, n in enumerate(joint_nodes):
        a = int(parent[n])
        while a >= 0 and a not in jindex:
            a = int(parent[a])
        parents[k] = jindex[a] if a >= 0 else -1
    names = _unique_names([nodes[n].get("name") or f"node{n}" for n in joint_nodes])
    if frame not in ("bind", "scene"):
        raise ValueError(f"frame must be 'bind' or 'scene', got {frame!r}")
    scene = np.asarray(world[skinned[0]], dtype=np.float64) if frame == "scene" else np.eye(4)
    if not (np.isfinite(scene).all() and abs(np.linalg.det(scene[:3, :3])) > 1e-12):
        raise PdtError(f"{path}: the skinned mesh node has a singular or non-finite transform")

    # --- geometry
    verts, faces, wts = [], [], []
    offset = nan_weights = 0
    ref_bind = {n: np.linalg.inv(bind[n]) for n in joint_nodes} if align_skins else None
    for ni in skinned:
        s = nodes[ni]["skin"]
        jn = doc.json["skins"][s]["joints"]
        local_to_global = np.array([jindex[n] for n in jn])
        for pi, (v, f, prim) in enumerate(_primitives(doc, nodes[ni]["mesh"])):
            w = np.zeros((len(v), nj))
            sets = 0
            while f"JOINTS_{sets}" in prim["attributes"] and f"WEIGHTS_{sets}" in prim["attributes"]:
                what = f"mesh {nodes[ni]['mesh']} primitive {pi}"
                ji = doc.accessor(prim["attributes"][f"JOINTS_{sets}"], what + f" JOINTS_{sets}")
                wi = doc.accessor(prim["attributes"][f"WEIGHTS_{sets}"], what + f" WEIGHTS_{sets}")
                if ji.shape != (len(v), 4) or wi.shape != (len(v), 4):
                    raise PdtError(f"{path}: {what}: JOINTS_{sets}/WEIGHTS_{sets} do not have 4 values per vertex")
                bad_w = ~np.isfinite(wi)
                if bad_w.any():  # real assets have a few NaN weights (Quaternius Bee): count them as 0
                    nan_weights += int(bad_w.any(axis=1).sum())
                    wi = np.where(bad_w, 0.0, wi)
                if (wi < 0).any():
                    raise PdtError(f"{path}: {what}: WEIGHTS_{sets} has negative values")
                used = wi > 0
                if ((ji < 0) | (ji >= len(jn)))[used].any():
                    raise PdtError(f"{path}: {what}: JOINTS_{sets} index out of range for skin {s} with {len(jn)} joints")
                rows = np.broadcast_to(np.arange(len(v))[:, None], ji.shape)[used]
                np.add.at(w, (rows, local_to_global[ji[used]]), wi[used])
                sets += 1
            if sets == 0:
                raise PdtError(f"{path}: mesh {nodes[ni]['mesh']} primitive {pi} is skinned but has no JOINTS_0/WEIGHTS_0")
            w = normalise_rows(w)
            if align_skins:
                v = _to_reference_bind(v, w, local_to_global, skin_ibm[s], ref_bind, joint_nodes)
            verts.append(v)
            faces.append(f + offset)
            wts.append(w)
            offset += len(v)
    if rigid_parts:
        for ni in in_scene:
            if "mesh" not in nodes[ni] or "skin" in nodes[ni]:
                continue
            a = int(parent[ni])
            while a >= 0 and a not in jindex:
                a = int(parent[a])
            if a < 0:
                continue
            m = bind[a] @ np.linalg.inv(world[a]) @ world[ni]
            for v, f, _ in _primitives(doc, nodes[ni]["mesh"]):
                verts.append(v @ m[:3, :3].T + m[:3, 3])
                faces.append(f + offset)
                w = np.zeros((len(v), nj))
                w[:, jindex[a]] = 1.0
                wts.append(w)
                offset += len(v)
    vertices = np.concatenate(verts)
    tris = np.concatenate(faces) if faces else np.zeros((0, 3), dtype=np.int64)
    weights = np.concatenate(wts)
    if not np.isfinite(vertices).all():
        raise PdtError(f"{path}: the skinned mesh has NaN or infinite vertex positions")
    if len(tris) == 0:
        raise PdtError(f"{path}: the skinned mesh has no triangles")
    if weld:
        vertices, tris, weights = _weld(vertices, tris, weights, weld_tol)
    if frame == "scene":
        vertices = vertices @ scene[:3, :3].T + scene[:3, 3]
        joints = joints @ scene[:3, :3].T + scene[:3, 3]
        if np.linalg.det(scene[:3, :3]) < 0:  # a mirroring transform: keep the faces facing out
            tris = tris[:, ::-1].copy()
    rig = Rig(names, joints, parents, (weights > 0).any(axis=0), weights,
              meta={"source": str(path), "nodes": joint_nodes, "skins": skin_ids, "nan_weights": nan_weights,
                    "scene_transform": scene.tolist()})
    return Mesh(vertices, tris), rig


def _primitives(doc: GltfDocument, mesh_index: int):
    """Yield (positions (V, 3) float64, triangles (F, 3) int64, primitive) of a mesh's primitives."""
    mesh = doc.get("meshes", mesh_index, "a node")
    for pi, prim in enumerate(mesh.get("primitives", [])):
        what = f"mesh {mesh_index} primitive {pi}"
        mode = prim.get("mode", 4)
        if mode != 4:
            raise PdtError(f"{doc.path}: {what} has mode {mode}; only triangle lists (mode 4) are supported")
        if "POSITION" not in prim.get("attributes", {}):
            raise PdtError(f"{doc.path}: {what} has no POSITION")
        if "KHR_draco_mesh_compression" in prim.get("extensions", {}):
            raise PdtError(f"{doc.path}: {what} is Draco-compressed, which is not supported")
        v = doc.accessor(prim["attributes"]["POSITION"], what + " POSITION")
        if v.shape[1] != 3:
            raise PdtError(f"{doc.path}: {what} POSITION is not VEC3")
        if "indices" in prim:
            idx = doc.accessor(prim["indices"], what + " indices").reshape(-1)
        else:
            idx = np.arange(len(v), dtype=np.int64)
        if len(idx) % 3:
            raise PdtError(f"{doc.path}: {what} has {len(idx)} indices, not a multiple of 3")
        if len(idx) and (idx.min() < 0 or idx.max() >= len(v)):
            raise PdtError(f"{doc.path}: {what} index {int(idx.max())} out of range for {len(v)} vertices")
        yield v, idx.reshape(-1, 3), prim


def _to_reference_bind(v, w, local_to_global, ibm_s, ref_inv_bind, joint_nodes):
    """Linear-blend-skin vertices of skin s into the reference bind space."""
    out = np.zeros_like(v)
    vh = np.c_[v, np.ones(len(v))]
    for k, g in enumerate(local_to_global):
        col = w[:, g]
        if not col.any():
            continue
        m = np.linalg.inv(ref_inv_bind[joint_nodes[g]]) @ ibm_s[k]
        out += col[:, None] * (vh @ m.T)[:, :3]
    unweighted = w.sum(axis=1) == 0
    out[unweighted] = v[unweighted]
    return out


def _unique_names(names: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for n in names:
        base, k = n, seen.get(n, 0)
        while n in seen:
            k += 1
            n = f"{base}.{k}"
        seen[base] = k
        seen[n] = 0
        out.append(n)
    return out


def _weld(vertices, faces, weights, rel_tol):
    """Merge vertices that fall in the same cell of a grid of spacing rel_tol * extent.

    Keys are round(v / spacing); merged vertices come in the lexicographic order of their keys
    (np.unique), at the position of their first member, with mean weights. This reproduces the
    oracle `_bind.obj` files exactly (a connected-components weld gives the same counts on all
    but one character, in another order).
    """
    extent = float(np.ptp(vertices, axis=0).max()) if len(vertices) else 0.0
    if extent <= 0 or rel_tol <= 0:
        return vertices, faces, weights
    key = np.round(vertices / (rel_tol * extent)).astype(np.int64)
    _, first, labels = np.unique(key, axis=0, return_index=True, return_inverse=True)
    labels = labels.reshape(-1)
    k = len(first)
    w = np.zeros((k, weights.shape[1]))
    np.add.at(w, labels, weights)
    w = normalise_rows(w)
    f = labels[faces]
    good = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return vertices[first], f[good], w
