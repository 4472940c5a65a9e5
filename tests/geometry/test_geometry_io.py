import numpy as np
import pytest
import trimesh

from pdt.errors import PdtError
from pdt.geometry.io import Mesh, atomic_write, load_mesh, load_points_ply, save_mesh, save_points_ply


def _box() -> Mesh:
    m = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    return Mesh(np.asarray(m.vertices, float), np.asarray(m.faces, np.int64))


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".glb", ".off", ".stl"])
def test_mesh_round_trip(tmp_path, suffix):
    mesh = _box()
    path = save_mesh(tmp_path / f"box{suffix}", mesh)
    back = load_mesh(path, require_faces=True)
    assert not back.is_point_cloud
    assert back.vertices.dtype == np.float64 and back.faces.dtype == np.int64
    # same surface: every loaded triangle matches an original triangle (as a set of corners)
    def tris(m):
        return sorted(tuple(sorted(map(tuple, np.round(m.vertices[f], 5)))) for f in m.faces)
    assert tris(back) == tris(mesh)


def test_glb_scene_transforms_applied(tmp_path):
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(), transform=trimesh.transformations.translation_matrix([10, 0, 0]))
    scene.add_geometry(trimesh.creation.box())
    path = tmp_path / "scene.glb"
    scene.export(path)
    mesh = load_mesh(path)
    assert len(mesh.faces) == 24
    assert np.isclose(mesh.vertices[:, 0].max(), 10.5) and np.isclose(mesh.vertices[:, 0].min(), -0.5)


def test_point_clouds(tmp_path):
    pts = np.random.default_rng(0).normal(size=(50, 3))
    np.save(tmp_path / "p.npy", pts)
    np.savetxt(tmp_path / "p.xyz", pts)
    save_points_ply(tmp_path / "p.ply", pts)
    for name in ("p.npy", "p.xyz", "p.ply"):
        m = load_mesh(tmp_path / name)
        assert m.is_point_cloud and m.vertices.shape == (50, 3)
        np.testing.assert_allclose(m.vertices, pts, atol=1e-6 * 5)
        with pytest.raises(PdtError, match="is a point cloud; this needs a mesh with faces"):
            load_mesh(tmp_path / name, require_faces=True)


@pytest.mark.parametrize("binary", [True, False])
def test_points_ply_round_trip_with_extra(tmp_path, binary):
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1, 1, size=(30, 3))
    extra = {"size": rng.integers(0, 100, 30), "score": rng.random(30)}
    save_points_ply(tmp_path / "e.ply", pts, extra, binary=binary)
    back, got = load_points_ply(tmp_path / "e.ply")
    np.testing.assert_allclose(back, pts.astype(np.float32))
    assert set(got) == {"size", "score"}
    np.testing.assert_array_equal(got["size"], extra["size"])
    np.testing.assert_allclose(got["score"], extra["score"].astype(np.float32))
    # trimesh reads it too
    assert len(trimesh.load(tmp_path / "e.ply").vertices) == 30


