"""Rigging file formats: RigNet text, glTF skins (oracle: the 70 shared characters), GLB
writing and validation, rig JSON, the RigNetv1 dataset layout."""

import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh

from pdt.errors import PdtError
from pdt.geometry.io import Mesh
from pdt.rigging.gltf import read_gltf_skin, validate_glb, write_glb
from pdt.rigging.io import (
    load_rigged_shape,
    read_rig_json,
    read_rignet,
    rignet_dataset,
    write_rig_json,
    write_rignet,
)
from pdt.rigging.rig import Rig

import gltf_faults
from real_data import is_shared, manifest, roots


# ---------------------------------------------------------------------------------------------
# fixtures


def _rig(n_vertices=None, vertices=None, roots=1):
    """A 6-joint rig (spine with two arms); roots=2 detaches the last joint as a second root."""
    names = ["hips", "spine", "head", "arm.L", "arm.R", "tail"]
    joints = np.array([[0, 0.4, 0], [0, 0.6, 0], [0, 0.9, 0], [0.3, 0.7, 0], [-0.3, 0.7, 0], [0, 0.3, -0.3]])
    parents = [-1, 0, 1, 1, 1, 0 if roots == 1 else -1]
    weights = None
    if vertices is not None:
        d = np.linalg.norm(vertices[:, None] - joints[None], axis=2)
        weights = np.exp(-d / 0.08)
        weights[weights < 1e-3 * weights.max(axis=1, keepdims=True)] = 0.0
        weights /= weights.sum(axis=1, keepdims=True)
    return Rig(names, joints, parents, None if weights is None else (weights > 0).any(0), weights)


@pytest.fixture(scope="module")
def shape():
    tm = trimesh.creation.icosphere(subdivisions=2, radius=0.35)
    v = np.asarray(tm.vertices) + [0, 0.6, 0]
    return v, np.asarray(tm.faces, dtype=np.int64)


@pytest.fixture(scope="module")
def skinned(shape):
    v, f = shape
    return v, f, _rig(vertices=v)


def _one_line(exc):
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


# ---------------------------------------------------------------------------------------------
# RigNet text


def test_rignet_round_trip_with_skin(tmp_path, skinned):
    v, _, rig = skinned
    p = write_rignet(tmp_path / "r.txt", rig)
    back = read_rignet(p)
    assert back.names == rig.names
    np.testing.assert_array_equal(back.joints, rig.joints)  # repr precision: exact
    np.testing.assert_array_equal(back.parents, rig.parents)
    np.testing.assert_allclose(back.weights, rig.weights, atol=1e-15)
    np.testing.assert_allclose(back.weights.sum(1), 1.0)
    np.testing.assert_array_equal(back.deforming, (rig.weights > 0).any(0))
    text = p.read_text()
    assert text.count("\nskin ") == len(v) and text.count("\nhier ") == len(rig.names) - 1
    pairs = sum((len(l.split()) - 2) // 2 for l in text.splitlines() if l.startswith("skin"))
    assert pairs == int((rig.weights > 0).sum()) < rig.weights.size  # zero weights skipped
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".")]  # atomic: no temp left


def test_rignet_without_skin_and_renormalisation(tmp_path):
    p = tmp_path / "r.txt"
    p.write_text("joints a 0 0 0\njoints b 0 1 0\njoints c 0 2 0\nroot a\nhier a b\nhier b c\n")
    rig = read_rignet(p)
    assert rig.weights is None and rig.deforming.all() and rig.parents.tolist() == [-1, 0, 1]
    p.write_text("joints a 0 0 0\njoints b 0 1 0\nroot a\nskin 0 a 2 b 2\nskin 2 b 0.5\nhier a b\n")
    rig = read_rignet(p)
    np.testing.assert_allclose(rig.weights, [[0.5, 0.5], [0, 0], [0, 1]])
    assert rig.deforming.tolist() == [True, True]
    assert read_rignet(p, num_vertices=5).weights.shape == (5, 2)
    with pytest.raises(PdtError, match="has 2 vertices"):
        read_rignet(p, num_vertices=2)
    p.write_text("joints a 0 0 0\njoints b 0 1 0\nroot a\nskin 0 a 1\nhier a b\n")
    assert read_rignet(p).deforming.tolist() == [True, False]


def test_rignet_several_roots(tmp_path, shape):
    rig = _rig(roots=2)
    p = write_rignet(tmp_path / "r.txt", rig)
    text = p.read_text()
    assert text.count("root ") == 1 and "root hips" in text
    back = read_rignet(p)
    assert back.parents.tolist() == rig.parents.tolist() and back.meta["root"] == "hips"


@pytest.mark.parametrize(
    "content, match",
    [
        (None, "not found"),
        ("", "empty"),
        ("   \n\n", "empty"),
        ("joints a 0 0 0\nroot a\nbone a b\n", "unknown line tag 'bone'"),
        ("joints a 0 0 0\njoints b 0 1 0\nroot a\nhier a c\n", "unknown joint 'c'"),
        ("joints a 0 0 0\njoints b 0 1 0\nhier a b\n", "no 'root' line"),
        ("joints a 0 0 0\nroot z\n", "root 'z' is not a joint"),
        ("joints a 0 0 0\nroot a\nroot a\n", "second root"),
        ("joints a 0 nan 0\nroot a\n", "not a finite number"),
        ("joints a 0 0 0\nroot a\nskin 0 a nan\n", "not a finite number"),
        ("joints a 0 x 0\nroot a\n", "'x' is not a number"),
        ("joints a 0 0\nroot a\n", "expected 'joints"),
        ("joints a 0 0 0\njoints a 1 0 0\nroot a\n", "defined twice"),
        ("joints a 0 0 0\njoints b 0 1 0\njoints c 0 2 0\nroot a\nhier a c\nhier b c\n", "second parent"),
        ("joints a 0 0 0\njoints b 0 1 0\njoints c 0 2 0\nroot a\nhier b c\nhier c b\n", "cycle"),
        ("joints a 0 0 0\njoints b 0 1 0\nroot a\nhier b a\n", "cannot have a parent"),
        ("joints a 0 0 0\nroot a\nskin 0 a -1\n", "negative skin weight"),
        ("joints a 0 0 0\nroot a\nskin 0 q 1\n", "unknown joint 'q'"),
        ("joints a 0 0 0\nroot a\nskin 0 a 1\nskin 0 a 1\n", "second skin line"),
        ("joints a 0 0 0\nroot a\nskin x a 1\n", "not an integer"),
        ("root a\n", "no 'joints' lines"),
    ],
)
def test_rignet_bad_files(tmp_path, content, match):
    p = tmp_path / "bad.txt"
    if content is not None:
        p.write_text(content)
    with pytest.raises(PdtError, match=match) as exc:
        read_rignet(p)
    assert str(p) in _one_line(exc)


