"""The classical feature-line baseline on meshes whose feature lines are known."""
import numpy as np
import pytest
import trimesh

from pdt.errors import PdtError
from pdt.lines.baselines import feature_edges, sample_edges, sharp_edge_lines


def _cube_edge_of(points):
    """For points on the edges of the cube [-0.5, 0.5]^3: the edge id (free axis, sign, sign)."""
    on = np.isclose(np.abs(points), 0.5, atol=1e-9)
    assert (on.sum(axis=1) >= 2).all(), "every sample lies on a cube edge"
    ids = []
    for p, o in zip(points, on):
        free = int(np.flatnonzero(~o)[0]) if (~o).any() else int(np.argmin(np.abs(np.abs(p) - 0.5)))
        fixed = [k for k in range(3) if k != free]
        ids.append((free, *np.sign(p[fixed]).astype(int)))
    return ids


@pytest.mark.parametrize("crest", [False, True])
def test_cube_gives_its_twelve_edges(crest):
    box = trimesh.creation.box(extents=(1, 1, 1))
    v, e = feature_edges(box.vertices, box.faces, crest=crest)
    assert len(e) == 12
    pts = sharp_edge_lines(box.vertices, box.faces, crest=crest, samples=2048, rng=0)
    assert pts.shape == (2048, 3)
    ids, counts = np.unique(_cube_edge_of(pts), axis=0, return_counts=True)
    assert len(ids) == 12
    assert counts.min() >= 169 and counts.max() <= 172, "uniform by length: 2048 / 12 each"


def test_subdivided_cube_and_split_vertices():
    box = trimesh.creation.box(extents=(1, 1, 1)).subdivide().subdivide()
    v, e = feature_edges(box.vertices, box.faces)
    assert len(e) == 48  # each cube edge cut in 4; the flat interior edges are not sharp
    assert len(np.unique(_cube_edge_of(sample_edges(v, e, 500, rng=1)), axis=0)) == 12
    # the same cube with every face owning its vertices (as after a UV split): welded back first
    split = trimesh.Trimesh(box.vertices, box.faces, process=False)
    split.unmerge_vertices()
    assert len(split.vertices) == 3 * len(split.faces)
    assert len(feature_edges(split.vertices, split.faces)[1]) == 48
    # inconsistently oriented faces are not mistaken for folds
    faces = np.array(box.faces)
    faces[::3] = faces[::3, ::-1]
    assert len(feature_edges(box.vertices, faces)[1]) == 48


def _open_cylinder(radius=0.5, height=1.0, n_theta=64, n_z=16):
    theta = np.linspace(0, 2 * np.pi, n_theta, endpoint=False)
    z = np.linspace(0, height, n_z)
    T, Z = np.meshgrid(theta, z, indexing="ij")
    v = np.stack([radius * np.cos(T).ravel(), radius * np.sin(T).ravel(), Z.ravel()], 1)
    idx = np.arange(n_theta * n_z).reshape(n_theta, n_z)
    nxt = np.roll(idx, -1, axis=0)
    a, b, c, d = idx[:, :-1].ravel(), nxt[:, :-1].ravel(), nxt[:, 1:].ravel(), idx[:, 1:].ravel()
    return v, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def test_open_cylinder_gives_its_two_boundary_circles():
    v, f = _open_cylinder()
    _, e = feature_edges(v, f)
    assert len(e) == 2 * 64  # the dihedral angle between facets is 360 / 64 = 5.6 degrees
    pts = sharp_edge_lines(v, f, samples=1000, rng=2)
    top = np.isclose(pts[:, 2], 1.0)
    bottom = np.isclose(pts[:, 2], 0.0)
    assert (top | bottom).all()
    assert abs(top.sum() - 500) <= 1 and abs(bottom.sum() - 500) <= 1, "each circle gets half"
    r = np.linalg.norm(pts[:, :2], axis=1)
    assert r.max() <= 0.5 + 1e-12 and r.min() >= 0.5 * np.cos(np.pi / 64) - 1e-12
    # the samples go all the way round each circle
    for ring in (top, bottom):
        angles = np.sort(np.arctan2(pts[ring, 1], pts[ring, 0]))
        assert np.diff(angles).max() < 0.05


