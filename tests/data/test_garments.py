"""GarmentCode garments: segmentation files, vertex order, seams, boundary loops, line samples."""

import csv
from pathlib import Path

import numpy as np
import pytest

from pdt.data.garments import (
    Garment,
    build_garment,
    chain_edges,
    default_segmentation_path,
    find_garments,
    garment_shape,
    garment_shapes,
    line_samples,
    load_garment,
    mesh_edges,
    read_segmentation,
)
from pdt.errors import PdtError
from pdt.geometry.io import read_obj
from pdt.geometry.normalize import fit_unit_box
from real_data import garment_roots, is_shared, write_procedural_garments
from segment_helpers import segment_distances


def check_structure(g: Garment) -> dict:
    """The invariants every garment satisfies; returns its counts."""
    edges, counts = mesh_edges(g.faces)
    boundary = {tuple(e) for e in edges[counts == 1].tolist()}
    assert {tuple(e) for e in g.boundary_edges.tolist()} == boundary
    # boundary loops are closed and use every boundary edge exactly once
    used = []
    for loop in g.boundary_loops:
        assert len(loop) >= 3
        nxt = np.roll(loop, -1)
        used += [tuple(sorted(e)) for e in zip(loop.tolist(), nxt.tolist())]
    assert sorted(used) == sorted(boundary)
    # seam edges are mesh edges whose ends share a stitch id
    seam = g.seam_mask
    all_edges = {tuple(e) for e in edges.tolist()}
    for a, b in g.seam_edges.tolist():
        assert (a, b) in all_edges and set(g.labels[a]) & set(g.labels[b])
    for a, b in g.bridge_edges.tolist():
        assert (a, b) in all_edges and seam[a] and seam[b]
    # every seam vertex is on a line: an end of a seam (or bridge) edge, or on the boundary
    on_boundary = np.zeros(len(g.vertices), bool)
    on_boundary[g.boundary_edges.ravel()] = True
    strict = np.zeros(len(g.vertices), bool)
    strict[g.seam_edges.ravel()] = True
    bridged = strict.copy()
    bridged[g.bridge_edges.ravel()] = True
    assert not (seam & ~bridged & ~on_boundary).any()
    lone = int((seam & ~strict & ~on_boundary).sum())
    # the lines cover each seam, bridge and boundary edge exactly once, along mesh edges
    line_pairs = [tuple(sorted(e)) for line in g.lines for e in zip(line[:-1].tolist(), line[1:].tolist())]
    assert len(line_pairs) == len(set(line_pairs))
    assert set(line_pairs) == {tuple(e) for e in g.line_edges().tolist()}
    return {
        "seam_vertices": int(seam.sum()),
        "seam_edges": len(g.seam_edges),
        "bridges": len(g.bridge_edges),
        "lone": lone,
        "boundary_edges": len(g.boundary_edges),
        "boundary_loops": len(g.boundary_loops),
        "seam_lines": len(g.lines) - len(g.boundary_loops),
    }


# ---------------------------------------------------------------------------------------------
# the shipped garments


@pytest.fixture(scope="module", params=garment_roots())
def garments(request, tmp_path_factory):
    """A garment folder in the shared layout: procedural garments written here (every clone), and
    ../shared/data/garments where it is present."""
    if request.param is None:
        return write_procedural_garments(tmp_path_factory.mktemp("garments"))
    return request.param


@pytest.fixture(scope="module")
def shipped(garments):
    return [(mesh, seg, load_garment(mesh, seg)) for mesh, seg in find_garments(garments)]


def test_every_shipped_garment(shipped, garments):
    rows = {r["name"]: r for r in csv.DictReader(open(garments / "manifest.csv", newline=""))}
    assert sorted(rows) == sorted(g.name for _, _, g in shipped) and len(rows) == (12 if is_shared(garments) else 3)
    print()
    print(f"{'garment':18s} {'V':>6s} {'seamV':>6s} {'seamE':>6s} {'bridge':>6s} {'lone':>4s} {'bndE':>5s} {'loops':>5s} {'seamlines':>9s}")
    for mesh, seg, g in shipped:
        row = rows[g.name]
        # the OBJ has one `v` record per segmentation line, in the same order: no merging needed
        n_lines = len(seg.read_text().splitlines())
        assert sum(1 for line in open(mesh) if line.startswith("v ")) == n_lines == len(g.vertices)
        assert len(g.vertices) == int(row["vertices"]) and len(g.faces) == int(row["faces"])
        seam = g.seam_mask
        # the README: seam vertices come first in the file
        assert seam[: seam.sum()].all()
        c = check_structure(g)
        # seams and bridges are interior edges (used by two faces) on every shipped garment
        edges, counts = mesh_edges(g.faces)
        use = dict(zip(map(tuple, edges.tolist()), counts.tolist()))
        assert all(use[e] == 2 for e in map(tuple, np.concatenate([g.seam_edges, g.bridge_edges]).tolist()))
        assert c["seam_vertices"] == int(row["seam_vertices"])
        assert len(np.unique(g.boundary_edges)) == int(row["boundary_vertices"])
        # plausible counts: most seam vertices lie on strict seam edges; few bridges, few loops
        assert c["seam_edges"] >= 0.9 * c["seam_vertices"]
        assert c["bridges"] <= 0.05 * c["seam_edges"] and c["lone"] <= 2
        assert 2 <= c["boundary_loops"] <= 6
        print(
            f"{g.name:18s} {len(g.vertices):6d} {c['seam_vertices']:6d} {c['seam_edges']:6d} {c['bridges']:6d} "
            f"{c['lone']:4d} {c['boundary_edges']:5d} {c['boundary_loops']:5d} {c['seam_lines']:9d}"
        )


