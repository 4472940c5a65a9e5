import numpy as np
import pytest
import trimesh

from pdt.errors import PdtError
from pdt.geometry.proximity import SurfaceQuery
from pdt.geometry.sampling import sample_surface


def test_points_on_surface_with_unit_normals():
    m = trimesh.creation.icosphere(subdivisions=2)
    pts, normals, fidx = sample_surface(m.vertices, m.faces, 3000, np.random.default_rng(0))
    assert pts.shape == (3000, 3) and normals.shape == (3000, 3) and fidx.shape == (3000,)
    _, sq, _ = SurfaceQuery(m.vertices, m.faces).closest(pts)
    assert sq.max() < 1e-20
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
    np.testing.assert_allclose(normals, m.face_normals[fidx], atol=1e-12)
    # each point lies in the plane of its face
    d = np.einsum("ij,ij->i", pts - m.vertices[m.faces[fidx, 0]], normals)
    assert np.abs(d).max() < 1e-12


def test_area_weighting_and_zero_area_faces():
    # triangle 1 has area 0.5, triangle 2 area 1.5 (ratio 1:3); triangles 0 and 3 have zero area
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [3, 0, 1], [0, 1, 1], [5, 5, 5]], float)
    f = np.array([[6, 6, 6], [0, 1, 2], [3, 4, 5], [0, 1, 1]])
    _, _, fidx = sample_surface(v, f, 40000, np.random.default_rng(1))
    counts = np.bincount(fidx, minlength=4)
    assert counts[0] == 0 and counts[3] == 0
    assert abs(counts[2] / counts[1] - 3.0) < 0.15


def test_uniform_within_a_face():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    pts, _, _ = sample_surface(v, np.array([[0, 1, 2]]), 40000, np.random.default_rng(2))
    # the sub-triangle x + y < 0.5 holds a quarter of the area
    assert abs(np.mean(pts[:, 0] + pts[:, 1] < 0.5) - 0.25) < 0.01
    assert np.all(pts[:, :2] >= 0) and np.all(pts[:, 0] + pts[:, 1] <= 1 + 1e-12)


def test_deterministic_given_rng():
    m = trimesh.creation.box()
    a = sample_surface(m.vertices, m.faces, 100, np.random.default_rng(5))
    b = sample_surface(m.vertices, m.faces, 100, np.random.default_rng(5))
    c = sample_surface(m.vertices, m.faces, 100, np.random.default_rng(6))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def test_all_zero_area_raises():
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float)
    with pytest.raises(PdtError, match="area"):
        sample_surface(v, np.array([[0, 1, 2]]), 10, np.random.default_rng(0))