def test_smooth_sphere_has_no_sharp_points():
    sphere = trimesh.creation.icosphere(3)
    assert sharp_edge_lines(sphere.vertices, sphere.faces, crest=False).shape == (0, 3)
    _, e = feature_edges(sphere.vertices, sphere.faces, crest=True)
    assert len(e) <= 0.02 * len(sphere.edges_unique), "uniform curvature: (almost) no crest"
    # a low-poly sphere is faceted: its dihedral angles exceed 30 degrees
    coarse = trimesh.creation.icosphere(0)
    assert len(feature_edges(coarse.vertices, coarse.faces, crest=False)[1]) == 30


def _ridge(n=81, height=0.15, width=0.15):
    """A height field on [-1, 1]^2 with a smooth Gaussian ridge along the y axis (no sharp edge)."""
    x = np.linspace(-1, 1, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    v = np.stack([X.ravel(), Y.ravel(), height * np.exp(-X.ravel() ** 2 / (2 * width**2))], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return v, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def test_crest_lines_find_a_smooth_ridge():
    v, f = _ridge()
    for crest in (False, True):
        w, e = feature_edges(v, f, crest=crest)
        mid = w[e].mean(axis=1)
        inner = (np.abs(mid[:, 0]) < 0.95) & (np.abs(mid[:, 1]) < 0.95)
        if not crest:
            assert not inner.any(), "only the square's boundary: the ridge is smooth"
            assert len(e) == 4 * 80
        else:
            assert inner.sum() >= 60, "most of the ridge line"
            assert np.abs(mid[inner, 0]).max() < 0.03, "on the crest x = 0"
            assert np.ptp(mid[inner, 1]) > 1.6


def test_non_manifold_edges_are_features():
    # three triangles sharing the edge (0, 1): a "book" with three pages, like stitched panels
    v = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0.5], [-0.5, 0.8, 0.5], [-0.5, -0.8, 0.5]], float)
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    _, e = feature_edges(v, f, crest=False)
    assert [0, 1] in e.tolist() and len(e) == 7


def test_sampling_options_and_bad_inputs():
    box = trimesh.creation.box(extents=(1, 1, 1))
    assert sharp_edge_lines(box.vertices, box.faces, samples=0).shape == (0, 3)
    a = sharp_edge_lines(box.vertices, box.faces, samples=64, rng=5)
    np.testing.assert_array_equal(a, sharp_edge_lines(box.vertices, box.faces, samples=64, rng=5))
    assert not np.array_equal(a, sharp_edge_lines(box.vertices, box.faces, samples=64, rng=6))
    with pytest.raises(PdtError, match="faces"):
        sharp_edge_lines(box.vertices, np.zeros((0, 3), int))
    with pytest.raises(PdtError, match="out of range"):
        sharp_edge_lines(box.vertices, np.array([[0, 1, 99]]))
    bad = np.array(box.vertices)
    bad[0, 0] = np.nan
    with pytest.raises(PdtError, match="NaN"):
        sharp_edge_lines(bad, box.faces)
    with pytest.raises(PdtError, match="angle_deg"):
        sharp_edge_lines(box.vertices, box.faces, angle_deg=-5)
    with pytest.raises(PdtError, match="samples"):
        sharp_edge_lines(box.vertices, box.faces, samples=-1)


def test_baseline_points_make_polylines_and_score_against_the_truth():
    from pdt.evaluation.line_metrics import line_metrics
    from pdt.lines.polylines import extract_polylines

    box = trimesh.creation.box(extents=(1, 1, 1))
    pts = sharp_edge_lines(box.vertices, box.faces, samples=2048, rng=3)
    lines = extract_polylines(pts + np.random.default_rng(3).normal(scale=0.001, size=pts.shape))
    assert len(lines) == 12 and not any(line.closed for line in lines)
    assert all(line.length == pytest.approx(1.0, abs=0.02) for line in lines)
    v, f = _open_cylinder()
    rims = extract_polylines(sharp_edge_lines(v, f, samples=600, rng=4))
    assert len(rims) == 2 and all(line.closed for line in rims)
    # the baseline against dense samples of the true cube edges
    truth = sharp_edge_lines(box.vertices, box.faces, samples=20000, rng=5)
    m = line_metrics(pts, truth)
    assert m["precision@0.005"] == 1.0 and m["F@0.02"] == 1.0 and m["CD"] < 0.004
