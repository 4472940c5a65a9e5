"""Feature snapping: keypoints near a corner, a crease or a flat patch of a dense mesh."""
import numpy as np
import pytest
import trimesh

from pdt.remesh.app import remesh, snap_to_vertices
from pdt.errors import PdtError
from pdt.remesh.features import face_planes, feature_rank, snap_to_features
from pdt.geometry.io import Mesh


CORNERS = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])


@pytest.fixture(scope="module")
def cube():
    """The box [-0.5, 0.5]^3 subdivided into about 12k triangles (sharp corners and creases)."""
    tm = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    for _ in range(5):
        tm = tm.subdivide()
    return np.asarray(tm.vertices), np.asarray(tm.faces)


def test_face_planes_drop_degenerate_faces():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], dtype=float)
    cen, nrm, area = face_planes(v, np.array([[0, 1, 2], [0, 1, 3]]))  # the second is a segment
    assert len(cen) == 1 and np.allclose(nrm[0], [0, 0, 1]) and np.isclose(area[0], 0.5)
    assert np.allclose(cen[0], [1 / 3, 1 / 3, 0])


def test_a_point_near_a_corner_lands_on_it(cube):
    v, f = cube
    rng = np.random.default_rng(0)
    corner = np.array([0.5, 0.5, 0.5])
    pts = corner + rng.uniform(-0.04, 0.0, (20, 3))  # inside the box, at most 0.07 from the corner
    out = snap_to_features(pts, v, f, radius=0.08)
    assert np.abs(out - corner).max() < 1e-6
    # plain nearest-vertex snapping without it misses the corner
    assert np.linalg.norm(v[snap_to_vertices(pts, v)] - corner, axis=1).max() > 0.01
    assert np.linalg.norm(v[snap_to_vertices(out, v)] - corner, axis=1).max() < 1e-9


def test_feature_rank_tells_corners_creases_flats_and_far_points_apart(cube):
    v, f = cube
    pts = np.array([[0.5, 0.5, 0.5], [0.5, 0.1, 0.5], [0.5, 0.1, 0.2], [3.0, 3.0, 3.0], [-0.49, -0.48, 0.5]])
    assert feature_rank(pts, v, f, 0.08).tolist() == [3, 2, 1, 0, 3]
    assert feature_rank(pts, v, f, 0.08, max_faces=3000).tolist() == [3, 2, 1, 0, 3]
    assert feature_rank(np.zeros((0, 3)), v, f, 0.08).shape == (0,)
    ball = trimesh.creation.icosphere(5, radius=0.5)  # smooth: one plane direction at this scale
    on = np.asarray(ball.vertices[::50])
    assert (feature_rank(on, np.asarray(ball.vertices), np.asarray(ball.faces), 0.08) == 1).all()
    with pytest.raises(PdtError):
        feature_rank(pts, v, np.zeros((0, 3), dtype=np.int64), 0.08)


def test_plane_quadrics_are_the_weighted_sums_they_are_defined_as(cube):
    """The sparse-product quadrics equal the module's sum, written out point by point."""
    from scipy.spatial import cKDTree

    from pdt.remesh.features import _quadrics

    v, f = cube
    cen, nrm, area = face_planes(v, f)
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-0.6, 0.6, (40, 3)), [[3.0, 3.0, 3.0]]])  # the last has no face near
    r, falloff = 0.08, 0.3
    A, b, counts = _quadrics(x, cKDTree(cen), cen, nrm, area, r, falloff)
    for k, p in enumerate(x):
        near = np.linalg.norm(cen - p, axis=1) <= r
        w = area[near] * np.exp(-((cen[near] - p) ** 2).sum(axis=1) / (2 * (falloff * r) ** 2))
        n = nrm[near]
        assert counts[k] == near.sum()
        assert np.allclose(A[k], (w[:, None, None] * n[:, :, None] * n[:, None, :]).sum(axis=0), atol=1e-12)
        residual = (n * cen[near]).sum(axis=1) - n @ p
        assert np.allclose(b[k], (w * residual) @ n, atol=1e-12)
    assert counts[-1] == 0 and not A[-1].any() and not b[-1].any() and counts[:-1].sum() > 0


def test_large_meshes_are_represented_by_faces_drawn_by_area(cube, monkeypatch):
    import pdt.remesh.features as features

    v, f = cube
    corner = np.array([0.5, -0.5, 0.5])
    pts = corner + np.random.default_rng(3).uniform(-0.04, 0.0, (2500, 3)) * [1, -1, 1]
    monkeypatch.setattr(features, "CHUNK", 1000)  # several chunks, the same answer
    out = features.snap_to_features(pts, v, f, radius=0.08, max_faces=3000)  # of 12288
    assert len(f) > 3000 and np.abs(out - corner).max() < 1e-6


