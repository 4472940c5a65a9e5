"""Artist-mesh data: welding against the lowpoly manifest, world-space scenes, finding, splitting,
preprocessing and its cache."""

import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from pdt.data.artist import (
    check_quality,
    count_components,
    find_meshes,
    load_artist_mesh,
    preprocess,
    shape_name,
    split_by_file,
    weld,
)
from pdt.data.shape import Shape
from pdt.geometry.io import load_mesh
from real_data import is_shared, manifest, roots


@pytest.mark.parametrize("lowpoly", roots("lowpoly"))
def test_manifest_counts_reproduced_for_every_shipped_mesh(lowpoly):
    rows = manifest(lowpoly)
    assert len(rows) == (243 if is_shared(lowpoly) else 9)
    mismatches = []
    start = time.perf_counter()
    for row in rows:
        path = lowpoly / row["file"]
        mesh = load_mesh(path, require_faces=True)
        unique, faces, inverse = weld(mesh.vertices, mesh.faces)
        got = {"vertex_count": len(unique), "face_count": len(faces), "components": count_components(faces)}
        for key, value in got.items():
            if value != int(row[key]):
                mismatches.append(f"{row['file']}: {key} {value}, manifest {row[key]}")
        assert inverse.shape == (len(mesh.vertices),)
        np.testing.assert_allclose(unique[inverse], mesh.vertices, atol=1e-5 * np.ptp(mesh.vertices, axis=0).max())
    elapsed = time.perf_counter() - start
    assert not mismatches, f"{len(mismatches)} mismatches:\n" + "\n".join(mismatches)
    assert elapsed < 40, f"loading and welding all meshes took {elapsed:.1f} s"


@pytest.mark.parametrize("lowpoly", roots("lowpoly"))
def test_load_artist_mesh_shipped(lowpoly):
    row = manifest(lowpoly)[0]
    shape = load_artist_mesh(lowpoly / row["file"], root=lowpoly)
    assert shape.name == row["file"]
    assert len(shape.targets) == int(row["vertex_count"])
    np.testing.assert_array_equal(shape.targets, shape.vertices)
    assert np.ptp(shape.vertices, axis=0).max() == pytest.approx(1.0)
    assert np.abs(shape.vertices).max() <= 0.5 + 1e-12
    assert check_quality(shape) is None


def _box_scene_glb(path: Path) -> None:
    """Two boxes: one at the origin, one scaled x2 and translated by (10, 0, 0)."""
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(), node_name="a", geom_name="box_a")
    m = np.diag([2.0, 2.0, 2.0, 1.0])
    m[:3, 3] = [10.0, 0.0, 0.0]
    scene.add_geometry(trimesh.creation.box(), node_name="b", geom_name="box_b", transform=m)
    path.write_bytes(scene.export(file_type="glb"))


def test_glb_scene_node_transforms_applied(tmp_path):
    path = tmp_path / "scene.glb"
    _box_scene_glb(path)
    raw = load_mesh(path, require_faces=True)
    xs = np.sort(np.unique(np.round(raw.vertices[:, 0], 6)))
    np.testing.assert_allclose(xs, [-0.5, 0.5, 9.0, 11.0])  # second box: scaled, then moved
    shape = load_artist_mesh(path, root=tmp_path)
    assert shape.name == "scene.glb"
    assert len(shape.targets) == 16 and len(shape.faces) == 24
    assert count_components(shape.faces) == 2
    # unit box of the world-space union: x spans -0.5 .. 11 -> side 11.5
    np.testing.assert_allclose(np.sort(np.unique(np.round(shape.vertices[:, 0], 9))),
                               np.round((np.array([-0.5, 0.5, 9.0, 11.0]) - 5.25) / 11.5, 9))


def test_weld_hand_made_case():
    # two triangles sharing an edge, stored as a split seam; a near-duplicate within tol, one
    # beyond it, and a sliver triangle that collapses
    v = np.array([
        [0, 0, 0], [1, 0, 0], [0, 1, 0],               # triangle 0
        [1, 0, 0], [1 + 5e-6, 1, 0], [0, 1 + 2e-6, 0],  # triangle 1: v3 == v1, v5 ~ v2 (2e-6 < 1e-5)
        [0, 0, 3e-5],                                   # 3e-5 from v0: kept apart
        [0, 0, 0], [0, 0, 1e-6],                        # triangle 2 with v0, v7, v8: degenerate
    ], dtype=float)
    f = np.array([[0, 1, 2], [3, 4, 5], [0, 7, 8], [0, 6, 1]])
    unique, faces, inverse = weld(v, f, tol_rel=1e-5)  # extent 1 + 5e-6 -> tol ~1e-5
    np.testing.assert_array_equal(inverse, [0, 1, 2, 1, 3, 2, 4, 0, 0])
    np.testing.assert_array_equal(unique, v[[0, 1, 2, 4, 6]])  # first occurrence keeps its position
    np.testing.assert_array_equal(faces, [[0, 1, 2], [1, 3, 2], [0, 4, 1]])  # degenerate dropped
    # tol 0: exact duplicates only
    unique0, _, _ = weld(v, f, tol_rel=0.0)
    assert len(unique0) == 7
    # a chain of points each within tol of the next welds into one (connected components)
    chain = np.array([[0, 0, 0], [0.8e-5, 0, 0], [1.6e-5, 0, 0], [1, 1, 1]])
    assert len(weld(chain, np.array([[0, 1, 3]]))[0]) == 2


