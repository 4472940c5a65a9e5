"""Constrained QEM: locked vertices survive exactly, outputs stay manifold, on real and synthetic meshes."""
import numpy as np
import pytest
import trimesh

from pdt.errors import PdtError
from pdt.geometry.io import load_mesh
from pdt.geometry.qem import constrained_qem, qem
from real_data import FIXTURES, manifest


def _edges_manifold(faces):
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return counts.max() <= 2


def _watertight_shipped(lowpoly, n=4):
    rows = [r for r in manifest(lowpoly) if r["watertight"] == "1"
            and r["components"] == "1" and 30 <= int(r["vertex_count"]) <= 400]
    return [lowpoly / r["file"] for r in rows[:n]]


@pytest.mark.parametrize("index", range(4))
def test_real_mesh_keeps_artist_vertices(index):
    # the first four such meshes of ../shared/data/lowpoly (Kenney's castle door, stairs, walls; CC0),
    # committed under tests/fixtures with the same manifest rows
    path = _watertight_shipped(FIXTURES / "lowpoly")[index]
    m = load_mesh(path, require_faces=True)
    tm = trimesh.Trimesh(m.vertices, m.faces)  # merges duplicate positions (UV seams)
    k = len(tm.vertices)
    dense = tm.subdivide().subdivide()  # the original vertices keep indices 0..k-1
    assert np.allclose(dense.vertices[:k], tm.vertices)
    assert dense.is_watertight
    r = constrained_qem(dense.vertices, dense.faces, np.arange(k))
    # all unlocked vertices go but for the rare one whose every collapse would break topology or flip a face
    assert k <= len(r.vertices) <= k + max(1, k // 50), (len(r.vertices), k)
    assert np.array_equal(r.vertices[r.locked], np.asarray(tm.vertices)), "locked vertices exactly kept"
    assert np.array_equal(r.vertices, np.asarray(dense.vertices)[r.source_index]), "outputs are input vertices"
    out = trimesh.Trimesh(r.vertices, r.faces, process=False)
    assert _edges_manifold(r.faces) and out.is_watertight, "manifold and closed like the input"


def test_noisy_sphere_random_locks_and_plain_qem():
    ico = trimesh.creation.icosphere(4)
    v = np.asarray(ico.vertices) * (1 + 0.02 * np.random.default_rng(0).standard_normal((len(ico.vertices), 1)))
    f = np.asarray(ico.faces)
    locked = np.random.default_rng(1).choice(len(v), 60, replace=False)
    r = constrained_qem(v, f, locked)
    assert len(r.vertices) == 60 and np.array_equal(r.vertices[r.locked], v[np.sort(locked)])
    assert trimesh.Trimesh(r.vertices, r.faces, process=False).is_watertight
    plain = qem(v, f, target_faces=len(r.faces))
    assert len(plain.faces) <= len(r.faces) and trimesh.Trimesh(plain.vertices, plain.faces, process=False).is_watertight
    # plain QEM is free to drop the locked set: it keeps far fewer of them
    assert np.isin(locked, plain.source_index).sum() < 60


def test_target_face_count():
    ico = trimesh.creation.icosphere(4)
    r = constrained_qem(ico.vertices, ico.faces, np.arange(10), target_faces=1000)
    assert len(r.faces) <= 1000 and len(r.faces) > 900
    assert np.isin(np.arange(10), r.source_index).all()


def test_open_mesh_and_components():
    grid = trimesh.creation.box().subdivide().subdivide()
    keep = grid.face_normals[:, 2] < 0.9  # remove the top: an open box
    open_box = trimesh.Trimesh(grid.vertices, grid.faces[keep])
    open_box.remove_unreferenced_vertices()
    second = open_box.copy()
    second.apply_translation((3, 0, 0))
    both = trimesh.util.concatenate([open_box, second])
    corners = np.flatnonzero(np.all(np.isclose(np.abs(both.vertices - [[0, 0, 0]]), 0.5) |
                                    np.isclose(np.abs(both.vertices - [[3, 0, 0]]), 0.5), axis=1))
    r = constrained_qem(both.vertices, both.faces, corners)
    out = trimesh.Trimesh(r.vertices, r.faces, process=False)
    assert len(out.split(only_watertight=False)) == 2, "components kept"
    assert not out.is_watertight, "the openings stay open"
    assert np.isin(corners, r.source_index).all() and _edges_manifold(r.faces)


def test_bad_input():
    with pytest.raises(PdtError, match="faces"):
        constrained_qem(np.zeros((3, 3)), np.zeros((0, 3), dtype=int), [])
    with pytest.raises(PdtError, match="finite"):
        constrained_qem(np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]), np.array([[0, 1, 2]]), [])
    with pytest.raises(PdtError, match="out of range"):
        constrained_qem(np.eye(3), np.array([[0, 1, 2]]), [5])