def test_write_rignet_rejects_names_with_spaces(tmp_path):
    rig = Rig(["left arm", "b"], np.zeros((2, 3)), [-1, 0])
    with pytest.raises(PdtError, match="whitespace"):
        write_rignet(tmp_path / "r.txt", rig)
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------------------------
# glTF skin reader: the oracle


def _read_obj(path):
    v, f = [], []
    for line in open(path):
        if line.startswith("v "):
            v.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            f.append([int(w.split("/")[0]) - 1 for w in line.split()[1:4]])
    return np.array(v), np.array(f, dtype=np.int64)


@pytest.mark.parametrize("rigs", roots("rigs"))
def test_gltf_skin_matches_oracle_for_all_characters(tmp_path, rigs):
    """All 70 shared characters (about 3 s), and the two CC0 fish committed under tests/fixtures:
    joints, hierarchy, deforming flags, bind mesh, and our RigNet writer gives the oracle's root
    and hier lines."""
    rows = manifest(rigs)
    assert len(rows) == (70 if is_shared(rigs) else 2)
    failures = []
    for row in rows:
        glb = rigs / row["file"]
        stem = str(glb)[: -len(".glb")]
        try:
            mesh, rig = read_gltf_skin(glb)
            oracle = json.loads(Path(stem + "_joints.json").read_text())["joints"]
            names = [j["name"] for j in oracle]
            assert rig.names == names, "joint names/order"
            np.testing.assert_allclose(rig.joints, [j["pos"] for j in oracle], rtol=0, atol=1e-9)
            parents = [names.index(j["parent"]) if j["parent"] is not None else -1 for j in oracle]
            assert rig.parents.tolist() == parents, "hierarchy"
            assert rig.deforming.tolist() == [j["deforming"] for j in oracle], "deforming flags"
            assert len(names) == int(row["joints"]) and int(rig.deforming.sum()) == int(row["deforming_joints"])
            assert int((rig.parents < 0).sum()) == int(row["root_joints"]), "root count"
            # the RigNet text oracle, through our RigNet reader
            txt = read_rignet(stem + "_rig.txt")
            assert txt.names == names and txt.parents.tolist() == parents
            np.testing.assert_allclose(txt.joints, rig.joints, rtol=0, atol=1e-8)  # written with %.8f
            bare = Rig(rig.names, rig.joints, rig.parents)
            ours = write_rignet(tmp_path / "rig.txt", bare).read_text().splitlines()
            theirs = Path(stem + "_rig.txt").read_text().splitlines()
            assert [l for l in ours if not l.startswith("joints")] == [l for l in theirs if not l.startswith("joints")]
            # the bind mesh: welded positions (written with %.6f) and faces, exactly in order
            ov, of = _read_obj(stem + "_bind.obj")
            assert len(ov) == int(row["bind_mesh_vertices_welded"]) and len(of) == int(row["bind_mesh_faces"])
            assert mesh.vertices.shape == ov.shape and mesh.faces.shape == of.shape, "mesh size"
            np.testing.assert_allclose(mesh.vertices, ov, rtol=0, atol=6e-7)
            np.testing.assert_array_equal(mesh.faces, of)
            assert rig.weights.shape == (len(ov), len(names))
            s = rig.weights.sum(1)
            assert np.all((np.abs(s - 1) < 1e-9) | (s == 0)) and (s > 0).mean() > 0.99
        except (AssertionError, PdtError) as exc:
            failures.append(f"{row['file']}: {str(exc).splitlines()[0][:200]}")
    assert not failures, "\n".join(failures)


# What the oracle revealed about particular shared characters, on tiny synthetic GLBs
# (tests/gltf_faults.py) so every clone runs them.


def test_gltf_rigid_parts_below_joints_are_part_of_the_bind_mesh(tmp_path):
    """Quaternius Stag: its horns are an unskinned mesh node below the head joint, and belong to
    the bind mesh (rigidly bound); a prop at the scene root, below no joint, does not."""
    path = gltf_faults.rigid_part_glb(tmp_path / "horned.glb")
    assert validate_glb(path, strict_bind=False) == []
    body_faces = 12 * len(gltf_faults.NAMES)  # one box per joint
    with_horn, _ = read_gltf_skin(path)
    without, _ = read_gltf_skin(path, rigid_parts=False)
    assert len(without.faces) == body_faces < len(with_horn.faces) == body_faces + 12
    raw, rig = read_gltf_skin(path, weld=False)
    assert raw.vertices.shape == (8 * len(gltf_faults.NAMES) + 8, 3)
    horn = raw.vertices[-8:]  # placed by the head joint's bind matrix and the node's own offset
    want, _ = gltf_faults.box(gltf_faults.JOINTS[2] + gltf_faults.RIGID_OFFSET, gltf_faults.HALF / 2)
    np.testing.assert_allclose(horn, want, atol=1e-6)
    np.testing.assert_array_equal(rig.weights[-8:], np.eye(len(gltf_faults.NAMES))[[2] * 8])