@pytest.mark.parametrize(
    "name,content,message",
    [
        ("empty.obj", b"", "empty"),
        ("garbage.ply", bytes(range(256)) * 4, "not a PLY file"),
        ("nan.obj", b"v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n", "NaN"),
        ("novert.obj", b"# nothing here\n", "no vertices"),
        ("bad.npy", b"\x93NUMPY garbage", "cannot be read"),
        ("badface.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "cannot be parsed as OBJ"),
        ("zero.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "index 0"),
        ("short.obj", b"v 0 0\n", "fewer than 3 coordinates"),
        ("oob.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "out of range"),
        ("binary.obj", bytes(range(256)) * 4, "no vertices"),
        ("bad.xyz", b"1 2 three\n", "cannot be parsed"),
        ("thing.abc", b"1 2 3", "unsupported file type"),
    ],
)
def test_bad_input_raises_clear_error(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(PdtError, match=message) as info:
        load_mesh(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(PdtError, match="not found"):
        load_mesh(tmp_path / "nope.obj")


def test_face_index_out_of_range(tmp_path):
    path = tmp_path / "oob.off"
    path.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    with pytest.raises(PdtError):
        load_mesh(path)


def test_atomic_write_leaves_nothing_when_writer_raises(tmp_path):
    def broken(tmp):
        tmp.write_text("partial")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        atomic_write(tmp_path / "out.txt", broken)
    assert list(tmp_path.iterdir()) == []
    # an existing file is left untouched
    (tmp_path / "out.txt").write_text("old")
    with pytest.raises(RuntimeError):
        atomic_write(tmp_path / "out.txt", broken)
    assert (tmp_path / "out.txt").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]
    atomic_write(tmp_path / "out.txt", lambda tmp: tmp.write_text("new"))
    assert (tmp_path / "out.txt").read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_save_rejects_bad_points(tmp_path):
    with pytest.raises(PdtError):
        save_points_ply(tmp_path / "x.ply", np.array([[0, 0, np.nan]]))
    with pytest.raises(PdtError):
        save_points_ply(tmp_path / "x.ply", np.zeros((3, 2)))
    assert list(tmp_path.iterdir()) == []


def test_obj_texture_seams_do_not_split_vertices(tmp_path):
    """Every face corner has its own texture coordinate (a seam everywhere): trimesh's OBJ loader
    splits the 8 cube vertices into 36; pdt keeps one vertex per `v` record, so the mesh stays
    closed (every edge shared by two faces)."""
    box = trimesh.creation.box()
    lines = [f"v {x} {y} {z}" for x, y, z in box.vertices]
    lines += [f"vt {k / 36} {1 - k / 36}" for k in range(36)] + ["vn 0 0 1"]
    lines += [f"f {a + 1}/{3 * i + 1}/1 {b + 1}/{3 * i + 2}/1 {c + 1}/{3 * i + 3}/1" for i, (a, b, c) in enumerate(box.faces)]
    path = tmp_path / "uv.obj"
    path.write_text("\n".join(lines) + "\n")
    assert len(trimesh.load(path, process=False).vertices) == 36  # the behaviour this avoids
    m = load_mesh(path)
    np.testing.assert_array_equal(m.vertices, box.vertices)
    np.testing.assert_array_equal(m.faces, box.faces)
    assert trimesh.Trimesh(m.vertices, m.faces, process=False).is_watertight


def test_obj_polygons_negative_indices_groups_and_points(tmp_path):
    path = tmp_path / "mixed.obj"
    path.write_text("o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\ng b\nv 0 0 1 1.0\n"
                    "f 1/1/1 2//2 -1\nv 1 1 1\nf 1 2 5 4\nl 1 2\n")
    m = load_mesh(path)
    assert m.vertices.shape == (5, 3)
    # negative indices count back from the vertices defined so far; the quad is fan-triangulated
    assert m.faces.tolist() == [[0, 1, 2], [0, 1, 3], [0, 1, 4], [0, 4, 3]]
    cloud = tmp_path / "cloud.obj"
    cloud.write_text("v 0 0 0\nv 1 0 0\n")
    assert load_mesh(cloud).is_point_cloud
    with pytest.raises(PdtError, match="point cloud"):
        load_mesh(cloud, require_faces=True)


def test_one_obj_reader_for_faces_and_lines(tmp_path):
    """`read_obj_records` parses the kinds asked for and only counts the others: the mesh reader
    never fails on `l` records, the polyline reader never on `f` records."""
    from pdt.geometry.io import read_obj_records

    path = tmp_path / "both.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nl 1 2 3 1\nv 1 1 1\nl -1 -2\nl 1 9\n")
    rec = read_obj_records(path, "vf")
    assert rec.counts == {"v": 4, "f": 1, "l": 3} and rec.lines is None
    assert rec.faces.tolist() == [[0, 1, 2]] and len(rec.vertices) == 4
    assert read_obj_records(path, "").vertices is None  # counting only
    with pytest.raises(PdtError, match="an l element indexes a vertex out of range"):
        read_obj_records(path, "vl")
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\nl 1 2 3 1\nv 1 1 1\nl -1 -2\n")
    rec = read_obj_records(path, "vl")
    assert [idx.tolist() for idx in rec.lines] == [[0, 1, 2, 0], [3, 2]]
    with pytest.raises(PdtError, match="cannot be parsed as OBJ"):
        read_obj_records(path, "vf")
    path.write_bytes(b"# caf\xe9\nv 0 0 0\nl 1\n")
    assert read_obj_records(path, "vl").counts["l"] == 1  # comments in any encoding
    with pytest.raises(PdtError, match="not a text OBJ file"):
        read_obj_records(path, "vl", strict_text=True)


def test_ply_header_is_read_whole(tmp_path):
    """The one PLY header parser reads the whole header, however long its comments."""
    from pdt.geometry.io import read_ply_header

    path = tmp_path / "long.ply"
    path.write_text("ply\nformat ascii 1.0\ncomment " + "x" * 70000 + "\nelement vertex 1\nproperty float x\n"
                    "property float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\n"
                    "end_header\n1 2 3\n")
    fmt, elements, body = read_ply_header(path)
    assert fmt == "ascii" and [(name, count) for name, count, _ in elements] == [("vertex", 1), ("face", 0)]
    assert body == b"1 2 3\n" and load_mesh(path).vertices.tolist() == [[1, 2, 3]]
    with pytest.raises(PdtError, match="list properties on face"):
        read_ply_header(path, allow_lists=False)
