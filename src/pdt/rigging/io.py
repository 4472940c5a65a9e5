"""Rigging file formats: RigNet rig text, glTF 2.0 skins (read, write, validate), rig JSON,
and the ModelsResource-RigNetv1 dataset layout.

Every reader checks what it reads and raises `PdtError` (one line, naming the file and the
problem) for a file it cannot use; every writer goes through `atomic_write`.

glTF is parsed here by hand (JSON chunk + BIN chunk, accessors, node graph) rather than via
trimesh: trimesh's glTF loader flattens the scene and applies node transforms, drops the skin
(no inverse bind matrices, no JOINTS_0 / WEIGHTS_0 mapping to skin joints) and merges
primitives, and pygltflib is not a dependency and would only give us the JSON, not the typed
arrays. The subset we need (binary/embedded buffers, strided accessors, normalised integer
weights, TRS/matrix nodes) is small; sparse accessors and external extensions
(Draco, meshopt) are rejected with a clear error.
"""

from __future__ import annotations

import base64
import json
import os
import struct
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.io import Mesh, atomic_write, load_mesh
from pdt.rigging.rig import Rig

__all__ = [
    "read_rignet",
    "write_rignet",
    "read_gltf_skin",
    "write_glb",
    "validate_glb",
    "write_rig_json",
    "read_rig_json",
    "rignet_dataset",
    "load_rigged_shape",
]


# =============================================================================================
# RigNet rig text