def test_gltf_nan_weights_are_counted(tmp_path):
    """Quaternius Bee: NaN skin weights occur. They count as 0; meta["nan_weights"] counts the
    vertices with any NaN weight (per weight set), not the NaN values; a vertex left with no
    finite weight keeps a zero row."""
    clean = gltf_faults.write_character(tmp_path / "clean.glb", gltf_faults.body(), gltf_faults.one_skin())
    assert read_gltf_skin(clean)[1].meta["nan_weights"] == 0
    path = gltf_faults.nan_weights_glb(tmp_path / "nan.glb")
    _, rig = read_gltf_skin(path)
    assert rig.meta["nan_weights"] == gltf_faults.NAN_VERTICES == 5  # 7 NaN values in 5 vertices
    assert np.isfinite(rig.weights).all()
    _, raw = read_gltf_skin(path, weld=False)
    spine = raw.weights[8:16]  # the spine box: 0.7 spine + 0.3 hips, NaN in its first 5 vertices
    np.testing.assert_array_equal(spine[:3], [[0, 1, 0, 0]] * 3)  # hips weight NaN: spine only
    np.testing.assert_array_equal(spine[3:5], np.zeros((2, 4)))  # both NaN: a zero row
    np.testing.assert_allclose(spine[5:], [[0.3, 0.7, 0, 0]] * 3, atol=1e-7)


def test_gltf_several_skins_with_the_same_bind_matrices(tmp_path):
    """Quaternius Character: the body is split over several mesh nodes, one skin each, all with
    the same inverse bind matrices (one skin lists the joints in another order): all skins are
    read, and align_skins moves no vertex."""
    path = gltf_faults.many_skins_glb(tmp_path / "skins.glb")
    assert validate_glb(path, strict_bind=False) == []
    a, ra = read_gltf_skin(path, weld=False)
    b, rb = read_gltf_skin(path, weld=False, align_skins=True)
    assert ra.meta["skins"] == [0, 1, 2]
    assert ra.names == gltf_faults.NAMES and ra.parents.tolist() == gltf_faults.PARENTS
    assert a.vertices.shape == (8 * len(gltf_faults.NAMES), 3)
    np.testing.assert_allclose(a.vertices, b.vertices, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.faces, b.faces)
    np.testing.assert_array_equal(ra.weights, rb.weights)


def test_gltf_second_skin_in_a_scaled_bind_frame(tmp_path):
    """Quaternius Enemy_2Legs_Gun: the gun's skin lives in a bind frame scaled 7.6x (its inverse
    bind matrices compensate, so it is valid glTF): kept as stored, the mesh is far larger than
    the skeleton; align_skins brings the gun back to where skinning puts it."""
    path, gun = gltf_faults.scaled_skin_glb(tmp_path / "gun.glb")
    assert validate_glb(path, strict_bind=False) == []
    raw, rig = read_gltf_skin(path, weld=False)
    al, _ = read_gltf_skin(path, weld=False, align_skins=True)
    assert rig.meta["skins"] == [0, 1]
    np.testing.assert_allclose(rig.joints, gltf_faults.JOINTS, atol=1e-6)  # from skin 0, the first
    ext = lambda v: np.ptp(v, axis=0).max()
    joint_ext = ext(rig.joints)
    assert ext(raw.vertices) > 4 * joint_ext and ext(al.vertices) < 1.5 * joint_ext
    np.testing.assert_allclose(raw.vertices[-8:], gun * gltf_faults.SCALE, atol=1e-5)
    np.testing.assert_allclose(al.vertices[-8:], gun, atol=1e-6)
    np.testing.assert_array_equal(al.vertices[:-8], raw.vertices[:-8])  # skin 0 is the reference


def test_gltf_reader_errors(tmp_path, skinned):
    v, f, rig = skinned
    with pytest.raises(PdtError, match="not found"):
        read_gltf_skin(tmp_path / "none.glb")
    (tmp_path / "empty.glb").write_bytes(b"")
    with pytest.raises(PdtError, match="empty"):
        read_gltf_skin(tmp_path / "empty.glb")
    (tmp_path / "junk.glb").write_bytes(b"not a gltf at all")
    with pytest.raises(PdtError, match="neither a GLB"):
        read_gltf_skin(tmp_path / "junk.glb")
    plain = tmp_path / "plain.glb"
    plain.write_bytes(trimesh.creation.box().export(file_type="glb"))
    with pytest.raises(PdtError, match="no skinned mesh") as exc:
        read_gltf_skin(plain)
    assert str(plain) in _one_line(exc)
    good = write_glb(tmp_path / "good.glb", v, f, rig)
    data = good.read_bytes()
    (tmp_path / "trunc.glb").write_bytes(data[: len(data) // 2])
    with pytest.raises(PdtError, match="truncated"):
        read_gltf_skin(tmp_path / "trunc.glb")
    doc, binary = _unpack(good)
    doc["accessors"][0]["sparse"] = {"count": 1}
    _pack(tmp_path / "sparse.glb", doc, binary)
    with pytest.raises(PdtError, match="sparse accessors are not supported"):
        read_gltf_skin(tmp_path / "sparse.glb")
    doc, binary = _unpack(good)
    doc["accessors"][0]["count"] += 10
    _pack(tmp_path / "over.glb", doc, binary)
    with pytest.raises(PdtError, match="run past the end"):
        read_gltf_skin(tmp_path / "over.glb")


# ---------------------------------------------------------------------------------------------
# GLB writer + validator


def _unpack(path):
    data = Path(path).read_bytes()
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + jlen])
    blen = struct.unpack_from("<I", data, 20 + jlen)[0]
    return doc, data[28 + jlen : 28 + jlen + blen]


