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
    np.testing.assert_allclose(closest, expected, atol=1e-9)
    np.testing.assert_allclose(sq, ((pts - expected) ** 2).sum(axis=1), atol=1e-9)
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