def test_shipped_line_samples_lie_on_seam_or_boundary_edges(shipped):
    for _, _, g in shipped:
        shape = garment_shape(g, 2048, seed=3)
        norm = fit_unit_box(g.vertices)
        assert np.allclose(shape.vertices, norm.apply(g.vertices))
        assert np.abs(shape.vertices).max() <= 0.5 + 1e-9
        assert shape.targets.shape == (2048, 3) and shape.name == g.name
        e = g.line_edges()
        d = segment_distances(shape.targets, shape.vertices[e[:, 0]], shape.vertices[e[:, 1]])
        assert d.max() < 1e-6, g.name
        # strict seams and boundaries alone also hold all but the bridge samples
        strict = np.concatenate([g.seam_edges, g.boundary_edges])
        d2 = segment_distances(shape.targets, shape.vertices[strict[:, 0]], shape.vertices[strict[:, 1]])
        assert (d2 < 1e-6).mean() > 0.97
        # length-weighted: the share of samples on the boundary matches its share of length
        length = lambda ed: np.linalg.norm(g.vertices[ed[:, 0]] - g.vertices[ed[:, 1]], axis=1).sum()
        expected = length(g.boundary_edges) / length(e)
        be = g.boundary_edges
        db = segment_distances(shape.targets, shape.vertices[be[:, 0]], shape.vertices[be[:, 1]])
        assert abs((db < 1e-9).mean() - expected) < 0.05


def test_garment_shapes_folder_and_determinism(garments):
    name = "shirt_mean" if is_shared(garments) else "proc_2_top"
    shapes = garment_shapes(garments / name, n_line_samples=64, seed=1)
    assert len(shapes) == 1 and shapes[0].name == name and shapes[0].targets.shape == (64, 3)
    again = garment_shapes(garments / name, n_line_samples=64, seed=1)
    assert np.array_equal(shapes[0].targets, again[0].targets)
    other = garment_shapes(garments / name, n_line_samples=64, seed=2)
    assert not np.array_equal(shapes[0].targets, other[0].targets)


# ---------------------------------------------------------------------------------------------
# synthetic garments: two panels of a 3 x 3 grid sharing the column x = 1


def _two_panels():
    """Panel A: x in {0, 1}, y in {0, 1, 2}... as a grid of 3 x 3 vertices over x in {0, .5, 1};
    panel B over x in {1, 1.5, 2}. Returns per-panel vertex lists and their triangles (local)."""

    def grid(x0):
        verts = [(x0 + 0.5 * i, float(j), 0.1 * (x0 + 0.5 * i) * j) for j in range(3) for i in range(3)]
        tris = []
        for j in range(2):
            for i in range(2):
                a, b, c, d = j * 3 + i, j * 3 + i + 1, (j + 1) * 3 + i, (j + 1) * 3 + i + 1
                tris += [(a, b, d), (a, d, c)]
        return verts, tris

    return grid(0.0), grid(1.0)


