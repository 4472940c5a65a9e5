import numpy as np
import pytest
import trimesh
from scipy.optimize import linprog
from scipy.spatial import ConvexHull
from scipy.spatial.distance import pdist

from pdt.data.procedural import KINDS, procedural_shapes, random_polyhedron
from pdt.errors import PdtError


@pytest.fixture(scope="module")
def shapes():
    return procedural_shapes(120, seed=3)


def test_normalised_to_unit_box(shapes):
    for s in shapes:
        lo, hi = s.vertices.min(axis=0), s.vertices.max(axis=0)
        np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=1e-12)
        assert np.isclose((hi - lo).max(), 1.0)


def test_targets_are_the_unique_vertices(shapes):
    for s in shapes:
        np.testing.assert_array_equal(s.targets, s.vertices)
        assert pdist(s.vertices).min() > 1e-5  # welded: no two vertices coincide
        assert np.array_equal(np.unique(s.faces), np.arange(len(s.vertices)))  # all used
        assert 4 <= len(s.vertices) <= 60
        assert s.vertices.dtype == np.float64 and s.faces.dtype == np.int64


def test_kinds_and_closedness():
    rng = np.random.default_rng(0)
    for kind in KINDS:
        for _ in range(10):
            s = random_polyhedron(rng, kind)
            assert s.name.startswith(kind)
            m = trimesh.Trimesh(s.vertices, s.faces, process=False)
            if kind != "union":
                assert m.is_watertight and m.is_winding_consistent and m.volume > 0
                assert m.is_convex
            if kind == "box":
                assert len(s.vertices) == 8
            if kind == "union":
                assert s.name.count("+") in (1, 2)
                parts = m.split(only_watertight=False)
                assert len(parts) == s.name.count("+") + 1
                _assert_overlap_connected(parts)


def _hulls_intersect(a, b) -> bool:
    """Two convex parts intersect iff their half-space systems have a common point (LP)."""
    eq = np.concatenate([ConvexHull(a.vertices).equations, ConvexHull(b.vertices).equations])
    res = linprog(np.zeros(3), A_ub=eq[:, :3], b_ub=-eq[:, 3] + 1e-9, bounds=[(None, None)] * 3)
    return res.status == 0


def _assert_overlap_connected(parts):
    reached, frontier = {0}, [0]
    while frontier:
        i = frontier.pop()
        for j in range(len(parts)):
            if j not in reached and _hulls_intersect(parts[i], parts[j]):
                reached.add(j)
                frontier.append(j)
    assert len(reached) == len(parts)


def test_deterministic_and_varied():
    a, b, c = procedural_shapes(10, 1), procedural_shapes(10, 1), procedural_shapes(10, 2)
    for x, y in zip(a, b):
        assert x.name == y.name
        np.testing.assert_array_equal(x.vertices, y.vertices)
    assert any(x.vertices.shape != y.vertices.shape or not np.allclose(x.vertices, y.vertices) for x, y in zip(a, c))
    assert len({s.name.split("_", 1)[1][:3] for s in procedural_shapes(60, 0)}) >= 4


def test_unknown_kind():
    with pytest.raises(PdtError, match="unknown polyhedron kind"):
        random_polyhedron(np.random.default_rng(0), "sphere")
