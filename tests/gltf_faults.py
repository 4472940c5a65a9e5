"""Tiny synthetic GLB characters with the faults the 70 shared glTF characters showed.

Each file is a few boxes on a 4-joint skeleton, written by a small GLB builder (numpy + json +
struct), so the findings about particular shared characters are tested on every clone:

- `rigid_part_glb`: an unskinned mesh node (horns, a gun in a fist) parented under a joint node,
  plus an unskinned prop at the scene root (Quaternius Stag);
- `nan_weights_glb`: skin weights with NaN in some vertices (Quaternius Bee);
- `many_skins_glb`: the body split over several mesh nodes, each with its own skin, all with the
  same inverse bind matrices (Quaternius Character, four skins);
- `scaled_skin_glb`: a second skin (a gun) stored in a bind frame scaled `SCALE` times, its
  inverse bind matrices compensating (Quaternius Enemy_2Legs_Gun, 7.6x).

Layout (like the artist files): node 0 "Armature", with the artists' x100 scale and -90 degree
rotation (ARTIST_NODE), holds the root joint; nodes 1..J are the joints (translation relative to
the parent); then one node per part. The inverse bind matrices are those of the joints without
the armature's transform (world(joint) @ IBM = the armature's matrix for every joint: valid with
validate_glb(strict_bind=False)), so the bind frame is not the scene's frame. A skinned part is a
scene root whose transform (ARTIST_NODE again) the reader ignores; a rigid part is a child of its
joint node (or a scene root).
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

NAMES = ["hips", "spine", "head", "hand"]
JOINTS = np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.3, 0.8, 0.0]])
PARENTS = [-1, 0, 1, 1]
HALF = 0.1  # half side of every box
SCALE = 7.6  # the second skin's bind-frame scale in scaled_skin_glb
NAN_VERTICES = 5  # vertices given NaN weights in nan_weights_glb
ARTIST_NODE = {"rotation": [-0.7071068, 0.0, 0.0, 0.7071068], "scale": [100.0, 100.0, 100.0]}


def box(center, half=HALF) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box: 8 vertices, 12 triangles."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return np.asarray(center, float) + half * corners, faces


def inverse_binds(joints=JOINTS) -> np.ndarray:
    """(J, 4, 4) inverse(world bind matrix) of translation-only joints."""
    ibm = np.tile(np.eye(4), (len(joints), 1, 1))
    ibm[:, :3, 3] = -np.asarray(joints)
    return ibm


def blended_weights(n: int, joint: int) -> tuple[np.ndarray, np.ndarray]:
    """JOINTS_0 / WEIGHTS_0 for `n` vertices: 0.7 on `joint`, 0.3 on its parent (1.0 at the root)."""
    ji = np.zeros((n, 4), np.int64)
    wi = np.zeros((n, 4))
    ji[:, 0], wi[:, 0] = joint, 1.0
    if PARENTS[joint] >= 0:
        ji[:, 1], wi[:, :2] = PARENTS[joint], (0.7, 0.3)
    return ji, wi


def skinned_box(joint: int, skin: int = 0, center=None) -> dict:
    """A box around joint `joint`, skinned to it and its parent, as a part for `write_character`."""
    v, f = box(JOINTS[joint] if center is None else center)
    ji, wi = blended_weights(len(v), joint)
    return {"name": f"{NAMES[joint]}_box", "vertices": v, "faces": f, "skin": skin, "joints": ji, "weights": wi,
            "node": dict(ARTIST_NODE)}


def write_character(path, parts: list[dict], skins: list[dict]) -> Path:
    """Write a GLB of the 4-joint skeleton (JOINTS, PARENTS) and `parts`.

    A part: "vertices" (V, 3), "faces" (F, 3), optional "name" and "node" (extra node fields:
    translation / rotation / scale); skinned parts give "skin" (index into `skins`), "joints"
    (V, 4) indices into that skin's joint list and "weights" (V, 4), NaN allowed; an unskinned
    part may give "parent_joint" (a rig joint index: the part's node becomes that joint node's
    child), else it is a scene root. A skin: "joints" (rig joint indices, in the skin's order)
    and "ibm" ((len(joints), 4, 4) inverse bind matrices).
    """
    binary = bytearray()
    views, accessors = [], []

    def add(arr, ctype, typ, target=None, minmax=False):
        data = np.ascontiguousarray(arr).tobytes()
        binary.extend(b"\0" * (-len(binary) % 4))
        view = {"buffer": 0, "byteOffset": len(binary), "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        views.append(view)
        binary.extend(data)
        acc = {"bufferView": len(views) - 1, "componentType": ctype, "count": int(len(arr)), "type": typ}
        if minmax:
            acc["min"] = [float(x) for x in arr.min(axis=0)]
            acc["max"] = [float(x) for x in arr.max(axis=0)]
        accessors.append(acc)
        return len(accessors) - 1

    nj = len(NAMES)
    nodes = [{"name": "Armature", **ARTIST_NODE, "children": [1 + k for k in range(nj) if PARENTS[k] < 0]}]
    for k in range(nj):
        p = PARENTS[k]
        node = {"name": NAMES[k], "translation": [float(x) for x in JOINTS[k] - (JOINTS[p] if p >= 0 else 0.0)]}
        kids = [1 + c for c in range(nj) if PARENTS[c] == k]
        if kids:
            node["children"] = kids
        nodes.append(node)
    meshes, scene = [], [0]
    for i, part in enumerate(parts):
        attrs = {"POSITION": add(np.asarray(part["vertices"], "<f4"), 5126, "VEC3", 34962, minmax=True)}
        if "skin" in part:
            attrs["JOINTS_0"] = add(np.asarray(part["joints"], "<u2"), 5123, "VEC4", 34962)
            attrs["WEIGHTS_0"] = add(np.asarray(part["weights"], "<f4"), 5126, "VEC4", 34962)
        indices = add(np.asarray(part["faces"], "<u4").reshape(-1, 1), 5125, "SCALAR", 34963)
        meshes.append({"name": part.get("name", f"part{i}"),
                       "primitives": [{"attributes": attrs, "indices": indices, "mode": 4}]})
        node = {"name": part.get("name", f"part{i}"), "mesh": i, **part.get("node", {})}
        if "skin" in part:
            node["skin"] = part["skin"]
        nodes.append(node)
        if part.get("parent_joint") is not None:
            nodes[1 + part["parent_joint"]].setdefault("children", []).append(len(nodes) - 1)
        else:
            scene.append(len(nodes) - 1)
    gl_skins = []
    for s in skins:
        ibm = np.asarray(s["ibm"], np.float64).transpose(0, 2, 1).reshape(-1, 16)  # column-major
        gl_skins.append({"joints": [1 + k for k in s["joints"]], "inverseBindMatrices": add(ibm.astype("<f4"), 5126, "MAT4"),
                         "skeleton": 1})
    binary.extend(b"\0" * (-len(binary) % 4))
    doc = {"asset": {"version": "2.0", "generator": "pdt tests/gltf_faults.py"}, "scene": 0,
           "scenes": [{"nodes": scene}], "nodes": nodes, "meshes": meshes, "skins": gl_skins,
           "accessors": accessors, "bufferViews": views, "buffers": [{"byteLength": len(binary)}]}
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + len(binary)
    path = Path(path)
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<II", len(js), 0x4E4F534A) + js
                     + struct.pack("<II", len(binary), 0x004E4942) + bytes(binary))
    return path


def one_skin() -> list[dict]:
    return [{"joints": list(range(len(NAMES))), "ibm": inverse_binds()}]


def body() -> list[dict]:
    """The skinned body: one box per joint, all in skin 0."""
    return [skinned_box(k) for k in range(len(NAMES))]


# ---------------------------------------------------------------------------------------------
# the four faults

RIGID_OFFSET = np.array([0.0, 0.25, 0.0])  # the horn's node translation below the head joint


def rigid_part_glb(path) -> Path:
    """Body + a rigid "horn" box (unskinned) whose node is a child of the head joint, translated
    RIGID_OFFSET, + an unskinned "prop" box at the scene root (not below any joint: no part of
    the bind mesh)."""
    hv, hf = box([0.0, 0.0, 0.0], HALF / 2)
    horn = {"name": "horn", "vertices": hv, "faces": hf, "parent_joint": 2,
            "node": {"translation": [float(x) for x in RIGID_OFFSET]}}
    pv, pf = box([2.0, 0.0, 0.0])
    prop = {"name": "prop", "vertices": pv, "faces": pf}
    return write_character(path, body() + [horn, prop], one_skin())


def nan_weights_glb(path) -> Path:
    """Body whose first NAN_VERTICES vertices of the spine box have NaN weights: three with one
    NaN slot (the other slot finite), two with NaN in both used slots."""
    parts = body()
    w = parts[1]["weights"]
    w[:3, 1] = np.nan
    w[3:NAN_VERTICES, :2] = np.nan
    return write_character(path, parts, one_skin())


def many_skins_glb(path) -> Path:
    """Body split over three mesh nodes (hips+spine, head, hand), each with its own skin;
    every skin has the same inverse bind matrix per joint; the last one lists the joints in
    reverse order (its JOINTS_0 indices follow)."""
    parts = body()
    groups = [[0, 1], [2], [3]]
    skins = []
    for s, group in enumerate(groups):
        order = list(range(len(NAMES)))
        if s == len(groups) - 1:
            order = order[::-1]
        skins.append({"joints": order, "ibm": inverse_binds()[order]})
        for k in group:
            parts[k]["skin"] = s
            parts[k]["joints"] = np.array([order.index(j) for j in parts[k]["joints"].reshape(-1)]).reshape(-1, 4)
    return write_character(path, [parts[k] for g in groups for k in g], skins)


GUN_CENTER = JOINTS[3] + [0.15, 0.0, 0.0]  # the gun box, true (reference bind) position


def scaled_skin_glb(path, scale: float = SCALE) -> tuple[Path, np.ndarray]:
    """Body (skin 0) + a "gun" box on the hand in skin 1, stored `scale` times larger about the
    origin, with inverse bind matrices inverse(world) @ diag(1/scale) (so skinning places it
    right). Returns the path and the gun's true vertices (the ones alignment should recover)."""
    gv, gf = box(GUN_CENTER)
    ji, wi = blended_weights(len(gv), 3)
    s_inv = np.diag([1 / scale, 1 / scale, 1 / scale, 1.0])
    gun = {"name": "gun", "vertices": gv * scale, "faces": gf, "skin": 1, "joints": ji, "weights": wi,
           "node": {"scale": [13.18, 13.18, 13.18]}}
    skins = one_skin() + [{"joints": list(range(len(NAMES))), "ibm": inverse_binds() @ s_inv}]
    return write_character(path, body() + [gun], skins), gv