def test_check_quality_rejections():
    cube = trimesh.creation.box()
    ok = Shape(cube.vertices, cube.faces, cube.vertices, "cube")
    assert check_quality(ok) is None
    assert "more than 4" in check_quality(ok, max_vertices=4)
    soup_v = np.concatenate([cube.vertices[f] + 3 * i for i, f in enumerate(cube.faces)])
    soup = Shape(soup_v, np.arange(len(soup_v)).reshape(-1, 3), soup_v, "soup")
    assert "12 connected components" in check_quality(soup, max_components=8)
    flat_v = np.concatenate([cube.vertices, [[0.1, 0.1, 0.1]] * 3])
    flat_f = np.concatenate([cube.faces[:2], np.array([[8, 9, 10]] * 5) ])
    flat = Shape(flat_v, flat_f, flat_v, "slivers")
    assert "zero area" in check_quality(flat)


def test_split_deterministic_and_stable():
    paths = [Path(f"set/mesh_{i:04d}.glb") for i in range(400)]
    a = split_by_file(paths, seed=3, test_fraction=0.2, val_fraction=0.1)
    b = split_by_file(list(reversed(paths)), seed=3, test_fraction=0.2, val_fraction=0.1)
    assert {k: set(v) for k, v in a.items()} == {k: set(v) for k, v in b.items()}
    assert sum(len(v) for v in a.values()) == 400 and not set(a["test"]) & set(a["train"])
    assert 50 < len(a["test"]) < 110 and 20 < len(a["val"]) < 65
    # adding files never moves an existing one
    more = split_by_file(paths + [Path(f"set/extra_{i}.glb") for i in range(100)], seed=3, test_fraction=0.2, val_fraction=0.1)
    for side in a:
        assert set(a[side]) <= set(more[side])
    # another seed gives another split; names relative to root do not depend on the location
    assert set(split_by_file(paths, seed=4, test_fraction=0.2)["test"]) != set(split_by_file(paths, seed=3, test_fraction=0.2)["test"])
    here = split_by_file([Path("/x/data") / p for p in paths], seed=3, test_fraction=0.2, root="/x/data")
    there = split_by_file([Path("/y/copy") / p for p in paths], seed=3, test_fraction=0.2, root="/y/copy")
    assert [p.relative_to("/x/data") for p in here["test"]] == [p.relative_to("/y/copy") for p in there["test"]]


def test_find_meshes_objaverse_layout_and_list_file(tmp_path):
    glbs = tmp_path / "objaverse" / "glbs"
    box = trimesh.creation.box()
    uids = {"000-001": ["aaa111", "bbb222"], "000-002": ["ccc333"]}
    for shard, names in uids.items():
        (glbs / shard).mkdir(parents=True)
        for uid in names:
            (glbs / shard / f"{uid}.glb").write_bytes(box.export(file_type="glb"))
    (glbs / "000-001" / ".partial.glb").write_bytes(b"x")  # hidden: skipped
    (tmp_path / "objaverse" / "object-paths.json").write_text("{}")  # not a mesh
    found = find_meshes(tmp_path / "objaverse")
    assert [shape_name(p) for p in found] == ["aaa111", "bbb222", "ccc333"]
    assert find_meshes(glbs) == found
    shape = load_artist_mesh(found[0], root=tmp_path)
    assert shape.name == "aaa111"

    other = tmp_path / "other"
    other.mkdir()
    box.export(other / "Cube.OBJ")
    listing = tmp_path / "lists" / "train.txt"
    listing.parent.mkdir()
    listing.write_text(f"# meshes\n../other/Cube.OBJ\n\n{found[2]}\n../missing.ply\n")
    listed = find_meshes(listing)
    assert set(listed) == {other / "Cube.OBJ", found[2], tmp_path / "missing.ply"}
    assert find_meshes(tmp_path / "other") == [other / "Cube.OBJ"]
    assert len(find_meshes([listing, other])) == 3


