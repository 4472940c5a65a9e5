"""Validating a GLB's structure, accessors, skin and bind pose."""
from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np

from pdt.rigging.gltf.container import CHUNK_BIN, CHUNK_JSON, COMPONENT, GLB_MAGIC, NCOMP, NORM_DIV, world_matrices
from pdt.rigging.checks import cycle_member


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
    if magic != GLB_MAGIC:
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
    if not chunks or chunks[0][0] != CHUNK_JSON:
        problems.append("chunk 0: missing or not a JSON chunk")
        return problems
    if len(chunks) > 1 and chunks[1][0] != CHUNK_BIN:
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
    binary = chunks[1][1] if len(chunks) > 1 and chunks[1][0] == CHUNK_BIN else None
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
        if ct not in COMPONENT:
            out.append(f"{where}: componentType {ct!r} is not a glTF component type")
            continue
        if typ not in NCOMP:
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
        dt = np.dtype(COMPONENT[ct]).newbyteorder("<")
        n = NCOMP[typ]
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
        if a.get("normalized") and ct in NORM_DIV:
            arr = np.maximum(arr.astype(np.float64) / NORM_DIV[ct], -1.0)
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
    if cycle_member(parent) is not None:
        out.append("nodes: the node hierarchy has a cycle")
        parent[:] = -1
    for s, scene in enumerate(doc.get("scenes", [])):
        for r in scene.get("nodes", []):
            if not isinstance(r, int) or not 0 <= r < len(nodes):
                out.append(f"scenes[{s}]: node {r!r} does not exist")
            elif parent[r] >= 0:
                out.append(f"scenes[{s}]: root node {r} has a parent")
    world = world_matrices(nodes, parent) if nodes else []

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
