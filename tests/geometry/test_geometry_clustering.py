import numpy as np
import pytest
from scipy.spatial.distance import cdist

from pdt.errors import PdtError
from pdt.geometry.clustering import cluster, cluster_naive


def _clumps(seed, k=12, n=400, spread=0.004):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-0.5, 0.5, size=(k, 3))
    pts = centres[rng.integers(0, k, n)] + rng.normal(scale=spread, size=(n, 3))
    noise = rng.uniform(-0.5, 0.5, size=(n // 20, 3))  # isolated points -> singletons
    return np.concatenate([pts, noise])


@pytest.mark.parametrize("method", ["auto", "pairs", "delaunay"])
@pytest.mark.parametrize("seed,threshold,min_size", [(0, 0.01, 1), (1, 0.02, 3), (2, 0.05, 1), (3, 0.0, 1)])
def test_fast_equals_naive(method, seed, threshold, min_size):
    pts = _clumps(seed)
    if threshold == 0.0:
        pts = np.concatenate([pts, pts[:50]])  # exact duplicates are the only links at 0
    fast, slow = cluster(pts, threshold, min_size, method=method), cluster_naive(pts, threshold, min_size)
    np.testing.assert_array_equal(fast.labels, slow.labels)
    np.testing.assert_array_equal(fast.sizes, slow.sizes)
    np.testing.assert_allclose(fast.centroids, slow.centroids, atol=1e-12)
    assert len(fast) > 1


def test_invariants():
    pts, tau = _clumps(4, spread=0.006), 0.015
    c = cluster(pts, tau)
    assert np.all(np.diff(c.sizes) <= 0) and c.sizes.sum() == len(pts)
    d = cdist(pts, pts)
    for k in range(len(c)):
        members = np.flatnonzero(c.labels == k)
        others = np.flatnonzero(c.labels != k)
        # never merged across the radius: no member is within tau of a non-member
        assert d[np.ix_(members, others)].min() > tau
        # chained within the radius: the tau-graph restricted to the members is connected
        reached, frontier = {members[0]}, [members[0]]
        while frontier:
            nxt = [j for i in frontier for j in members[d[i, members] <= tau] if j not in reached]
            reached.update(nxt)
            frontier = nxt
        assert len(reached) == len(members)
        np.testing.assert_allclose(c.centroids[k], pts[members].mean(axis=0))


def test_two_far_clumps_never_merge_and_min_size_drops():
    a = np.zeros((5, 3))
    b = np.zeros((3, 3)) + [0.1, 0, 0]
    lone = np.array([[0.3, 0.3, 0.3]])
    pts = np.concatenate([lone, b, a])
    c = cluster(pts, 0.05)
    np.testing.assert_array_equal(c.sizes, [5, 3, 1])
    np.testing.assert_allclose(c.centroids, [[0, 0, 0], [0.1, 0, 0], [0.3, 0.3, 0.3]])
    np.testing.assert_array_equal(c.labels, [2, 1, 1, 1, 0, 0, 0, 0, 0])
    assert len(cluster(pts, 0.099)) == 3 and len(cluster(pts, 0.1)) == 2
    d = cluster(pts, 0.05, min_size=2)
    np.testing.assert_array_equal(d.sizes, [5, 3])
    assert d.labels[0] == -1 and (d.labels >= 0).sum() == 8


def test_ties_ordered_by_first_index():
    pts = np.array([[1.0, 0, 0], [0, 0, 0], [1.0, 0, 0], [0, 0, 0]])
    c = cluster(pts, 0.1)
    np.testing.assert_array_equal(c.labels, [0, 1, 0, 1])


def test_one_big_clump_uses_delaunay_and_agrees():
    rng = np.random.default_rng(5)
    pts = rng.normal(scale=0.001, size=(3000, 3))
    a, b = cluster(pts, 0.05, method="pairs"), cluster(pts, 0.05, method="delaunay")
    np.testing.assert_array_equal(a.labels, b.labels)
    assert len(a) == 1


def test_flat_input_falls_back():
    rng = np.random.default_rng(6)
    pts = np.zeros((200, 3))
    pts[:, :2] = rng.uniform(size=(200, 2))
    fast, slow = cluster(pts, 0.05, method="delaunay"), cluster_naive(pts, 0.05)
    np.testing.assert_array_equal(fast.labels, slow.labels)


def test_empty_and_bad_arguments():
    assert len(cluster(np.zeros((0, 3)), 0.1)) == 0
    with pytest.raises(PdtError):
        cluster(np.zeros((3, 3)), -1.0)
    with pytest.raises(PdtError):
        cluster(np.zeros((3, 3)), 0.1, min_size=0)
    with pytest.raises(PdtError):
        cluster(np.zeros((3, 2)), 0.1)