def test_a_point_near_a_crease_moves_onto_it_and_not_along_it(cube):
    v, f = cube
    p = np.array([[0.47, 0.1, 0.46]])  # near the crease x = z = 0.5, mid-way along y
    out = snap_to_features(p, v, f, radius=0.08)[0]
    assert np.allclose(out[[0, 2]], 0.5, atol=1e-6), out
    assert abs(out[1] - 0.1) < 1e-6


def test_a_point_over_a_flat_patch_is_only_projected(cube):
    v, f = cube
    p = np.array([[0.1, -0.2, 0.53]])  # 0.03 above the face z = 0.5, far from its edges
    out = snap_to_features(p, v, f, radius=0.08)[0]
    assert np.allclose(out, [0.1, -0.2, 0.5], atol=1e-9)


def test_far_points_and_long_moves_stay_put(cube):
    v, f = cube
    far = np.array([[3.0, 3.0, 3.0]])  # no face within the radius
    assert np.array_equal(snap_to_features(far, v, f, radius=0.08), far)
    # a plane 0.1 away lies within a 0.2 radius, but a corner 0.5 away would be a move > radius:
    # the point may reach the plane, never farther than the radius from where it started
    p = np.array([[0.0, 0.0, 0.4]])
    out = snap_to_features(p, v, f, radius=0.2)
    assert np.linalg.norm(out - p) <= 0.2 + 1e-12
    assert len(snap_to_features(np.zeros((0, 3)), v, f, radius=0.1)) == 0


def test_bad_inputs_are_refused(cube):
    v, f = cube
    p = np.zeros((1, 3))
    with pytest.raises(PdtError, match="faces"):
        snap_to_features(p, v, np.zeros((0, 3), dtype=int), radius=0.1)
    with pytest.raises(PdtError, match="radius"):
        snap_to_features(p, v, f, radius=0.0)
    with pytest.raises(PdtError, match="finite"):
        snap_to_features(np.full((1, 3), np.nan), v, f, radius=0.1)
    with pytest.raises(PdtError, match="degenerate"):
        snap_to_features(p, np.zeros((3, 3)), np.array([[0, 1, 2]]), radius=0.1)


def test_remesh_snaps_given_keypoints_only_on_request(cube):
    v, f = cube
    corners = CORNERS
    rng = np.random.default_rng(1)
    off = corners - np.sign(corners) * rng.uniform(0.01, 0.04, corners.shape)  # a few hundredths inside
    mesh = Mesh(v * 4.0 + 1.0, f)  # not the unit box: the radius is scaled by the extent

    def worst(res):  # the largest distance from a corner to the nearest locked vertex
        return np.linalg.norm(mesh.vertices[res.locked][:, None] - (corners * 4 + 1)[None], axis=2).min(axis=0).max()

    plain = remesh(mesh, keypoints=off * 4.0 + 1.0)
    assert worst(plain) > 0.04 and np.allclose(plain.keypoints, off * 4.0 + 1.0)
    snapped = remesh(mesh, keypoints=off * 4.0 + 1.0, feature_snap=0.08)
    assert len(snapped.locked) == 8 and worst(snapped) < 1e-9
    assert np.abs(np.abs(snapped.keypoints - 1.0) - 2.0).max() < 1e-6, "the result holds the snapped keypoints"
    assert len(snapped.mesh.vertices) == 8  # the box itself
    with pytest.raises(PdtError, match="feature_snap"):
        remesh(mesh, keypoints=off, feature_snap=-1.0)


def _stand_in_model(monkeypatch, mesh, unit_points):
    """The sampler remesh calls (pdt.pipeline.sample) replaced by one that returns these transformed
    points (unit-box frame)."""
    from types import SimpleNamespace

    import pdt.remesh.app
    from pdt.geometry.normalize import fit_unit_box

    norm = fit_unit_box(mesh.vertices)
    stand_in = SimpleNamespace(points=norm.undo(unit_points), structure=norm.undo(unit_points[:3]), notes=[],
                               normalization=norm)
    monkeypatch.setattr(pdt.remesh.app, "sample", lambda *a, **k: stand_in)
    return SimpleNamespace(config=SimpleNamespace(sample=SimpleNamespace(threshold=0.015, min_cluster=3)))


