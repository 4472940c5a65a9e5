"""glTF 2.0 skins: read (`read_gltf_skin`), write (`write_glb`) and validate (`validate_glb`).

Every reader checks what it reads and raises `PdtError` (one line, naming the file and the
problem) for a file it cannot use; the writer goes through `atomic_write`.

glTF is parsed here by hand (JSON chunk + BIN chunk, accessors, node graph) rather than via
trimesh: trimesh 5.2 loads a skinned .glb as plain geometry (one per primitive, node
transforms applied) and exposes neither the skins, the inverse bind matrices nor the
JOINTS_0 / WEIGHTS_0 attributes; pygltflib is not a dependency and would only give us the
JSON, not typed arrays. The subset we need (GLB and .gltf with data-uri or external buffers,
strided accessors, normalised integer weights, TRS/matrix nodes) is small; sparse accessors
and compressed geometry (Draco, meshopt) are rejected with a clear error.
"""

from __future__ import annotations

import base64
import json
import os
import struct
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.io import Mesh, atomic_write, read_input_bytes
from pdt.rigging.io import _checked_weights, _cycle_member, _normalise_rows
from pdt.rigging.rig import Rig

__all__ = ["read_gltf_skin", "write_glb", "validate_glb"]


# =============================================================================================
# glTF 2.0: parsing

_GLB_MAGIC = b"glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_COMPONENT = {5120: "i1", 5121: "u1", 5122: "i2", 5123: "u2", 5125: "u4", 5126: "f4"}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_UNSUPPORTED_EXTENSIONS = {"KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression"}
_NORM_DIV = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


class _Gltf:
    """A parsed glTF document: the JSON plus its buffers, with typed accessor reads."""

    def __init__(self, path: Path):
        self.path = path
        data = read_input_bytes(path)
        bin_chunk = None
        if data[:4] == _GLB_MAGIC:
            self.json, bin_chunk = _split_glb(path, data)
        else:
            try:
                self.json = json.loads(data.decode("utf-8"))
            except (UnicodeDecodeError, ValueError) as exc:
                raise PdtError(f"{path}: neither a GLB (no glTF magic) nor glTF JSON ({exc})") from None
        if not isinstance(self.json, dict):
            raise PdtError(f"{path}: the glTF JSON is not an object")
        version = str(self.json.get("asset", {}).get("version", ""))
        if not version.startswith("2"):
            raise PdtError(f"{path}: glTF version {version or '(missing)'} is not 2.x")
        required = set(self.json.get("extensionsRequired", [])) & _UNSUPPORTED_EXTENSIONS
        if required:  # compressed geometry; material extensions do not matter here
            raise PdtError(f"{path}: requires unsupported glTF extensions {sorted(required)}")
        self.buffers = [self._load_buffer(i, b, bin_chunk) for i, b in enumerate(self.json.get("buffers", []))]
        self._cache: dict[int, np.ndarray] = {}

    def _load_buffer(self, i: int, buf: dict, bin_chunk: bytes | None) -> bytes:
        uri = buf.get("uri")
        if uri is None:
            if bin_chunk is None:
                raise PdtError(f"{self.path}: buffer {i} has no uri and the file has no BIN chunk")
            blob = bin_chunk
        elif uri.startswith("data:"):
            try:
                blob = base64.b64decode(uri.split(",", 1)[1])
            except (IndexError, ValueError):
                raise PdtError(f"{self.path}: buffer {i} has a malformed data uri") from None
        else:
            from urllib.parse import unquote

            file = self.path.parent / unquote(uri)
            if not file.is_file():
                raise PdtError(f"{self.path}: buffer {i} file {file} not found")
            blob = file.read_bytes()
        n = int(buf.get("byteLength", -1))
        if n < 0 or n > len(blob):
            raise PdtError(f"{self.path}: buffer {i} declares {n} bytes but holds {len(blob)}")
        return blob[:n]

    def get(self, key: str, i, what: str) -> dict:
        items = self.json.get(key, [])
        if not isinstance(i, int) or not 0 <= i < len(items):
            raise PdtError(f"{self.path}: {what} refers to {key}[{i}], which does not exist ({len(items)} {key})")
        return items[i]

    def accessor(self, i: int, what: str = "accessor") -> np.ndarray:
        """Accessor `i` as a (count, ncomp) array: float64 for floats and normalised ints,
        int64 for plain integers."""
        if i in self._cache:
            return self._cache[i]
        a = self.get("accessors", i, what)
        where = f"{self.path}: accessor {i} ({what})"
        if "sparse" in a:
            raise PdtError(f"{where}: sparse accessors are not supported")
        ct, typ = a.get("componentType"), a.get("type")
        if ct not in _COMPONENT or typ not in _NCOMP:
            raise PdtError(f"{where}: bad componentType {ct!r} or type {typ!r}")
        dt = np.dtype(_COMPONENT[ct]).newbyteorder("<")
        n = _NCOMP[typ]
        count = a.get("count", 0)
        if not isinstance(count, int) or count < 0:
            raise PdtError(f"{where}: bad count {count!r}")
        if "bufferView" not in a:
            arr = np.zeros((count, n), dtype=dt)
        else:
            bv = self.get("bufferViews", a["bufferView"], f"accessor {i}")
            buf = self.buffers[bv.get("buffer", 0)] if 0 <= bv.get("buffer", 0) < len(self.buffers) else None
            if buf is None:
                raise PdtError(f"{where}: its buffer view names a missing buffer")
            view_off, view_len = bv.get("byteOffset", 0), bv.get("byteLength", 0)
            if view_off + view_len > len(buf):
                raise PdtError(f"{where}: buffer view runs past the end of its buffer")
            elem = dt.itemsize * n
            stride = bv.get("byteStride") or elem
            off = a.get("byteOffset", 0)
            if count and off + stride * (count - 1) + elem > view_len:
                raise PdtError(f"{where}: {count} elements run past the end of buffer view {a['bufferView']}")
            arr = np.ndarray((count, n), dtype=dt, buffer=buf, offset=view_off + off, strides=(stride, dt.itemsize))
        if a.get("normalized") and ct in _NORM_DIV:
            out = np.maximum(arr.astype(np.float64) / _NORM_DIV[ct], -1.0)
        elif ct == 5126:
            out = arr.astype(np.float64)
        else:
            out = arr.astype(np.int64)
        self._cache[i] = out
        return out