def _pack(path, doc, binary):
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    binary = binary + b"\0" * (-len(binary) % 4)
    doc["buffers"][0]["byteLength"] = len(binary)
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    total = 28 + len(js) + len(binary)
    Path(path).write_bytes(struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<II", len(js), 0x4E4F534A) + js
                           + struct.pack("<II", len(binary), 0x004E4942) + binary)
    return Path(path)


def _add_accessor(doc, binary, arr, ctype, typ, stride=None, **extra):
    """Append `arr` as a new buffer view (optionally strided) + accessor; returns (binary, index)."""
    arr = np.ascontiguousarray(arr)
    if stride is not None:  # pad each element to `stride` bytes
        row = arr.reshape(len(arr), -1).view(np.uint8).reshape(len(arr), -1)
        padded = np.zeros((len(arr), stride), dtype=np.uint8)
        padded[:, : row.shape[1]] = row
        data = padded.tobytes()
    else:
        data = arr.tobytes()
    binary = binary + b"\0" * (-len(binary) % 4)
    view = {"buffer": 0, "byteOffset": len(binary), "byteLength": len(data)}
    if stride is not None:
        view["byteStride"] = stride
    doc["bufferViews"].append(view)
    doc["accessors"].append({"bufferView": len(doc["bufferViews"]) - 1, "componentType": ctype,
                             "count": len(arr), "type": typ, **extra})
    return binary + data, len(doc["accessors"]) - 1


def _top4(w):
    out = np.zeros_like(w)
    idx = np.argsort(-w, axis=1, kind="stable")[:, :4]
    np.put_along_axis(out, idx, np.take_along_axis(w, idx, axis=1), axis=1)
    return out / out.sum(1, keepdims=True)


def test_write_glb_round_trip(tmp_path, skinned):
    v, f, rig = skinned
    assert ((rig.weights > 0).sum(1) > 4).any()  # the top-4 cut matters
    p = write_glb(tmp_path / "char.glb", v, f, rig)
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".")]
    assert validate_glb(p) == []
    mesh, back = read_gltf_skin(p, weld=False)
    assert back.names == rig.names
    np.testing.assert_allclose(back.joints, rig.joints, atol=1e-6)
    np.testing.assert_array_equal(back.parents, rig.parents)
    assert [tuple(b) for b in back.bones] == [tuple(b) for b in rig.bones]
    np.testing.assert_allclose(mesh.vertices, v, atol=1e-6)
    np.testing.assert_array_equal(mesh.faces, f)
    np.testing.assert_allclose(back.weights.sum(1), 1.0, atol=1e-12)
    np.testing.assert_allclose(back.weights, _top4(rig.weights), atol=1e-6)
    assert ((back.weights > 0).sum(1) <= 4).all()
    # welding a clean mesh changes nothing
    welded, _ = read_gltf_skin(p)
    assert welded.vertices.shape == v.shape
    # structure: the armature holding the joint root, and beside it at the scene root the mesh
    # node, which uses the skin
    doc, _ = _unpack(p)
    j = len(rig.names)
    assert len(doc["nodes"]) == j + 2 and doc["scenes"][0]["nodes"] == [0, j + 1]
    assert doc["nodes"][0]["children"] == [1]
    assert doc["nodes"][j + 1] == {"name": "Mesh", "mesh": 0, "skin": 0}
    assert doc["skins"][0]["skeleton"] == 1
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    assert doc["accessors"][attrs["JOINTS_0"]]["componentType"] == 5123
    assert doc["accessors"][attrs["WEIGHTS_0"]]["componentType"] == 5126
    assert "min" in doc["accessors"][attrs["POSITION"]] and "NORMAL" in attrs
    assert all(bv["byteOffset"] % 4 == 0 for bv in doc["bufferViews"])
    assert p.stat().st_size % 4 == 0
    # another parser agrees on the geometry
    scene = trimesh.load(p, process=False)
    geom = next(iter(scene.geometry.values()))
    np.testing.assert_allclose(np.sort(geom.vertices, axis=0), np.sort(v, axis=0), atol=1e-6)


def test_write_glb_several_roots_and_edge_cases(tmp_path, shape):
    v, f = shape
    rig = _rig(vertices=v, roots=2)
    p = write_glb(tmp_path / "two.glb", v, f, rig, normals=False)
    assert validate_glb(p) == []
    doc, _ = _unpack(p)
    assert len(doc["nodes"]) == len(rig.names) + 2  # no fake joint
    assert "skeleton" not in doc["skins"][0] and doc["nodes"][0]["children"] == [1, 6]
    assert doc["scenes"][0]["nodes"] == [0, 7]
    assert "NORMAL" not in doc["meshes"][0]["primitives"][0]["attributes"]
    _, back = read_gltf_skin(p)
    assert back.parents.tolist() == rig.parents.tolist()
    # a weightless vertex is bound to its nearest joint
    w = rig.weights.copy()
    w[0] = 0
    rig0 = Rig(rig.names, rig.joints, rig.parents, None, w)
    _, back = read_gltf_skin(write_glb(tmp_path / "w0.glb", v, f, rig0), weld=False)
    assert back.weights[0].max() == 1.0
    assert np.argmax(back.weights[0]) == np.argmin(np.linalg.norm(rig.joints - v[0], axis=1))
    with pytest.raises(PdtError, match="no skin weights"):
        write_glb(tmp_path / "x.glb", v, f, _rig())
    with pytest.raises(PdtError, match="weights for"):
        write_glb(tmp_path / "x.glb", v[:-1], f[:1], rig)
    with pytest.raises(PdtError, match="out of range"):
        write_glb(tmp_path / "x.glb", v, f + len(v), rig)
    assert not (tmp_path / "x.glb").exists()