def test_preprocess_rejects_broken_and_caches(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    trimesh.creation.box().export(data / "cube.ply")
    trimesh.creation.icosphere(subdivisions=1).export(data / "ball.obj")
    (data / "broken.glb").write_bytes(b"glTF this is not")
    _box_scene_glb(data / "scene.glb")
    paths = find_meshes(data)
    cache = tmp_path / "cache"
    shapes, rejected = preprocess(paths, cache, workers=0, root=data, max_vertices=20, progress=False)
    assert [s.name for s in shapes] == ["cube.ply", "scene.glb"]
    assert set(rejected) == {str(data / "broken.glb"), str(data / "ball.obj")}
    assert "broken.glb" in rejected[str(data / "broken.glb")] and "cannot be parsed" in rejected[str(data / "broken.glb")]
    assert "42 vertices, more than 20" in rejected[str(data / "ball.obj")]
    files = sorted(p.name for p in cache.iterdir())
    assert len(files) == 2 and files[0].endswith(".npz")

    # second call reads the cache: the build is not run again
    import pdt.data.artist as artist

    def boom(*args, **kwargs):
        raise AssertionError("cache not used")

    original, artist._run = artist._run, boom
    try:
        again, rejected_again = preprocess(paths, cache, workers=0, root=data, max_vertices=20, progress=False)
    finally:
        artist._run = original
    assert [s.name for s in again] == ["cube.ply", "scene.glb"] and rejected_again == rejected
    np.testing.assert_array_equal(again[1].targets, shapes[1].targets)

    # other options or another file set: a new cache file, not the stale one
    preprocess(paths, cache, workers=0, root=data, max_vertices=64, progress=False)
    shapes3, _ = preprocess(paths[:2], cache, workers=0, root=data, max_vertices=64, progress=False)
    assert len(list(cache.glob("*.npz"))) == 3 and [s.name for s in shapes3] == ["ball.obj"]


def test_preprocess_parallel_matches_serial(tmp_path):
    data = tmp_path / "d"
    data.mkdir()
    for i in range(3):
        trimesh.creation.icosphere(subdivisions=i).export(data / f"s{i}.stl")
    (data / "empty.off").write_bytes(b"")
    serial, rej_s = preprocess(find_meshes(data), tmp_path / "c1", workers=0, root=data, progress=False)
    parallel, rej_p = preprocess(find_meshes(data), tmp_path / "c2", workers=2, root=data, progress=False)
    assert [s.name for s in serial] == [s.name for s in parallel] == ["s0.stl", "s1.stl", "s2.stl"]
    assert rej_s == rej_p and "empty" in rej_s[str(data / "empty.off")]
    for a, b in zip(serial, parallel):
        np.testing.assert_array_equal(a.targets, b.targets)


def test_preprocess_densify_keeps_artist_targets_on_a_dense_surface(tmp_path):
    """data.densify: the surface is a dense remake (no artist vertex among its vertices, many more
    faces), normalised on its own; the targets are still the artist's 8 corners in that frame; the
    option builds a cache of its own beside the plain one."""
    data = tmp_path / "data"
    data.mkdir()
    trimesh.creation.box(extents=(2.0, 1.0, 0.5)).export(data / "slab.ply")
    paths = find_meshes(data)
    plain, _ = preprocess(paths, tmp_path / "c", workers=0, root=data, progress=False)
    dense, rejected = preprocess(paths, tmp_path / "c", workers=0, root=data, progress=False, densify=24)
    assert not rejected and len(plain) == len(dense) == 1
    assert len(list((tmp_path / "c").glob("*.npz"))) == 2  # two caches, one per option
    p, d = plain[0], dense[0]
    assert len(d.faces) > 20 * len(p.faces) and len(d.targets) == 8
    # no artist corner survives as a vertex of the dense surface, which lies within a cell of the box
    gap = np.min(np.linalg.norm(d.vertices[None] - d.targets[:, None], axis=2), axis=1)
    assert gap.min() > 1e-4 and gap.max() < 2.5 / 24
    # the frame is the dense surface's own unit box (as pdt.sample normalises its input), and the
    # artist's corners, mapped by the same normalisation, span that box to within a cell
    ext = d.vertices.max(axis=0) - d.vertices.min(axis=0)
    assert abs(ext.max() - 1.0) < 1e-9
    np.testing.assert_allclose(d.vertices.min(axis=0) + d.vertices.max(axis=0), 0.0, atol=1e-9)
    assert abs(np.ptp(d.targets, axis=0).max() - 1.0) < 1.0 / 24