def test_non_manifold_input_keeps_every_part():
    a = trimesh.creation.box().subdivide().subdivide()
    b = a.copy()
    b.apply_translation((1, 1, 0))
    both = trimesh.util.concatenate([a, b])
    both.merge_vertices()  # the cubes now share the edge x = y = 0.5: its pieces have four faces
    e = np.sort(both.edges, axis=1)
    assert np.unique(e, axis=0, return_counts=True)[1].max() == 4, "non-manifold input"
    v = both.vertices
    corners = np.flatnonzero(np.all(np.isclose(np.abs(v - np.floor(v + 0.5)), 0.5), axis=1))
    assert len(corners) == 14  # 8 + 8, two shared
    r = constrained_qem(both.vertices, both.faces, corners)
    assert np.array_equal(r.vertices[r.locked], both.vertices[np.sort(corners)])
    assert len(r.vertices) == 14, "all unlocked vertices collapsed"
    out = trimesh.Trimesh(r.vertices, r.faces, process=False)
    assert out.area == pytest.approx(both.area, rel=1e-6), "no face dropped: both cubes kept whole"


@pytest.mark.parametrize("jitter", [0.0, None])
def test_tolerance_holds_on_exactly_degenerate_flat_parts(monkeypatch, jitter):
    # a procedural artist shape densified on a 24^3 grid and split at exact edge midpoints: its flat parts
    # are full of exactly collinear and coplanar vertices. On exact positions OpenMesh's Hausdorff module
    # let input vertices end up 1.89 times its tolerance from the output; on the jittered positions that
    # _one_pass hands it, every input vertex stays within it, and the output is still made of exact inputs.
    import pdt.geometry.qem as q
    from scipy.spatial import cKDTree

    from pdt.data.artist_procedural import artist_shapes
    from pdt.geometry.densify import densify
    from pdt.remesh.fidelity import _closest

    if jitter is not None:
        monkeypatch.setattr(q, "JITTER", jitter)
    shape = artist_shapes(1, seed=2)[0]
    v, f = densify(shape.vertices, shape.faces, resolution=24)
    v, f = trimesh.remesh.subdivide(v, f)
    assert len(f) > 6000  # 8,096 with the libraries of 2026-12-24
    locked = np.unique(cKDTree(v).query(shape.vertices)[1])
    tol = 0.006 * float(np.linalg.norm(np.ptp(v, axis=0)))
    r = constrained_qem(v, f, locked, tolerance=tol, relax=())
    worst = _closest(v, r.vertices, r.faces)[0].max() / tol
    if jitter == 0.0:  # the control: exact positions, the failure this guards against
        assert worst > 1.5, worst
    else:
        assert worst <= 1.0, worst
        assert np.array_equal(r.vertices, np.asarray(v)[r.source_index]), "outputs are exact input vertices"
        assert np.array_equal(r.vertices[r.locked], np.asarray(v)[locked])