def _write_ply(path: Path, vertices, faces):
    lines = ["ply", "format ascii 1.0", f"element vertex {len(vertices)}", "property float x", "property float y",
             "property float z", f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    lines += [" ".join(f"{c:.6f}" for c in v) for v in vertices]
    lines += ["3 " + " ".join(str(i) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")


def _draped_fixture(tmp_path: Path):
    """A GarmentCodeData-style `_sim.ply`: seam vertices once per panel, panel B's copies in the
    reverse order and after all of panel A, plus the segmentation of the merged mesh."""
    (va, ta), (vb, tb) = _two_panels()
    a_seam = [2, 5, 8]  # x = 1 in panel A
    b_seam = [0, 3, 6]  # x = 1 in panel B
    order_a = a_seam + [k for k in range(9) if k not in a_seam]
    order_b = b_seam[::-1] + [k for k in range(9) if k not in b_seam]
    ply_vertices = [va[k] for k in order_a] + [vb[k] for k in order_b]
    pos_a = {k: i for i, k in enumerate(order_a)}
    pos_b = {k: 9 + i for i, k in enumerate(order_b)}
    faces = [tuple(pos_a[k] for k in t) for t in ta] + [tuple(pos_b[k] for k in t) for t in tb]
    mesh = tmp_path / "rand_TEST_sim.ply"
    _write_ply(mesh, ply_vertices, faces)
    # merged, first occurrence: A's seam, A's others, B's others (B's seam copies merge away)
    labels = ["stitch_0"] * 3 + ["panel_a"] * 6 + ["panel_b"] * 6
    (tmp_path / "rand_TEST_sim_segmentation.txt").write_text("\n".join(labels) + "\n")
    return mesh, ply_vertices


def test_draped_ply_duplicates_merge_in_first_occurrence_order(tmp_path):
    mesh, ply_vertices = _draped_fixture(tmp_path)
    g = load_garment(mesh)
    assert g.name == "rand_TEST" and len(g.vertices) == 15 and len(g.faces) == 16
    # merged order = first occurrences: exactly the first 9 PLY vertices, then B's non-seam ones
    expected = np.array(ply_vertices[:9] + ply_vertices[12:])
    assert np.allclose(g.vertices, expected, atol=1e-6)
    seam = g.seam_mask
    assert np.array_equal(np.flatnonzero(np.isclose(g.vertices[:, 0], 1.0)), np.flatnonzero(seam))
    assert all(g.labels[i] == ["panel_a"] for i in np.flatnonzero(g.vertices[:, 0] < 0.9))
    assert all(g.labels[i] == ["panel_b"] for i in np.flatnonzero(g.vertices[:, 0] > 1.1))
    # the two panels are stitched: the seam column is interior, 2 seam edges along it
    assert sorted(map(tuple, g.seam_edges.tolist())) == [(0, 1), (1, 2)]
    edges, counts = mesh_edges(g.faces)
    seam_rows = [np.flatnonzero((edges == e).all(1))[0] for e in g.seam_edges]
    assert (counts[seam_rows] == 2).all()
    assert len(g.boundary_loops) == 1 and len(g.boundary_loops[0]) == 12
    c = check_structure(g)
    assert c["seam_lines"] == 1 and c["bridges"] == 0
    s = garment_shape(g, 500, seed=0)
    e = g.line_edges()
    assert segment_distances(s.targets, s.vertices[e[:, 0]], s.vertices[e[:, 1]]).max() < 1e-9


def test_vertex_count_mismatch_is_an_error(tmp_path):
    mesh, _ = _draped_fixture(tmp_path)
    seg = tmp_path / "rand_TEST_sim_segmentation.txt"
    seg.write_text("\n".join(["stitch_0"] * 3 + ["panel_a"] * 6 + ["panel_b"] * 5) + "\n")
    with pytest.raises(PdtError, match=r"18 vertices \(15 after merging duplicate positions\).*14 lines"):
        load_garment(mesh)


def test_obj_with_texture_coordinates_keeps_vertex_records(tmp_path):
    (va, ta), (vb, tb) = _two_panels()
    # a stitched OBJ: panel B reuses A's seam vertices; vt records split no vertex
    remap_b = {0: 2, 3: 5, 6: 8}
    verts = list(va) + [vb[k] for k in range(9) if k not in remap_b]
    idx_b = {k: remap_b.get(k) for k in range(9)}
    nxt = 9
    for k in range(9):
        if idx_b[k] is None:
            idx_b[k], nxt = nxt, nxt + 1
    faces = [t for t in ta] + [tuple(idx_b[k] for k in t) for t in tb]
    text = ["mtllib x.mtl"] + [f"v {x} {y} {z}" for x, y, z in verts]
    text += [f"vt {0.1 * i} 0.5" for i in range(3 * len(verts))]
    text += [f"f {a + 1}/{3 * a + 1} {b + 1}/{3 * b + 2} {c + 1}/{3 * c + 3}" for a, b, c in faces]
    mesh = tmp_path / "skirt_boxmesh.obj"
    mesh.write_text("\n".join(text) + "\n")
    labels = ["panel_a", "panel_a", "stitch_3", "panel_a", "panel_a", "stitch_3", "panel_a", "panel_a", "stitch_3"]
    labels += ["panel_b"] * 6
    (tmp_path / "skirt_sim_segmentation.txt").write_text("\n".join(labels))
    assert default_segmentation_path(mesh) == tmp_path / "skirt_sim_segmentation.txt"
    m = read_obj(mesh)
    v, f = m.vertices, m.faces
    assert np.allclose(v, verts) and np.array_equal(f, faces)
    g = load_garment(mesh)
    assert sorted(map(tuple, g.seam_edges.tolist())) == [(2, 5), (5, 8)]
    assert len(g.boundary_loops) == 1 and check_structure(g)["seam_lines"] == 1
    assert [p.name for p, _ in find_garments(tmp_path)] == ["skirt_boxmesh.obj"]
    assert len(garment_shapes(tmp_path, 16)) == 1


def test_quads_and_negative_indices_in_obj(tmp_path):
    p = tmp_path / "q.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf -4 -3 -2 -1\n")
    assert np.array_equal(read_obj(p).faces, [[0, 1, 2], [0, 2, 3]])


def test_boundary_loops_through_a_pinch_vertex():
    # two triangles touching at vertex 0 (a bow tie): one boundary vertex of degree 4
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], float)
    f = np.array([[0, 1, 2], [0, 3, 4]])
    g = build_garment(v, f, [["a"]] * 3 + [["b"]] * 2)
    assert sorted(len(loop) for loop in g.boundary_loops) == [3, 3]
    check_structure(g)


