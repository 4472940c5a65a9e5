"""The glTF 2.0 container: GLB chunks, buffers (embedded, data-uri, external), typed accessors,
and the node graph (local and world matrices, parents, the scene's nodes)."""
from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.io import read_input_bytes
from pdt.rigging.checks import cycle_member


GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
COMPONENT = {5120: "i1", 5121: "u1", 5122: "i2", 5123: "u2", 5125: "u4", 5126: "f4"}
NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
UNSUPPORTED_EXTENSIONS = {"KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression"}
NORM_DIV = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


class GltfDocument:
    """A parsed glTF document: the JSON plus its buffers, with typed accessor reads."""

    def __init__(self, path: Path):
        self.path = path
        data = read_input_bytes(path)
        bin_chunk = None
        if data[:4] == GLB_MAGIC:
            self.json, bin_chunk = split_glb(path, data)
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
        required = set(self.json.get("extensionsRequired", [])) & UNSUPPORTED_EXTENSIONS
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
        if ct not in COMPONENT or typ not in NCOMP:
            raise PdtError(f"{where}: bad componentType {ct!r} or type {typ!r}")
        dt = np.dtype(COMPONENT[ct]).newbyteorder("<")
        n = NCOMP[typ]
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
        if a.get("normalized") and ct in NORM_DIV:
            out = np.maximum(arr.astype(np.float64) / NORM_DIV[ct], -1.0)
        elif ct == 5126:
            out = arr.astype(np.float64)
        else:
            out = arr.astype(np.int64)
        self._cache[i] = out
        return out


def split_glb(path: Path, data: bytes) -> tuple[dict, bytes | None]:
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
            if ctype != CHUNK_JSON:
                raise PdtError(f"{path}: the first GLB chunk is not JSON")
            try:
                js = json.loads(body.decode("utf-8"))
            except (UnicodeDecodeError, ValueError) as exc:
                raise PdtError(f"{path}: the GLB JSON chunk does not parse ({exc})") from None
        elif ctype == CHUNK_BIN and binary is None:
            binary = body
        pos += 8 + clen
    if js is None:
        raise PdtError(f"{path}: GLB has no JSON chunk")
    return js, binary


def quat_matrix(q) -> np.ndarray:
    x, y, z, w = (float(c) for c in q)
    n = x * x + y * y + z * z + w * w
    s = 2.0 / n if n > 0 else 0.0
    return np.array([
        [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
    ])


def local_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
    m = np.eye(4)
    m[:3, :3] = quat_matrix(node.get("rotation", [0, 0, 0, 1])) * np.asarray(node.get("scale", [1, 1, 1]), float)
    m[:3, 3] = node.get("translation", [0, 0, 0])
    return m


def node_parents(path: Path, nodes: list) -> np.ndarray:
    parent = np.full(len(nodes), -1, dtype=np.int64)
    for i, n in enumerate(nodes):
        for c in n.get("children", []):
            if not isinstance(c, int) or not 0 <= c < len(nodes):
                raise PdtError(f"{path}: node {i} has a child {c!r} that does not exist")
            if parent[c] >= 0:
                raise PdtError(f"{path}: node {c} has two parents ({parent[c]} and {i})")
            parent[c] = i
    cyc = cycle_member(parent)
    if cyc is not None:
        raise PdtError(f"{path}: the node hierarchy has a cycle through node {cyc}")
    return parent


def world_matrices(nodes: list, parent: np.ndarray) -> list[np.ndarray]:
    world: list[np.ndarray | None] = [None] * len(nodes)

    def get(i: int) -> np.ndarray:
        chain = []
        while i >= 0 and world[i] is None:
            chain.append(i)
            i = int(parent[i])
        m = np.eye(4) if i < 0 else world[i]
        for k in reversed(chain):
            m = m @ local_matrix(nodes[k])
            world[k] = m
        return m

    return [get(i) for i in range(len(nodes))]


def scene_nodes(doc: GltfDocument, parent: np.ndarray) -> list[int]:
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
