import numpy as np
import pytest
import trimesh
from scipy.spatial.distance import pdist

from pdt.data.artist_procedural import KINDS, MIN_FACE_AREA, _boolean, artist_shapes, random_artist_shape
from pdt.errors import PdtError

PER_KIND = 20


@pytest.fixture(scope="module")
def by_kind():
    rng = np.random.default_rng(11)
    return {kind: [random_artist_shape(rng, kind) for _ in range(PER_KIND)] for kind in KINDS}


def _check(s, max_vertices=2000):
    assert s.vertices.dtype == np.float64 and s.faces.dtype == np.int64 and s.targets.dtype == np.float64
    lo, hi = s.vertices.min(axis=0), s.vertices.max(axis=0)
    np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=1e-12)
    assert np.isclose((hi - lo).max(), 1.0)
    np.testing.assert_array_equal(s.targets, s.vertices)
    assert len(np.unique(s.vertices, axis=0)) == len(s.vertices)
    assert pdist(s.vertices).min() > 1e-5  # welded
    assert np.array_equal(np.unique(s.faces), np.arange(len(s.vertices)))  # every vertex used
    assert 8 <= len(s.vertices) <= max_vertices
    m = trimesh.Trimesh(s.vertices, s.faces, process=False)
    assert m.is_watertight and m.is_winding_consistent
    assert m.volume > 1e-4
    assert m.area_faces.min() >= MIN_FACE_AREA
    assert len(np.unique(np.sort(s.faces, axis=1), axis=0)) == len(s.faces)  # no duplicate faces


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_valid(by_kind, kind):
    shapes = by_kind[kind]
    assert len(shapes) == PER_KIND
    for s in shapes:
        assert s.name == kind
        _check(s)
    counts = {len(s.vertices) for s in shapes}
    assert len(counts) >= 3, f"{kind}: vertex counts hardly vary: {sorted(counts)}"


def test_kinds_differ_in_size(by_kind):
    medians = {k: np.median([len(s.vertices) for s in v]) for k, v in by_kind.items()}
    assert medians["union"] > medians["cone"]
    assert len(set(medians.values())) >= 4


def test_shapes_are_not_all_alike(by_kind):
    # different draws of one kind differ in geometry, not only in vertex count
    for kind, shapes in by_kind.items():
        extents = np.array([np.ptp(s.vertices, axis=0) for s in shapes])
        assert np.ptp(extents.min(axis=1)) > 0.05, kind


def test_artist_shapes_deterministic_and_named():
    a = artist_shapes(30, seed=5)
    b = artist_shapes(30, seed=5)
    c = artist_shapes(30, seed=6)
    for i, (x, y) in enumerate(zip(a, b)):
        assert x.name == y.name and x.name.startswith(f"{i:05d}_") and x.name[6:] in KINDS
        np.testing.assert_array_equal(x.vertices, y.vertices)
        np.testing.assert_array_equal(x.faces, y.faces)
    assert any(len(x.vertices) != len(z.vertices) or not np.array_equal(x.vertices, z.vertices) for x, z in zip(a, c))
    assert len({s.name[6:] for s in a}) >= 4  # default mix covers several kinds
    for s in a:
        _check(s)


def test_artist_shapes_kinds_filter():
    shapes = artist_shapes(12, seed=2, kinds=["lathe", "difference"])
    assert {s.name[6:] for s in shapes} <= {"lathe", "difference"}
    for s in shapes:
        _check(s)


def test_booleans_change_volume():
    rng = np.random.default_rng(4)
    done = {"union": 0, "difference": 0}
    for op in done:
        for _ in range(40):
            drawn = _boolean(rng, op)
            if drawn is None:
                continue
            v, f, parts = drawn
            vol = trimesh.Trimesh(v, f, process=False).volume
            part_vols = [trimesh.Trimesh(pv, pf, process=False).volume for pv, pf in parts]
            assert 2 <= len(parts) <= 3 and min(part_vols) > 0
            if op == "difference":
                assert 0 < vol < 0.98 * part_vols[0]  # the cutters really removed volume
            else:
                assert vol > 1.02 * max(part_vols)  # the parts really add volume
                assert vol <= sum(part_vols) + 1e-9
            done[op] += 1
    assert min(done.values()) >= 10


def test_max_vertices_respected_and_fallback():
    rng = np.random.default_rng(0)
    for kind in KINDS:
        for _ in range(3):
            _check(random_artist_shape(rng, kind, max_vertices=30), max_vertices=30)
    s = random_artist_shape(rng, "union", max_vertices=8)  # nothing fits: plain box fallback
    assert s.name == "bevel_box" and len(s.vertices) == 8
    _check(s, max_vertices=8)


def test_bad_arguments():
    rng = np.random.default_rng(0)
    with pytest.raises(PdtError):
        random_artist_shape(rng, "sphere")
    with pytest.raises(PdtError):
        random_artist_shape(rng, "cone", max_vertices=7)
    with pytest.raises(PdtError):
        artist_shapes(3, seed=0, kinds=[])