def test_validate_glb_reports_corruption(tmp_path, skinned):
    v, f, rig = skinned
    good = write_glb(tmp_path / "good.glb", v, f, rig)
    data = good.read_bytes()
    doc, binary = _unpack(good)
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]

    def variant(name, edit):
        d, b = json.loads(json.dumps(doc)), binary
        b = edit(d, b) or b
        return validate_glb(_pack(tmp_path / f"{name}.glb", d, b))

    (tmp_path / "trunc.glb").write_bytes(data[:-100])
    assert any("length" in p for p in validate_glb(tmp_path / "trunc.glb"))
    (tmp_path / "tiny.glb").write_bytes(data[:10])
    assert validate_glb(tmp_path / "tiny.glb")
    (tmp_path / "magic.glb").write_bytes(b"GLTF" + data[4:])
    assert any("magic" in p for p in validate_glb(tmp_path / "magic.glb"))
    assert validate_glb(tmp_path / "none.glb") == [f"{tmp_path / 'none.glb'}: file not found"]

    def grow(d, b):
        d["accessors"][attrs["POSITION"]]["count"] += 1
    assert any("run past" in p for p in variant("count", grow))

    def bad_view(d, b):
        d["accessors"][attrs["NORMAL"]]["bufferView"] = 99
    assert any("bufferView 99 does not exist" in p for p in variant("view", bad_view))

    def bad_type(d, b):
        d["accessors"][attrs["JOINTS_0"]]["componentType"] = 5126
    assert any("JOINTS_0" in p for p in variant("ctype", bad_type))

    def bad_joint(d, b):
        acc = d["accessors"][attrs["JOINTS_0"]]
        off = d["bufferViews"][acc["bufferView"]]["byteOffset"]
        b = bytearray(b)
        b[off : off + 2] = struct.pack("<H", 77)
        return bytes(b)
    assert any("joint index 77" in p for p in variant("joint", bad_joint))

    def bad_weight(d, b):
        acc = d["accessors"][attrs["WEIGHTS_0"]]
        off = d["bufferViews"][acc["bufferView"]]["byteOffset"]
        b = bytearray(b)
        b[off : off + 4] = struct.pack("<f", 5.0)
        return bytes(b)
    assert any("not summing to 1" in p for p in variant("weight", bad_weight))

    def bad_index(d, b):
        acc = d["accessors"][doc["meshes"][0]["primitives"][0]["indices"]]
        off = d["bufferViews"][acc["bufferView"]]["byteOffset"]
        b = bytearray(b)
        b[off : off + 4] = struct.pack("<I", 10**6)
        return bytes(b)
    assert any("out of range" in p for p in variant("index", bad_index))

    def bad_ibm(d, b):
        d["nodes"][2]["translation"] = [5.0, 5.0, 5.0]
    assert any("inverse bind matrices" in p for p in variant("ibm", bad_ibm))

    def bad_minmax(d, b):
        d["accessors"][attrs["POSITION"]]["max"] = [9.0, 9.0, 9.0]
    assert any("min/max" in p for p in variant("minmax", bad_minmax))

    def bad_child(d, b):
        d["nodes"][1]["children"].append(1)
    assert variant("cycle", bad_child)


KHRONOS = Path(__file__).parents[2] / "tools" / "gltf-validator"


def _khronos_node() -> str:
    """node, with the Khronos glTF Validator installed in tools/gltf-validator. Skips when either
    is missing, except in CI (CI=true), where that is a failure: .ci/run installs both."""
    node = shutil.which("node")
    if node is None or not (KHRONOS / "node_modules" / "gltf-validator" / "package.json").is_file():
        missing = ("node" if node is None else
                   f"the glTF validator in {KHRONOS / 'node_modules'} (npm ci --prefix tools/gltf-validator)")
        if os.environ.get("CI") == "true":
            pytest.fail(f"{missing} is missing in CI; .ci/run installs it")
        pytest.skip(f"{missing} not found")
    return node


