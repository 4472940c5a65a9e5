import numpy as np
import trimesh

from pdt.geometry.proximity import SurfaceQuery


def _cube_closest(p):
    """Analytic closest point on the surface of the cube [-0.5, 0.5]^3."""
    c = np.clip(p, -0.5, 0.5)
    inside = np.all(np.abs(p) < 0.5, axis=1)
    for i in np.flatnonzero(inside):  # push to the nearest face
        axis = np.argmax(np.abs(p[i]))
        c[i, axis] = 0.5 * np.sign(p[i, axis])
    return c


def test_closest_on_unit_cube_matches_analytic():
    m = trimesh.creation.box()
    q = SurfaceQuery(m.vertices, m.faces)
    pts = np.random.default_rng(0).uniform(-1.5, 1.5, size=(2000, 3))
    closest, sq, fidx = q.closest(pts)
    expected = _cube_closest(pts)
    # distances are exact up to float32 rounding of the face choice (near-ties may pick either face)
    np.testing.assert_allclose(np.sqrt(sq), np.linalg.norm(pts - expected, axis=1), atol=1e-6)
    on_square = []  # closest point of each of the cube's six square faces
    for axis in range(3):
        for side in (-0.5, 0.5):
            c = np.clip(pts, -0.5, 0.5)
            c[:, axis] = side
            on_square.append(c)
    on_square = np.stack(on_square, axis=1)  # (M, 6, 3)
    dist = np.linalg.norm(pts[:, None] - on_square, axis=2)
    rival = (dist < dist.min(axis=1, keepdims=True) + 1e-6) & (
        np.linalg.norm(on_square - expected[:, None], axis=2) > 1e-9)
    clear = ~rival.any(axis=1)  # no other face within 1e-6 whose closest point differs
    assert clear.mean() > 0.99
    np.testing.assert_allclose(closest[clear], expected[clear], atol=1e-9)
    assert fidx.dtype == np.int64 and fidx.min() >= 0 and fidx.max() < 12


def test_normals_of_closest_face():
    m = trimesh.creation.box()
    q = SurfaceQuery(m.vertices, m.faces)
    pts = np.array([[2.0, 0.1, 0.2], [0.1, -3.0, 0.0], [0.0, 0.1, 0.45]])
    closest, normals = q.closest_with_normals(pts)
    np.testing.assert_allclose(normals, [[1, 0, 0], [0, -1, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(closest, [[0.5, 0.1, 0.2], [0.1, -0.5, 0.0], [0.0, 0.1, 0.5]], atol=1e-12)


def test_inside_sphere():
    m = trimesh.creation.icosphere(subdivisions=3)
    q = SurfaceQuery(m.vertices, m.faces)
    pts = np.random.default_rng(1).uniform(-1.3, 1.3, size=(3000, 3))
    r = np.linalg.norm(pts, axis=1)
    keep = np.abs(r - 1.0) > 0.02  # away from the polygonal surface
    got = q.inside(pts[keep])
    np.testing.assert_array_equal(got, r[keep] < 1.0)
    assert got.any() and not got.all()


def test_empty_query():
    m = trimesh.creation.box()
    c, sq, f = SurfaceQuery(m.vertices, m.faces).closest(np.zeros((0, 3)))
    assert c.shape == (0, 3) and sq.shape == (0,) and f.shape == (0,)


def test_inside_on_a_huge_mesh_uses_a_proxy_and_agrees():
    import trimesh

    from pdt.geometry.proximity import WINDING_PROXY_FACES

    m = trimesh.creation.icosphere(7)  # 327,680 faces: above the proxy threshold
    assert len(m.faces) > WINDING_PROXY_FACES
    s = SurfaceQuery(np.asarray(m.vertices), np.asarray(m.faces))
    q = np.random.default_rng(0).uniform(-1.2, 1.2, (3000, 3))
    r = np.linalg.norm(q, axis=1)
    got = s.inside(q)
    assert len(s._wn[1]) < 0.5 * len(m.faces)  # the proxy is in use
    far = np.abs(r - 1) > 0.01  # the proxy may differ only within about an edge length of the surface
    np.testing.assert_array_equal(got[far], r[far] < 1)


def test_closest_agrees_with_libigl_on_a_curved_mesh():
    """The BVH backend (fcpw, float32 face choice, float64 point) against libigl's exact AABB."""
    import igl

    m = trimesh.creation.icosphere(subdivisions=4, radius=0.5)
    v, f = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    rng = np.random.default_rng(3)
    pts = np.concatenate([rng.normal(scale=0.2, size=(500, 3)), rng.normal(scale=3.0, size=(500, 3)),
                          m.sample(500, seed=1) + rng.normal(scale=0.005, size=(500, 3))])
    closest, sq, fidx = SurfaceQuery(v, f).closest(pts)
    tree = igl.AABB()
    tree.init(v, f)
    sq_ref = tree.squared_distance(v, f, pts)[0]
    np.testing.assert_allclose(np.sqrt(sq), np.sqrt(sq_ref), atol=1e-6)
    # each returned point lies on its returned face (barycentric coordinates in [0, 1])
    bary = trimesh.triangles.points_to_barycentric(v[f[fidx]], closest)
    assert bary.min() > -1e-9 and bary.max() < 1 + 1e-9
    np.testing.assert_allclose(sq, ((pts - closest) ** 2).sum(axis=1), atol=1e-12)