def test_chain_edges_splits_at_junctions():
    edges = np.array([[0, 1], [1, 2], [2, 3], [2, 4], [5, 6], [6, 7], [7, 5]])
    chains = chain_edges(edges)
    as_sets = sorted(tuple(c.tolist()) for c in chains)
    assert (0, 1, 2) in as_sets or (2, 1, 0) in as_sets
    assert len(chains) == 4
    cycle = [c for c in chains if 5 in c.tolist()][0]
    assert len(cycle) == 4 and cycle[0] == cycle[-1]


def test_line_samples_rng_and_errors():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    g = build_garment(v, [[0, 1, 2]], [["a"]] * 3)
    s1 = line_samples(g, 100, np.random.default_rng(5))
    assert np.array_equal(s1, line_samples(g, 100, 5))
    assert s1.shape == (100, 3)
    e = g.line_edges()
    assert segment_distances(s1, v[e[:, 0]], v[e[:, 1]]).max() < 1e-12


# ---------------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize(
    "content, message",
    [
        ("", "empty"),
        ("\n\n", "empty"),
        ("stitch_0\n\npanel\n", "line 2 has an empty label"),
        ("stitch_0,,stitch_1\n", "line 1 has an empty label"),
        ("stitch_0,front\n", "mixes stitch ids"),
        ("front,back\n", "several panel names"),
    ],
)
def test_bad_segmentation_files(tmp_path, content, message):
    p = tmp_path / "x_sim_segmentation.txt"
    p.write_text(content)
    with pytest.raises(PdtError, match=message) as info:
        read_segmentation(p)
    assert str(p) in str(info.value)


def test_segmentation_reading(tmp_path):
    p = tmp_path / "x_sim_segmentation.txt"
    p.write_text("stitch_0\nstitch_0, stitch_4\nleft_ftorso\n\n")
    assert read_segmentation(p) == [["stitch_0"], ["stitch_0", "stitch_4"], ["left_ftorso"]]
    binary = tmp_path / "b_sim_segmentation.txt"
    binary.write_bytes(b"\xff\xfe\x00stitch")
    with pytest.raises(PdtError, match="cannot be read"):
        read_segmentation(binary)
    with pytest.raises(PdtError, match="not found"):
        read_segmentation(tmp_path / "missing.txt")


def test_bad_meshes_and_folders(tmp_path):
    seg = tmp_path / "g_sim_segmentation.txt"
    seg.write_text("panel\n" * 3)
    with pytest.raises(PdtError, match="no garment mesh beside it"):
        find_garments(tmp_path)
    obj = tmp_path / "g_boxmesh.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(PdtError, match="point cloud; this needs a mesh with faces"):
        load_garment(obj)
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")
    with pytest.raises(PdtError, match="out of range"):
        load_garment(obj)
    obj.write_text("v 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(PdtError, match="cannot be parsed as OBJ"):
        load_garment(obj)
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert len(load_garment(obj).boundary_loops) == 1
    with pytest.raises(PdtError, match="segmentation file not found"):
        load_garment(obj, tmp_path / "nope.txt")
    with pytest.raises(PdtError, match="no garments found"):
        find_garments(_empty(tmp_path))
    with pytest.raises(PdtError, match="garment folder not found"):
        garment_shapes(tmp_path / "missing")


def _empty(tmp_path: Path) -> Path:
    d = tmp_path / "empty"
    d.mkdir()
    return d