def _khronos_report(path) -> dict:
    """The Khronos glTF Validator's report on `path` (its JSON: issues.numErrors, numWarnings, messages)."""
    proc = subprocess.run([_khronos_node(), str(KHRONOS / "validate.mjs"), str(path)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode in (0, 1), f"the validator failed on {path}: {proc.stderr.strip()}"
    return json.loads(proc.stdout)


def test_khronos_validator_accepts_our_glb(tmp_path, shape):
    """A procedural character rigged from its given joints, written as `pdt rig` writes it, and
    the several-roots fixture without normals: no error and no warning from the official
    validator (NODE_SKINNED_MESH_NON_ROOT was one: the skinned mesh node belongs at the scene
    root, outside the armature), and pdt's own reader still gets the rig back."""
    from pdt.rigging.app import rig as rig_mesh
    from pdt.rigging.app import write_rig
    from pdt.data.characters import characters

    _khronos_node()  # skips (or fails, in CI) before any work when the validator is missing
    char, truth = characters(1, seed=3)[0]
    result = rig_mesh(Mesh(char.vertices, char.faces), joints=truth.joints)
    (glb,) = write_rig(result, tmp_path / "character.glb")
    v, f = shape
    several = write_glb(tmp_path / "two_roots.glb", v, f, _rig(vertices=v, roots=2), normals=False)
    for path in (glb, several):
        report = _khronos_report(path)
        issues = report["issues"]
        listed = "; ".join(f"{m['code']} ({['error', 'warning', 'info', 'hint'][m['severity']]}) at "
                           f"{m.get('pointer', '-')}: {m['message']}" for m in issues["messages"])
        assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, \
            f"{path.name}, validator {report.get('validatorVersion')}: {listed}"
        assert validate_glb(path) == []
    mesh, back = read_gltf_skin(glb, weld=False)
    assert back.names == result.rig.names
    np.testing.assert_allclose(back.joints, result.rig.joints, atol=1e-5)
    np.testing.assert_array_equal(back.parents, result.rig.parents)
    np.testing.assert_allclose(mesh.vertices, char.vertices, atol=1e-6)
    np.testing.assert_array_equal(mesh.faces, char.faces)


def test_gltf_reader_strided_normalised_and_gltf_json(tmp_path, skinned):
    v, f, rig = skinned
    good = write_glb(tmp_path / "good.glb", v, f, rig)
    ref_mesh, ref = read_gltf_skin(good, weld=False)
    doc, binary = _unpack(good)
    prim = doc["meshes"][0]["primitives"][0]
    w = np.array(ref.weights)
    top = np.argsort(-w, axis=1)[:, :4]
    # POSITION in a strided view, WEIGHTS_0 as normalised UNSIGNED_BYTE, a second set JOINTS_1/WEIGHTS_1
    binary, prim["attributes"]["POSITION"] = _add_accessor(
        doc, binary, v.astype("<f4"), 5126, "VEC3", stride=16, min=list(v.min(0)), max=list(v.max(0)))
    tw = np.take_along_axis(w, top, axis=1)
    q = np.round(tw[:, :2] / tw[:, :2].sum(1, keepdims=True) * 255)
    q[:, 1] = 255 - q[:, 0]
    binary, prim["attributes"]["WEIGHTS_0"] = _add_accessor(
        doc, binary, np.c_[q, np.zeros((len(v), 2))].astype("u1"), 5121, "VEC4", normalized=True)
    binary, prim["attributes"]["JOINTS_0"] = _add_accessor(doc, binary, top.astype("<u2"), 5123, "VEC4")
    binary, prim["attributes"]["JOINTS_1"] = _add_accessor(doc, binary, top.astype("<u2"), 5123, "VEC4")
    binary, prim["attributes"]["WEIGHTS_1"] = _add_accessor(doc, binary, np.zeros((len(v), 4), "<f4"), 5126, "VEC4")
    p = _pack(tmp_path / "variants.glb", doc, binary)
    assert validate_glb(p) == []
    mesh, back = read_gltf_skin(p, weld=False)
    np.testing.assert_allclose(mesh.vertices, ref_mesh.vertices, atol=0)
    expect = np.zeros_like(w)
    np.put_along_axis(expect, top[:, :2], q / 255.0, axis=1)
    np.testing.assert_allclose(back.weights, expect, atol=1e-12)
    # the same document as .gltf JSON, buffer as a data uri and as an external .bin
    import base64

    doc, binary = _unpack(good)
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(binary).decode()
    (tmp_path / "embedded.gltf").write_text(json.dumps(doc))
    doc["buffers"][0]["uri"] = "char%20data.bin"
    (tmp_path / "char data.bin").write_bytes(binary)
    (tmp_path / "external.gltf").write_text(json.dumps(doc))
    for name in ("embedded.gltf", "external.gltf"):
        mesh, back = read_gltf_skin(tmp_path / name, weld=False)
        np.testing.assert_array_equal(mesh.vertices, ref_mesh.vertices)
        np.testing.assert_array_equal(back.weights, ref.weights)
    (tmp_path / "char data.bin").unlink()
    with pytest.raises(PdtError, match="not found"):
        read_gltf_skin(tmp_path / "external.gltf")


# ---------------------------------------------------------------------------------------------
# rig JSON


def test_rig_json_round_trip_and_errors(tmp_path, skinned):
    _, _, rig = skinned
    rig = Rig(rig.names, rig.joints, [-1, 0, 1, 1, 1, -1], [True, True, False, True, True, False])
    p = write_rig_json(tmp_path / "rig.json", rig)
    doc = json.loads(p.read_text())
    assert set(doc["joints"][0]) == {"name", "position", "parent", "deforming"}
    assert doc["bones"] == [[rig.names[a], rig.names[b]] for a, b in rig.bones]
    back = read_rig_json(p)
    assert back.names == rig.names and back.parents.tolist() == rig.parents.tolist()
    np.testing.assert_array_equal(back.joints, rig.joints)
    np.testing.assert_array_equal(back.deforming, rig.deforming)
    bad = tmp_path / "bad.json"
    for content, match in [
        ("{", "not valid JSON"),
        ('{"joints": []}', "no 'joints'"),
        ('{"joints": [{"name": "a"}]}', "lacks a name or a position"),
        ('{"joints": [{"name": "a", "position": [0, 0, NaN]}]}', "finite"),
        ('{"joints": [{"name": "a", "position": [0, 0, 0], "parent": "b"}]}', "unknown parent"),
        ('{"joints": [{"name": "a", "position": [0, 0, 0]}, {"name": "a", "position": [0, 0, 0]}]}', "twice"),
        ('{"joints": [{"name": "a", "position": [0, 0, 0], "parent": "b"}, '
         '{"name": "b", "position": [0, 0, 0], "parent": "a"}]}', "cycle"),
        ('{"joints": [{"name": "a", "position": [0, 0, 0]}, {"name": "b", "position": [0, 0, 0], "parent": "a"}],'
         ' "bones": []}', "disagree"),
    ]:
        bad.write_text(content)
        with pytest.raises(PdtError, match=match) as exc:
            read_rig_json(bad)
        assert str(bad) in _one_line(exc)


@pytest.mark.parametrize("rigs", roots("rigs"))
def test_rig_json_reads_the_oracle_joint_files(rigs):
    # the Dolphin has helper joints that deform nothing: its flags are not all true
    stem = rigs / "quaternius_fbx2glb" / "Dragon" if is_shared(rigs) else rigs / "quaternius_glb" / "fish_pack" / "Dolphin"
    rig = read_rig_json(f"{stem}_joints.json")
    _, ref = read_gltf_skin(f"{stem}.glb")
    assert rig.names == ref.names and rig.parents.tolist() == ref.parents.tolist()
    np.testing.assert_array_equal(rig.deforming, ref.deforming)


# ---------------------------------------------------------------------------------------------
# ModelsResource-RigNetv1 layout + load_rigged_shape


def _fake_dataset(root, shape, ids=("11", "12", "13")):
    v, f = shape
    rig = _rig(vertices=v)
    for sub_mesh, sub_rig in (("obj", "rig_info"), ("obj_remesh", "rig_info_remesh")):
        (root / sub_mesh).mkdir(parents=True, exist_ok=True)
        (root / sub_rig).mkdir(parents=True, exist_ok=True)
        for i in ids:
            lines = [f"v {a:.6f} {b:.6f} {c:.6f}" for a, b, c in v]
            lines += ["vt 0 0", "vt 1 0", "vt 0 1"]  # texture coordinates must not split vertices
            lines += [f"f {a + 1}/1 {b + 1}/2 {c + 1}/3" for a, b, c in f]
            (root / sub_mesh / f"{i}.obj").write_text("\n".join(lines) + "\n")
            write_rignet(root / sub_rig / f"{i}.txt", rig)
    (root / "train_final.txt").write_text("11\n12\n")
    (root / "val_final.txt").write_text("13\n\n")
    (root / "test_final.txt").write_text("13\n")
    return rig


def test_rignet_dataset_layout(tmp_path, shape):
    root = tmp_path / "ModelsResource-RigNetv1"
    _fake_dataset(root, shape)
    train = rignet_dataset(root)
    assert train == [(root / "obj_remesh" / "11.obj", root / "rig_info_remesh" / "11.txt"),
                     (root / "obj_remesh" / "12.obj", root / "rig_info_remesh" / "12.txt")]
    assert rignet_dataset(root, "val", remesh=False) == [(root / "obj" / "13.obj", root / "rig_info" / "13.txt")]
    assert len(rignet_dataset(root, "test")) == 1
    with pytest.raises(PdtError, match="split 'dev'"):
        rignet_dataset(root, "dev")
    with pytest.raises(PdtError, match="dataset folder not found"):
        rignet_dataset(tmp_path / "nowhere")
    (root / "train_final.txt").write_text("11\n12\n98\n99\n")
    with pytest.raises(PdtError, match=r"2 of 4 ids lack their files \(first missing: .*98\.obj\)") as exc:
        rignet_dataset(root)
    _one_line(exc)
    (root / "rig_info_remesh" / "13.txt").unlink()
    with pytest.raises(PdtError, match="1 of 1 ids.*13.txt"):
        rignet_dataset(root, "test")
    (root / "test_final.txt").unlink()
    with pytest.raises(PdtError, match="split file not found"):
        rignet_dataset(root, "test", remesh=False)
    import shutil

    shutil.rmtree(root / "obj")
    with pytest.raises(PdtError, match="obj: folder not found"):
        rignet_dataset(root, "val", remesh=False)


def test_load_rigged_shape(tmp_path, shape, skinned):
    v, f, rig = skinned
    root = tmp_path / "ds"
    _fake_dataset(root, shape)
    mesh_path, rig_path = rignet_dataset(root)[0]
    mesh, r = load_rigged_shape(mesh_path, rig_path)
    assert isinstance(mesh, Mesh) and mesh.vertices.shape == v.shape  # vt did not split vertices
    np.testing.assert_array_equal(mesh.faces, f)
    np.testing.assert_allclose(mesh.vertices, v, atol=1e-6)
    assert r.names == rig.names and r.weights.shape == (len(v), len(rig.names))
    glb = write_glb(tmp_path / "c.glb", v, f, rig)
    mesh, r = load_rigged_shape(glb)
    assert len(mesh.vertices) == len(v) and r.names == rig.names
    write_rig_json(tmp_path / "r.json", rig)
    _, r = load_rigged_shape(mesh_path, tmp_path / "r.json")
    assert r.weights is None and r.names == rig.names
    with pytest.raises(PdtError, match="needs a rig file"):
        load_rigged_shape(mesh_path, None)
    with pytest.raises(PdtError, match="carries its own skin"):
        load_rigged_shape(glb, rig_path)
    with pytest.raises(PdtError, match="unknown rig file type"):
        load_rigged_shape(mesh_path, tmp_path / "r.yaml")
    small = Rig(rig.names, rig.joints, rig.parents, None, rig.weights[:10])
    write_rignet(tmp_path / "small.txt", small)
    _, r = load_rigged_shape(mesh_path, tmp_path / "small.txt")  # fewer skin lines: zero rows
    assert r.weights.shape[0] == len(v) and (r.weights[10:] == 0).all()
    with pytest.raises(PdtError, match="not found"):
        load_rigged_shape(tmp_path / "none.obj", rig_path)


# ---------------------------------------------------------------------------------------------
# optional: Blender imports our GLB


def test_blender_imports_our_glb(tmp_path, skinned):
    bpy = pytest.importorskip("bpy")
    v, f, rig = skinned
    p = write_glb(tmp_path / "char.glb", v, f, rig)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(p))
    arm = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    # (the importer may add an "Icosphere" bone display shape: take the mesh node we wrote)
    meshes = [o for o in bpy.context.scene.objects if o.type == "MESH" and o.name.startswith("Mesh")]
    assert len(arm) == 1 and len(meshes) == 1
    assert sorted(b.name for b in arm[0].data.bones) == sorted(rig.names)
    heads = {b.name: np.array(b.head_local) for b in arm[0].data.bones}
    # Blender converts glTF's y-up to z-up: (x, y, z) -> (x, -z, y)
    for name, j in zip(rig.names, rig.joints):
        np.testing.assert_allclose(heads[name], [j[0], -j[2], j[1]], atol=1e-5)
    parents = {b.name: (b.parent.name if b.parent else None) for b in arm[0].data.bones}
    assert parents == {n: (rig.names[p] if p >= 0 else None) for n, p in zip(rig.names, rig.parents)}
    obj = meshes[0]
    assert {g.name for g in obj.vertex_groups} <= set(rig.names)
    assert any(m.type == "ARMATURE" and m.object == arm[0] for m in obj.modifiers)
    group_names = {g.index: g.name for g in obj.vertex_groups}
    sums = np.array([sum(g.weight for g in vert.groups) for vert in obj.data.vertices])
    assert len(sums) == len(v)
    np.testing.assert_allclose(sums, 1.0, atol=1e-5)
    vert0 = obj.data.vertices[0]
    got = {group_names[g.group]: g.weight for g in vert0.groups if g.weight > 0}
    want = {rig.names[k]: x for k, x in enumerate(_top4(rig.weights)[0]) if x > 0}
    assert got.keys() == want.keys()
    np.testing.assert_allclose([got[k] for k in want], list(want.values()), atol=1e-5)


def test_gltf_skin_in_its_scene_frame_matches_load_mesh(tmp_path, skinned):
    """A file converted from FBX keeps its bind space Z-up and x100 and turns it to Y-up in a node
    above the mesh and the joints. frame="scene" (what training and evaluation read, via
    load_character) applies that node, so the character stands as `load_mesh`, and so `pdt rig`,
    sees it; frame="bind" (the default) keeps the stored positions."""
    from pdt.data.rigged import load_character
    from pdt.geometry.io import load_mesh
    from pdt.geometry.normalize import fit_unit_box

    v, f, rig = skinned
    doc, binary = _unpack(write_glb(tmp_path / "char.glb", v, f, rig))
    scene = doc["scenes"][doc.get("scene", 0)]
    s = np.sqrt(0.5)  # -90 degrees about x, as Blender's FBX import leaves it, and a x100 scale
    doc["nodes"].append({"name": "Armature", "rotation": [-s, 0.0, 0.0, s], "scale": [100.0] * 3,
                         "translation": [1.0, 2.0, 3.0], "children": list(scene["nodes"])})
    scene["nodes"] = [len(doc["nodes"]) - 1]
    path = _pack(tmp_path / "turned.glb", doc, binary)
    a = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]) * 100.0  # the node's matrix: y -> -z, z -> y

    bind_mesh, bind_rig = read_gltf_skin(path, weld=False)
    np.testing.assert_allclose(bind_mesh.vertices, v, atol=1e-6)
    np.testing.assert_allclose(bind_rig.joints, rig.joints, atol=1e-6)
    mesh, back = read_gltf_skin(path, weld=False, frame="scene")
    np.testing.assert_allclose(mesh.vertices, v @ a.T + [1, 2, 3], atol=1e-4)
    np.testing.assert_allclose(back.joints, rig.joints @ a.T + [1, 2, 3], atol=1e-4)
    np.testing.assert_array_equal(mesh.faces, f)  # a rotation and a scale: no mirroring
    np.testing.assert_allclose(back.meta["scene_transform"][0][:3], a[0], atol=1e-9)
    np.testing.assert_allclose(back.weights, bind_rig.weights)
    seen = load_mesh(path)  # the command's view of the same file
    np.testing.assert_allclose(seen.vertices.min(0), mesh.vertices.min(0), atol=1e-4)
    np.testing.assert_allclose(seen.vertices.max(0), mesh.vertices.max(0), atol=1e-4)
    shape, unit_rig = load_character(path)
    welded, _ = read_gltf_skin(path, frame="scene")
    np.testing.assert_allclose(shape.vertices, fit_unit_box(welded.vertices).apply(welded.vertices), atol=1e-6)
    head = rig.names.index("head")
    assert unit_rig.joints[head, 2] < unit_rig.joints[0, 2] - 0.1  # the head (y in bind space) now at -z
    with pytest.raises(ValueError, match="frame"):
        read_gltf_skin(path, frame="world")
    doc["nodes"][-1]["scale"] = [100.0, 0.0, 100.0]  # a flattening node: one error line, no bad geometry
    flat = _pack(tmp_path / "flat.glb", doc, binary)
    with pytest.raises(PdtError, match="singular or non-finite transform"):
        load_character(flat)
    assert len(read_gltf_skin(flat)[0].vertices) == len(read_gltf_skin(path)[0].vertices)  # bind space still reads