def read_rignet(path: str | os.PathLike, num_vertices: int | None = None) -> Rig:
    """Read a RigNet rig file (`joints`, `root`, `skin`, `hier` lines).

    Joints keep their file order. Parents come from the `hier` lines; a joint that no `hier`
    line names as child gets parent -1 (the `root` joint, plus any further roots a multi-root
    artist rig has; the `root` line's name is kept in `rig.meta["root"]`). When skin lines are
    present, `rig.weights` is a dense (V, J) float64 matrix with V = `num_vertices`, or
    1 + the largest vertex index; rows are renormalised to sum 1 (a vertex without a skin line
    keeps a zero row) and `rig.deforming` marks the joints with some non-zero weight. Without
    skin lines `weights` is None and every joint counts as deforming.

    Raises PdtError for a missing or empty file, an unknown line tag, malformed numbers, NaN
    or infinite values, a duplicate joint, a missing or repeated root line, a `hier` or `skin`
    line naming an unknown joint, a joint with two parents, a cycle, a negative weight, and a
    vertex index out of range.
    """
    path = Path(path)
    text = _read_text(path)
    names: list[str] = []
    index: dict[str, int] = {}
    pos: list[tuple[float, float, float]] = []
    root_name = None
    hier: list[tuple[str, str, int]] = []
    skin: list[tuple[int, list[tuple[str, float]], int]] = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        words = raw.split()
        if not words or words[0].startswith("#"):
            continue
        tag = words[0]
        where = f"{path}: line {lineno}"
        if tag == "joints":
            if len(words) != 5:
                raise PdtError(f"{where}: expected 'joints <name> <x> <y> <z>', got {raw.strip()!r}")
            name = words[1]
            if name in index:
                raise PdtError(f"{where}: joint {name!r} is defined twice")
            xyz = tuple(_float(where, w) for w in words[2:5])
            index[name] = len(names)
            names.append(name)
            pos.append(xyz)
        elif tag == "root":
            if len(words) != 2:
                raise PdtError(f"{where}: expected 'root <name>', got {raw.strip()!r}")
            if root_name is not None:
                raise PdtError(f"{where}: a second root line ({words[1]!r}; the root is {root_name!r})")
            root_name = words[1]
        elif tag == "hier":
            if len(words) != 3:
                raise PdtError(f"{where}: expected 'hier <parent> <child>', got {raw.strip()!r}")
            hier.append((words[1], words[2], lineno))
        elif tag == "skin":
            if len(words) < 2 or len(words) % 2:
                raise PdtError(f"{where}: expected 'skin <vertex> <joint> <weight> ...', got {raw.strip()!r}")
            try:
                vid = int(words[1])
            except ValueError:
                raise PdtError(f"{where}: vertex index {words[1]!r} is not an integer") from None
            if vid < 0:
                raise PdtError(f"{where}: negative vertex index {vid}")
            pairs = [(words[k], _float(where, words[k + 1])) for k in range(2, len(words), 2)]
            skin.append((vid, pairs, lineno))
        else:
            raise PdtError(f"{where}: unknown line tag {tag!r} (expected joints, root, skin or hier)")
    if not names:
        raise PdtError(f"{path}: no 'joints' lines (not a RigNet rig file?)")
    if root_name is None:
        raise PdtError(f"{path}: no 'root' line")
    if root_name not in index:
        raise PdtError(f"{path}: the root {root_name!r} is not a joint")
    j = len(names)
    parents = np.full(j, -1, dtype=np.int64)
    for parent, child, lineno in hier:
        for n in (parent, child):
            if n not in index:
                raise PdtError(f"{path}: line {lineno}: hier names unknown joint {n!r}")
        c = index[child]
        if parents[c] >= 0:
            raise PdtError(f"{path}: line {lineno}: joint {child!r} has a second parent {parent!r}")
        if child == root_name:
            raise PdtError(f"{path}: line {lineno}: the root {root_name!r} cannot have a parent")
        parents[c] = index[parent]
    cyc = _cycle_member(parents)
    if cyc is not None:
        raise PdtError(f"{path}: the hier lines form a cycle through joint {names[cyc]!r}")
    weights = None
    deforming = None
    if skin:
        vmax = max(v for v, _, _ in skin)
        nv = vmax + 1 if num_vertices is None else int(num_vertices)
        if vmax >= nv:
            raise PdtError(f"{path}: skin line for vertex {vmax}, but the mesh has {nv} vertices")
        weights = np.zeros((nv, j))
        seen = np.zeros(nv, dtype=bool)
        for vid, pairs, lineno in skin:
            if seen[vid]:
                raise PdtError(f"{path}: line {lineno}: vertex {vid} has a second skin line")
            seen[vid] = True
            for name, w in pairs:
                if name not in index:
                    raise PdtError(f"{path}: line {lineno}: skin names unknown joint {name!r}")
                if w < 0:
                    raise PdtError(f"{path}: line {lineno}: negative skin weight {w}")
                weights[vid, index[name]] += w
        weights = _normalise_rows(weights)
        deforming = (weights > 0).any(axis=0)
    return Rig(names, np.array(pos), parents, deforming, weights, meta={"root": root_name, "source": str(path)})


def write_rignet(path: str | os.PathLike, rig: Rig) -> Path:
    """Write `rig` as a RigNet rig file, atomically.

    Coordinates and weights are written with repr() precision (exact float64 round trip).
    The root line names `rig.meta["root"]` when that is a parentless joint, else the first
    parentless joint; further roots simply have no hier line (as in the oracle files).
    Skin lines are written when `rig.weights` is set: one per vertex, rows normalised, zero
    weights skipped (an all-zero row gives a bare `skin <i>` line so the vertex count survives).
    Joint names must be non-empty and free of whitespace.
    """
    path = Path(path)
    _check_names_for_text(path, rig)
    roots = np.flatnonzero(rig.parents < 0)
    if len(roots) == 0:
        raise PdtError(f"{path}: the rig has no root joint (every joint has a parent)")
    cyc = _cycle_member(rig.parents)
    if cyc is not None:
        raise PdtError(f"{path}: the rig's hierarchy has a cycle through joint {rig.names[cyc]!r}")
    root = rig.meta.get("root")
    if root not in rig.names or rig.parents[rig.names.index(root)] >= 0:
        root = rig.names[int(roots[0])]
    lines = [f"joints {n} {_fmt(x)} {_fmt(y)} {_fmt(z)}" for n, (x, y, z) in zip(rig.names, rig.joints)]
    lines.append(f"root {root}")
    if rig.weights is not None:
        w = _normalise_rows(_checked_weights(path, rig))
        for i, row in enumerate(w):
            nz = np.flatnonzero(row > 0)
            lines.append(" ".join([f"skin {i}"] + [f"{rig.names[k]} {_fmt(row[k])}" for k in nz]))
    for c in range(len(rig.names)):
        p = rig.parents[c]
        if p >= 0:
            lines.append(f"hier {rig.names[p]} {rig.names[c]}")
    text = "\n".join(lines) + "\n"
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _fmt(x: float) -> str:
    return repr(float(x))


