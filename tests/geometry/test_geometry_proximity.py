import numpy as np
import pytest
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
    # a small hole: no longer closed, so the winding number (here on the proxy) answers, not ray parity
    s = SurfaceQuery(np.asarray(m.vertices), np.asarray(m.faces)[20:])
    assert not s.uses_ray_parity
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


def _overlapping_spheres():
    a = trimesh.creation.icosphere(3, radius=0.3)
    b = a.copy()
    b.apply_translation([0.2, 0.0, 0.0])
    return trimesh.util.concatenate([a, b])


@pytest.mark.parametrize("case", ["sphere", "box", "character", "huge sphere"])
def test_ray_parity_path_on_closed_meshes_agrees_with_the_winding_number(case):
    """Closed, consistently oriented, one-piece meshes take fcpw's ray parity; it must give the
    winding number's answer everywhere, near the surface too."""
    import igl

    if case == "character":
        from pdt.data.characters import characters

        shape = characters(1, 0)[0][0]
        v, f = shape.vertices, shape.faces
    else:
        m = {"sphere": lambda: trimesh.creation.icosphere(3, radius=0.5), "box": trimesh.creation.box,
             "huge sphere": lambda: trimesh.creation.icosphere(7, radius=0.5)}[case]()
        v, f = np.asarray(m.vertices), np.asarray(m.faces)
    s = SurfaceQuery(v, f)
    assert s.uses_ray_parity
    tm = trimesh.Trimesh(v, f, process=False)
    rng = np.random.default_rng(0)
    on, fi = trimesh.sample.sample_surface(tm, 500, seed=1)
    n = tm.face_normals[fi]
    q = np.concatenate([rng.uniform(-0.7, 0.7, (1000, 3)), on + 1e-3 * n, on - 1e-3 * n])
    got = s.inside(q)
    want = igl.fast_winding_number(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64), q) > 0.5
    np.testing.assert_array_equal(got, want)
    assert got[1000:1500].sum() == 0 and got[1500:].all()  # just outside / just inside every face
    if case == "huge sphere":
        assert s._wn is None  # no winding-number proxy was built
    # on the surface itself (the vertices, points on faces, and within 5e-7 of them) parity is
    # undefined and the winding number 0.5: not inside
    on_surface = np.concatenate([np.asarray(v, dtype=np.float64), on, on + 5e-7 * n, on - 5e-7 * n])
    assert not s.inside(on_surface).any()


@pytest.mark.parametrize("case", ["open", "inverted", "overlapping parts", "folded through itself",
                                  "duplicated vertices"])
def test_meshes_that_keep_the_winding_number(case):
    """Where parity and winding number can differ (holes, inverted orientation, overlapping closed
    parts, a one-piece closed surface pushed through itself), the winding number answers; unwelded
    copies of a closed mesh still count as closed."""
    import igl

    m = trimesh.creation.icosphere(3 if case != "folded through itself" else 4, radius=0.5)
    v, f = np.asarray(m.vertices).copy(), np.asarray(m.faces)
    if case == "folded through itself":
        # closed, oriented, one piece, positive volume: only the probes can tell (winding -1 regions)
        from pdt.geometry.proximity import _simple_closed_surface

        v[v[:, 2] > 0.2, 2] -= 0.5
        assert _simple_closed_surface(v, f)
        q = np.random.default_rng(5).uniform(-0.6, 0.6, (2000, 3))
        w = igl.fast_winding_number(v, np.asarray(f, dtype=np.int64), q)
        assert (np.round(w) == -1).any()
    if case == "open":
        f = f[12:]
    elif case == "inverted":
        f = f[:, ::-1]
    elif case == "overlapping parts":
        u = _overlapping_spheres()
        v, f = np.asarray(u.vertices), np.asarray(u.faces)
    else:  # every face with its own three vertices: the same closed surface once welded
        v, f = v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3)
    s = SurfaceQuery(v, f)
    assert s.uses_ray_parity == (case == "duplicated vertices")
    if case == "folded through itself":
        np.testing.assert_array_equal(s.inside(q), w > 0.5)
    if case == "overlapping parts":  # winding number 2 where the parts overlap: inside (parity would say out)
        assert s.inside(np.array([[0.1, 0.0, 0.0], [-0.2, 0.0, 0.0], [0.6, 0.0, 0.0]])).tolist() == [True, True, False]
    if case == "inverted":
        assert not s.inside(np.zeros((1, 3)))[0]