@pytest.mark.parametrize("rigs", roots("rigs"))
def test_characters_are_read_in_the_frame_pdt_rig_sees(rigs):
    """Training and evaluation (load_character) read a character where `load_mesh`, and so `pdt rig`,
    puts the same file: the same bounding box. In bind space the converted Quaternius characters lie
    on their back (head along +z); as read, the shared bipeds' heads are above their feet (+y)."""
    from pdt.data.rigged import load_character
    from pdt.geometry.io import load_mesh

    for row in manifest(rigs)[:4]:
        path = rigs / row["file"]
        mesh, _ = read_gltf_skin(path, frame="scene")
        seen = load_mesh(path)
        extent = np.ptp(seen.vertices, axis=0).max()
        np.testing.assert_allclose(mesh.vertices.min(0), seen.vertices.min(0), atol=0.005 * extent, err_msg=row["file"])
        np.testing.assert_allclose(mesh.vertices.max(0), seen.vertices.max(0), atol=0.005 * extent, err_msg=row["file"])
    if not is_shared(rigs):
        return
    for name in ("quaternius_fbx2glb/Female_Dress", "quaternius_glb/modular_men/Worker",
                 "quaternius_glb/platformer_game_pack/Character"):
        path = rigs / f"{name}.glb"
        _, bind = read_gltf_skin(path)
        _, rig = load_character(path)
        low = [n.lower() for n in rig.names]
        head = next(i for i, n in enumerate(low) if "head" in n and "end" not in n and "top" not in n)
        feet = [i for i, n in enumerate(low) if "foot" in n or "toe" in n]
        up_bind = bind.joints[head] - bind.joints[feet].mean(0)
        up = rig.joints[head] - rig.joints[feet].mean(0)
        assert np.argmax(np.abs(up_bind)) == 2, name
        assert np.argmax(np.abs(up)) == 1 and up[1] > 0, name