def _float(where: str, word: str) -> float:
    try:
        x = float(word)
    except ValueError:
        raise PdtError(f"{where}: {word!r} is not a number") from None
    if not np.isfinite(x):
        raise PdtError(f"{where}: {word!r} is not a finite number")
    return x


def _read_text(path: Path) -> str:
    if not path.exists():
        raise PdtError(f"{path}: file not found")
    if not path.is_file():
        raise PdtError(f"{path}: not a regular file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise PdtError(f"{path}: not a UTF-8 text file") from None
    if not text.strip():
        raise PdtError(f"{path}: file is empty")
    return text


def _normalise_rows(w: np.ndarray) -> np.ndarray:
    s = w.sum(axis=1, keepdims=True)
    return np.divide(w, s, out=np.zeros_like(w), where=s > 0)


def _checked_weights(path: Path, rig: Rig) -> np.ndarray:
    w = np.asarray(rig.weights, dtype=np.float64)
    if not np.isfinite(w).all():
        raise PdtError(f"{path}: the rig's skin weights are not finite")
    if (w < 0).any():
        raise PdtError(f"{path}: the rig has negative skin weights")
    return w


def _check_names_for_text(path: Path, rig: Rig) -> None:
    for n in rig.names:
        if not n or any(ch.isspace() for ch in n):
            raise PdtError(f"{path}: joint name {n!r} is empty or contains whitespace; RigNet files cannot hold it")


def _cycle_member(parents: np.ndarray) -> int | None:
    """Index of some joint on a parent cycle, or None when the parents form a forest."""
    j = len(parents)
    state = np.zeros(j, dtype=np.int8)  # 0 unvisited, 1 on the current path, 2 done
    for i in range(j):
        path, k = [], i
        while k >= 0 and state[k] == 0:
            state[k] = 1
            path.append(k)
            k = int(parents[k])
        if k >= 0 and state[k] == 1:
            return k
        for p in path:
            state[p] = 2
    return None


# =============================================================================================
# glTF 2.0: parsing

_GLB_MAGIC = b"glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_COMPONENT = {5120: "i1", 5121: "u1", 5122: "i2", 5123: "u2", 5125: "u4", 5126: "f4"}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_NORM_DIV = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


class _Gltf:
    """A parsed glTF document: the JSON plus its buffers, with typed accessor reads."""

    def __init__(self, path: Path):
        self.path = path
        if not path.exists():
            raise PdtError(f"{path}: file not found")
        if not path.is_file():
            raise PdtError(f"{path}: not a regular file")
        data = path.read_bytes()
        if not data:
            raise PdtError(f"{path}: file is empty")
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
        required = set(self.json.get("extensionsRequired", []))
        if required:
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
    With `weld`, vertices closer than `weld_tol` * (largest bounding-box side) are merged
    (connected components, first-occurrence order, mean position, mean weights), faces relabelled
    and faces that became degenerate dropped; this is how the `_bind.obj` oracle files were made.

    Weights: JOINTS_n / WEIGHTS_n (every set present; normalised integer weights allowed) summed
    into a (V, J) matrix, rows renormalised to 1. `deforming` = the joint has some non-zero weight.
    `rig.meta` holds "source", "nodes" (the joint node indices) and "skins".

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