def _split_glb(path: Path, data: bytes) -> tuple[dict, bytes | None]:
    if len(data) < 20:
        raise PdtError(f"{path}: GLB file is truncated ({len(data)} bytes)")
    _, version, length = struct.unpack_from("<4sII", data, 0)
    if version != 2:
        raise PdtError(f"{path}: GLB container version {version}, expected 2")
    if length > len(data):
        raise PdtError(f"{path}: GLB header says {length} bytes, the file has {len(data)} (truncated)")
    pos, js, binary = 12, None, None
    while pos + 8 <= length:
        clen, ctype = struct.unpack_from("<II", data, pos)
        body = data[pos + 8 : pos + 8 + clen]
        if pos + 8 + clen > length:
            raise PdtError(f"{path}: GLB chunk at byte {pos} runs past the end of the file (truncated)")
        if js is None:
            if ctype != _CHUNK_JSON:
                raise PdtError(f"{path}: the first GLB chunk is not JSON")
            try:
                js = json.loads(body.decode("utf-8"))
            except (UnicodeDecodeError, ValueError) as exc:
                raise PdtError(f"{path}: the GLB JSON chunk does not parse ({exc})") from None
        elif ctype == _CHUNK_BIN and binary is None:
            binary = body
        pos += 8 + clen
    if js is None:
        raise PdtError(f"{path}: GLB has no JSON chunk")
    return js, binary


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = (float(c) for c in q)
    n = x * x + y * y + z * z + w * w
    s = 2.0 / n if n > 0 else 0.0
    return np.array([
        [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
    ])


def _local_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
    m = np.eye(4)
    m[:3, :3] = _quat_matrix(node.get("rotation", [0, 0, 0, 1])) * np.asarray(node.get("scale", [1, 1, 1]), float)
    m[:3, 3] = node.get("translation", [0, 0, 0])
    return m


def _node_parents(path: Path, nodes: list) -> np.ndarray:
    parent = np.full(len(nodes), -1, dtype=np.int64)
    for i, n in enumerate(nodes):
        for c in n.get("children", []):
            if not isinstance(c, int) or not 0 <= c < len(nodes):
                raise PdtError(f"{path}: node {i} has a child {c!r} that does not exist")
            if parent[c] >= 0:
                raise PdtError(f"{path}: node {c} has two parents ({parent[c]} and {i})")
            parent[c] = i
    cyc = _cycle_member(parent)
    if cyc is not None:
        raise PdtError(f"{path}: the node hierarchy has a cycle through node {cyc}")
    return parent


def _world_matrices(nodes: list, parent: np.ndarray) -> list[np.ndarray]:
    world: list[np.ndarray | None] = [None] * len(nodes)

    def get(i: int) -> np.ndarray:
        chain = []
        while i >= 0 and world[i] is None:
            chain.append(i)
            i = int(parent[i])
        m = np.eye(4) if i < 0 else world[i]
        for k in reversed(chain):
            m = m @ _local_matrix(nodes[k])
            world[k] = m
        return m

    return [get(i) for i in range(len(nodes))]


def _scene_nodes(doc: _Gltf, parent: np.ndarray) -> list[int]:
    """Nodes of the default scene (all nodes when the file has no scenes), in index order."""
    nodes = doc.json.get("nodes", [])
    scenes = doc.json.get("scenes")
    if not scenes:
        return list(range(len(nodes)))
    scene = doc.get("scenes", doc.json.get("scene", 0), "the default scene")
    inside = np.zeros(len(nodes), dtype=bool)
    inside[[r for r in scene.get("nodes", []) if isinstance(r, int) and 0 <= r < len(nodes)]] = True
    for i in range(len(nodes)):  # a node is in the scene when some ancestor is a scene root
        k = i
        while k >= 0 and not inside[k]:
            k = int(parent[k])
        if k >= 0:
            inside[i] = True
    return [int(i) for i in np.flatnonzero(inside)]


# =============================================================================================
# glTF 2.0: reading a skin


def read_gltf_skin(
    path: str | os.PathLike,
    weld: bool = True,
    weld_tol: float = 1e-5,
    rigid_parts: bool = True,
    align_skins: bool = False,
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

    Weights: JOINTS_n / WEIGHTS_n (every set present; normalised integer weights allowed) summed
    into a (V, J) matrix, rows renormalised to 1 (assimp-converted files store sums of 0.86-1).
    NaN weights, which real assets contain, count as 0; a vertex with nothing else keeps a zero
    row. `deforming` = the joint has some non-zero weight. `rig.meta` holds "source", "nodes"
    (the joint node indices), "skins" (the skins used) and "nan_weights" (vertices with NaN).

    Raises PdtError for a missing, truncated or malformed file, no skin, a skin joint index or
    accessor out of range, sparse accessors, non-triangle primitives, and non-finite values.
    """
    path = Path(path)
    doc = _Gltf(path)
    nodes = doc.json.get("nodes", [])
    parent = _node_parents(path, nodes)
    world = _world_matrices(nodes, parent)
    in_scene = _scene_nodes(doc, parent)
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
            w = _normalise_rows(w)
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
    rig = Rig(names, joints, parents, (weights > 0).any(axis=0), weights,
              meta={"source": str(path), "nodes": joint_nodes, "skins": skin_ids, "nan_weights": nan_weights})
    return Mesh(vertices, tris), rig


def _primitives(doc: _Gltf, mesh_index: int):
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
    w = _normalise_rows(w)
    f = labels[faces]
    good = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return vertices[first], f[good], w


# =============================================================================================
# glTF 2.0: writing a skinned mesh


def write_glb(
    path: str | os.PathLike,
    vertices: np.ndarray,
    faces: np.ndarray,
    rig: Rig,
    normals: bool = True,
) -> Path:
    """Write a skinned mesh and its armature as a binary glTF 2.0 (.glb), atomically.

    Layout: node 0 "Armature" (identity) holds the joint roots and the mesh node; nodes 1..J
    are the joints (name = joint name, translation = joint - parent joint, identity rotation,
    so every joint's world bind matrix is a pure translation); node J+1 holds the mesh and
    references the skin. The skin lists the joint nodes in rig order, with inverseBindMatrices
    = inverse(world bind matrix); its `skeleton` is the root joint when the rig has one root
    and omitted otherwise (several roots are written as they are, no fake joint added).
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
    if _cycle_member(rig.parents) is not None or not (rig.parents < 0).any():
        raise PdtError(f"{path}: the rig's hierarchy has a cycle")
    joint_idx, joint_w = _top4(v, rig.joints, _checked_weights(path, rig))

    roots = [int(r) for r in np.flatnonzero(rig.parents < 0)]
    mesh_node = nj + 1
    nodes = [{"name": "Armature", "children": [r + 1 for r in roots] + [mesh_node]}]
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
        "scenes": [{"nodes": [0]}],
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
        struct.pack("<4sII", _GLB_MAGIC, 2, total),
        struct.pack("<II", len(js), _CHUNK_JSON), js,
        struct.pack("<II", len(binary), _CHUNK_BIN), binary,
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


# =============================================================================================
# glTF 2.0: validation


def validate_glb(path: str | os.PathLike, strict_bind: bool = True) -> list[str]:
    """Check a .glb's structure; return a list of problems (empty = valid).

    Checks: GLB header (magic, version 2, length = file size), chunk headers, lengths and
    4-byte alignment (JSON first, BIN second), JSON parse, asset version; buffers and buffer
    views within bounds; accessors (component type, type, count, offset alignment, elements
    within their view, no sparse); POSITION min/max present and matching; mesh primitives
    (attribute types, equal counts, triangle indices in range); nodes (indices, one parent
    each, no cycles); skins (joint nodes, inverseBindMatrices MAT4 float with one matrix per
    joint); JOINTS_n < joint count of the node's skin, WEIGHTS_n summing to 1 within 1e-3;
    and inverse bind matrices inverting the joints' world transforms in the file's default
    pose: world(joint) @ IBM = identity, as write_glb writes, or with `strict_bind=False` the
    same matrix for every joint (bind pose = default pose, mesh in any frame). glTF itself does
    not require either; artist files (x100 mesh scale, animated default pose) fail the strict
    check, and assimp-converted ones also have weights that do not sum to 1.
    """
    path = Path(path)
    problems: list[str] = []
    if not path.is_file():
        return [f"{path}: file not found"]
    data = path.read_bytes()
    if len(data) < 12:
        return [f"header: file has {len(data)} bytes, a GLB header needs 12"]
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != _GLB_MAGIC:
        return [f"header: magic {magic!r} is not b'glTF'"]
    if version != 2:
        problems.append(f"header: container version {version}, expected 2")
    if length != len(data):
        problems.append(f"header: length field {length} != file size {len(data)}")
    chunks, pos = [], 12
    while pos < len(data):
        if pos + 8 > len(data):
            problems.append(f"chunk at byte {pos}: truncated chunk header")
            break
        clen, ctype = struct.unpack_from("<II", data, pos)
        if pos + 8 + clen > len(data):
            problems.append(f"chunk {len(chunks)}: length {clen} runs past the end of the file")
            break
        if clen % 4:
            problems.append(f"chunk {len(chunks)}: length {clen} is not a multiple of 4")
        chunks.append((ctype, data[pos + 8 : pos + 8 + clen]))
        pos += 8 + clen
    if not chunks or chunks[0][0] != _CHUNK_JSON:
        problems.append("chunk 0: missing or not a JSON chunk")
        return problems
    if len(chunks) > 1 and chunks[1][0] != _CHUNK_BIN:
        problems.append("chunk 1: not a BIN chunk")
    try:
        doc = json.loads(chunks[0][1].decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        problems.append(f"JSON chunk does not parse: {exc}")
        return problems
    if not isinstance(doc, dict):
        return problems + ["JSON chunk is not an object"]
    if str(doc.get("asset", {}).get("version", "")) != "2.0":
        problems.append(f"asset.version is {doc.get('asset', {}).get('version')!r}, expected '2.0'")
    binary = chunks[1][1] if len(chunks) > 1 and chunks[1][0] == _CHUNK_BIN else None
    problems += _validate_doc(doc, binary, strict_bind)
    return problems


def _validate_doc(doc: dict, binary: bytes | None, strict_bind: bool) -> list[str]:
    out: list[str] = []
    buffers = doc.get("buffers", [])
    buf_len = []
    for i, b in enumerate(buffers):
        n = b.get("byteLength")
        if not isinstance(n, int) or n < 0:
            out.append(f"buffers[{i}]: bad byteLength {n!r}")
            n = 0
        if "uri" not in b:
            if i != 0 or binary is None:
                out.append(f"buffers[{i}]: no uri and no BIN chunk to refer to")
            elif n > len(binary):
                out.append(f"buffers[{i}]: byteLength {n} exceeds the BIN chunk ({len(binary)} bytes)")
            elif len(binary) - n >= 4:
                out.append(f"buffers[{i}]: BIN chunk has {len(binary) - n} bytes beyond byteLength {n}")
        buf_len.append(n)
    views = doc.get("bufferViews", [])
    for i, bv in enumerate(views):
        b, off, n = bv.get("buffer"), bv.get("byteOffset", 0), bv.get("byteLength")
        if not isinstance(b, int) or not 0 <= b < len(buffers):
            out.append(f"bufferViews[{i}]: buffer {b!r} does not exist")
        elif not isinstance(n, int) or n < 0 or off < 0 or off + n > buf_len[b]:
            out.append(f"bufferViews[{i}]: bytes [{off}, {off}+{n}) outside buffer {b} ({buf_len[b]} bytes)")
        if off % 4:
            out.append(f"bufferViews[{i}]: byteOffset {off} is not 4-byte aligned")
        st = bv.get("byteStride")
        if st is not None and (not isinstance(st, int) or st < 4 or st > 252 or st % 4):
            out.append(f"bufferViews[{i}]: byteStride {st!r} is not a multiple of 4 in [4, 252]")
    arrays: dict[int, np.ndarray] = {}
    accessors = doc.get("accessors", [])
    for i, a in enumerate(accessors):
        ct, typ, count = a.get("componentType"), a.get("type"), a.get("count")
        where = f"accessors[{i}]"
        if ct not in _COMPONENT:
            out.append(f"{where}: componentType {ct!r} is not a glTF component type")
            continue
        if typ not in _NCOMP:
            out.append(f"{where}: type {typ!r} is not a glTF accessor type")
            continue
        if not isinstance(count, int) or count < 1:
            out.append(f"{where}: count {count!r} must be a positive integer")
            continue
        if "sparse" in a:
            out.append(f"{where}: sparse accessors are not supported")
            continue
        if "bufferView" not in a:
            continue
        vi = a["bufferView"]
        if not isinstance(vi, int) or not 0 <= vi < len(views):
            out.append(f"{where}: bufferView {vi!r} does not exist")
            continue
        bv = views[vi]
        dt = np.dtype(_COMPONENT[ct]).newbyteorder("<")
        n = _NCOMP[typ]
        elem = dt.itemsize * n
        stride = bv.get("byteStride") or elem
        off = a.get("byteOffset", 0)
        if (bv.get("byteOffset", 0) + off) % dt.itemsize:
            out.append(f"{where}: data offset is not aligned to its {dt.itemsize}-byte components")
            continue
        if off + stride * (count - 1) + elem > bv.get("byteLength", 0):
            out.append(f"{where}: {count} elements of {elem} bytes (stride {stride}) run past bufferView {vi}")
            continue
        b = bv.get("buffer")
        if not isinstance(b, int) or not 0 <= b < len(buffers) or "uri" in buffers[b] or binary is None:
            continue  # external buffers are not read
        start = bv.get("byteOffset", 0) + off
        if start + stride * (count - 1) + elem > min(buf_len[b], len(binary)):
            out.append(f"{where}: data runs past the end of buffer {b}")
            continue
        arr = np.ndarray((count, n), dtype=dt, buffer=binary, offset=start, strides=(stride, dt.itemsize))
        if a.get("normalized") and ct in _NORM_DIV:
            arr = np.maximum(arr.astype(np.float64) / _NORM_DIV[ct], -1.0)
        arrays[i] = arr.astype(np.float64) if ct == 5126 or a.get("normalized") else arr.astype(np.int64)
        if ct == 5126 and not np.isfinite(arrays[i]).all():
            out.append(f"{where}: holds NaN or infinite values")

    def acc(i, what, types, ctypes) -> np.ndarray | None:
        if not isinstance(i, int) or not 0 <= i < len(accessors):
            out.append(f"{what}: accessor {i!r} does not exist")
            return None
        a = accessors[i]
        if a.get("type") not in types or a.get("componentType") not in ctypes:
            out.append(f"{what}: accessor {i} is {a.get('type')}/{a.get('componentType')}, "
                       f"expected {'/'.join(types)} of {sorted(ctypes)}")
            return None
        return arrays.get(i)

    nodes = doc.get("nodes", [])
    parent = np.full(len(nodes), -1, dtype=np.int64)
    for i, nd in enumerate(nodes):
        for c in nd.get("children", []):
            if not isinstance(c, int) or not 0 <= c < len(nodes):
                out.append(f"nodes[{i}]: child {c!r} does not exist")
            elif parent[c] >= 0:
                out.append(f"nodes[{c}]: has two parents ({parent[c]} and {i})")
            else:
                parent[c] = i
        for key, coll in (("mesh", "meshes"), ("skin", "skins")):
            if key in nd and not (isinstance(nd[key], int) and 0 <= nd[key] < len(doc.get(coll, []))):
                out.append(f"nodes[{i}]: {key} {nd[key]!r} does not exist")
    if _cycle_member(parent) is not None:
        out.append("nodes: the node hierarchy has a cycle")
        parent[:] = -1
    for s, scene in enumerate(doc.get("scenes", [])):
        for r in scene.get("nodes", []):
            if not isinstance(r, int) or not 0 <= r < len(nodes):
                out.append(f"scenes[{s}]: node {r!r} does not exist")
            elif parent[r] >= 0:
                out.append(f"scenes[{s}]: root node {r} has a parent")
    world = _world_matrices(nodes, parent) if nodes else []

    skins = doc.get("skins", [])
    skin_ok = []
    for s, skin in enumerate(skins):
        jn = skin.get("joints", [])
        good = bool(jn) and all(isinstance(n, int) and 0 <= n < len(nodes) for n in jn)
        if not good:
            out.append(f"skins[{s}]: joints must be a non-empty list of existing nodes")
        elif len(set(jn)) != len(jn):
            out.append(f"skins[{s}]: lists a joint twice")
        if "skeleton" in skin and not (isinstance(skin["skeleton"], int) and 0 <= skin["skeleton"] < len(nodes)):
            out.append(f"skins[{s}]: skeleton {skin['skeleton']!r} does not exist")
        skin_ok.append(good)
        if good and "inverseBindMatrices" in skin:
            m = acc(skin["inverseBindMatrices"], f"skins[{s}].inverseBindMatrices", ("MAT4",), {5126})
            if m is None:
                continue
            if len(m) != len(jn):
                out.append(f"skins[{s}]: {len(m)} inverse bind matrices for {len(jn)} joints")
                continue
            ibm = m.reshape(-1, 4, 4).transpose(0, 2, 1)
            prods = np.stack([world[n] @ ibm[k] for k, n in enumerate(jn)])
            scale = max(1e-12, max(float(np.abs(world[n][:3, 3]).max()) for n in jn))
            target = np.eye(4) if strict_bind else prods[0]
            d = prods - target
            lin = max(float(np.abs(d[:, :3, :3]).max()), float(np.abs(d[:, 3]).max())) / max(1.0, float(np.abs(target[:3, :3]).max()))
            trans = float(np.abs(d[:, :3, 3]).max()) / max(scale, float(np.abs(target[:3, 3]).max()))
            if lin > 1e-4 or trans > 1e-4:
                want = "identity" if strict_bind else "the same matrix for every joint"
                out.append(f"skins[{s}]: inverse bind matrices do not invert the joints' world transforms "
                           f"(world @ IBM should be {want}; max deviation {lin:.2g} in rotation/scale, "
                           f"{trans:.2g} relative in translation)")

    for m, mesh in enumerate(doc.get("meshes", [])):
        users = [nd.get("skin") for nd in nodes if nd.get("mesh") == m]
        for p, prim in enumerate(mesh.get("primitives", [])):
            where = f"meshes[{m}].primitives[{p}]"
            attrs = prim.get("attributes", {})
            if "POSITION" not in attrs:
                out.append(f"{where}: no POSITION")
                continue
            pos = acc(attrs["POSITION"], f"{where}.POSITION", ("VEC3",), {5126})
            pa = accessors[attrs["POSITION"]] if isinstance(attrs["POSITION"], int) and 0 <= attrs["POSITION"] < len(accessors) else {}
            if "min" not in pa or "max" not in pa:
                out.append(f"{where}.POSITION: accessor min/max missing")
            elif pos is not None:
                lo, hi = np.asarray(pa["min"], float), np.asarray(pa["max"], float)
                tol = 1e-5 * max(1.0, float(np.abs(pos).max()))
                if lo.shape != (3,) or hi.shape != (3,) or np.abs(lo - pos.min(0)).max() > tol or np.abs(hi - pos.max(0)).max() > tol:
                    out.append(f"{where}.POSITION: accessor min/max do not match the data")
            nv = pa.get("count", 0)
            for key, idx in attrs.items():
                if isinstance(idx, int) and 0 <= idx < len(accessors) and accessors[idx].get("count") != nv:
                    out.append(f"{where}.{key}: count {accessors[idx].get('count')} != POSITION count {nv}")
            if "NORMAL" in attrs:
                acc(attrs["NORMAL"], f"{where}.NORMAL", ("VEC3",), {5126})
            mode = prim.get("mode", 4)
            if mode not in range(7):
                out.append(f"{where}: mode {mode!r} is not a glTF primitive mode")
            if "indices" in prim:
                ind = acc(prim["indices"], f"{where}.indices", ("SCALAR",), {5121, 5123, 5125})
                if ind is not None:
                    if mode == 4 and len(ind) % 3:
                        out.append(f"{where}: {len(ind)} triangle indices, not a multiple of 3")
                    if ind.size and (ind.min() < 0 or ind.max() >= nv):
                        out.append(f"{where}: index {int(ind.max())} out of range for {nv} vertices")
            sets = sorted(int(k.split("_")[1]) for k in attrs if k.startswith("JOINTS_") and k.split("_")[1].isdigit())
            total = None
            for k in sets:
                ji = acc(attrs[f"JOINTS_{k}"], f"{where}.JOINTS_{k}", ("VEC4",), {5121, 5123})
                if f"WEIGHTS_{k}" not in attrs:
                    out.append(f"{where}: JOINTS_{k} without WEIGHTS_{k}")
                    continue
                wi = acc(attrs[f"WEIGHTS_{k}"], f"{where}.WEIGHTS_{k}", ("VEC4",), {5126, 5121, 5123})
                wa = accessors[attrs[f"WEIGHTS_{k}"]]
                if wa.get("componentType") != 5126 and not wa.get("normalized"):
                    out.append(f"{where}.WEIGHTS_{k}: integer weights must be normalized")
                if wi is not None:
                    if (wi < 0).any():
                        out.append(f"{where}.WEIGHTS_{k}: negative weights")
                    total = wi.sum(axis=1) if total is None else total + wi.sum(axis=1)
                for s in users:
                    if ji is None or not isinstance(s, int) or not 0 <= s < len(skins) or not skin_ok[s]:
                        continue
                    nj = len(skins[s]["joints"])
                    if ji.size and (ji.min() < 0 or ji.max() >= nj):
                        out.append(f"{where}.JOINTS_{k}: joint index {int(ji.max())} >= {nj} joints of skin {s}")
            if total is not None:
                bad = np.abs(total - 1.0) > 1e-3
                if bad.any():
                    first = int(np.argmax(bad))
                    out.append(f"{where}: {int(bad.sum())} vertices have weights not summing to 1 "
                               f"(first: vertex {first}, sum {total[first]:.4g})")
            if sets and any(s is None for s in users):
                out.append(f"{where}: has JOINTS_0 but a node uses the mesh without a skin")
    return out