def test_remesh_snaps_predicted_points_before_clustering(cube, monkeypatch):
    """Predicted points a few hundredths off a corner are too far apart to cluster at the
    threshold; snapped onto the corner they coincide, and each corner becomes one keypoint."""
    from pdt.geometry.normalize import fit_unit_box

    v, f = cube
    mesh = Mesh(v * 4.0 + 1.0, f)
    corners = CORNERS
    rng = np.random.default_rng(2)
    unit = np.repeat(corners, 5, axis=0) - np.sign(np.repeat(corners, 5, axis=0)) * rng.uniform(0.0, 0.04, (40, 3))
    model = _stand_in_model(monkeypatch, mesh, unit)
    stand_in_structure = fit_unit_box(mesh.vertices).undo(unit[:3])
    res = remesh(mesh, model=model)
    assert len(res.keypoints) == 8 and len(res.locked) == 8
    assert np.abs(np.abs(res.keypoints - 1.0) - 2.0).max() < 1e-6
    assert len(res.mesh.vertices) == 8
    off = remesh(mesh, model=model, feature_snap=0.0)  # without it: the sampler's own clusters
    assert np.allclose(off.keypoints, stand_in_structure)


def test_remesh_keeps_only_the_keypoints_at_corners(cube, monkeypatch):
    """Clumps at the 8 corners, one in the middle of a face and one mid-way along a crease: the
    last two would only add vertices to the box, and are dropped unless every keypoint is asked for."""
    v, f = cube
    mesh = Mesh(v * 4.0 + 1.0, f)
    rng = np.random.default_rng(5)
    spots = np.vstack([CORNERS, [[0.5, 0.1, 0.2], [0.5, 0.1, 0.5]]])
    unit = np.repeat(spots, 5, axis=0) + rng.normal(0.0, 0.002, (50, 3))
    model = _stand_in_model(monkeypatch, mesh, unit)
    res = remesh(mesh, model=model)
    assert len(res.keypoints) == 8 and np.abs(np.abs(res.keypoints - 1.0) - 2.0).max() < 1e-6
    assert len(res.mesh.vertices) == 8 and any("8 of 10 keypoints" in n for n in res.notes), res.notes
    every = remesh(mesh, model=model, corners=False)
    assert len(every.keypoints) == 10 and len(every.mesh.vertices) == 10


def test_a_smooth_input_keeps_every_keypoint(monkeypatch):
    ball = trimesh.creation.icosphere(5, radius=0.5)
    mesh = Mesh(np.asarray(ball.vertices), np.asarray(ball.faces))
    spots = np.asarray(ball.vertices[::400])
    unit = np.repeat(spots, 5, axis=0) + np.random.default_rng(6).normal(0.0, 0.002, (5 * len(spots), 3))
    res = remesh(mesh, model=_stand_in_model(monkeypatch, mesh, unit))
    assert len(res.keypoints) == len(spots) >= 20
    assert any("looks smooth" in n for n in res.notes), res.notes


def test_cli_feature_snap(cube, tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    from pdt.geometry.io import load_mesh, save_mesh, save_points_ply

    v, f = cube
    save_mesh(tmp_path / "cube.obj", Mesh(v, f))
    corners = CORNERS
    save_points_ply(tmp_path / "kp.ply", corners * 0.94)  # 0.03 inside along each axis
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[2] / "src"))

    def run(*args):
        return subprocess.run([sys.executable, "-m", "pdt.cli", "remesh", str(tmp_path / "cube.obj"), "--keypoints",
                               str(tmp_path / "kp.ply"), "--quiet", *args], capture_output=True, text=True, env=env,
                              timeout=300)

    r = run("-o", str(tmp_path / "low.obj"), "--feature-snap", "0.08")
    assert r.returncode == 0, r.stderr
    low = load_mesh(tmp_path / "low.obj", require_faces=True)
    assert len(low.vertices) == 8 and np.abs(np.abs(low.vertices) - 0.5).max() < 1e-9
    r = run("-o", str(tmp_path / "bad.obj"), "--feature-snap", "-1")
    assert r.returncode != 0 and "feature-snap" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "bad.obj").exists()


def test_refsnap_keypoints_find_the_corners_of_a_box(cube):
    """The no-network control of the evaluation: reference points snapped and clustered."""
    from pdt.remesh.baselines import refsnap_keypoints

    v, f = cube
    kp = refsnap_keypoints(Mesh(v, f), 0.015, 3, num_points=2048)
    corners = CORNERS
    assert len(kp) == 8 and np.linalg.norm(kp[:, None] - corners[None], axis=2).min(axis=0).max() < 1e-6
    off = refsnap_keypoints(Mesh(v, f), 0.015, 3, num_points=2048, feature_snap=0.0)
    assert len(off) == 0 or np.linalg.norm(off[:, None] - corners[None], axis=2).min(axis=0).max() > 1e-3
