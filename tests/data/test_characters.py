import numpy as np
import pytest
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import pdist

from pdt.data.characters import (
    FEW_JOINT_KINDS,
    JOINT_COUNT_RANGES,
    KINDS,
    character_shapes,
    characters,
    is_closed_manifold,
    random_character,
)
from pdt.errors import PdtError
from pdt.geometry.proximity import SurfaceQuery


@pytest.fixture(scope="module")
def batch():
    """A mixed batch (random kinds) plus two of every kind and three of each few-joint kind."""
    mixed = characters(10, seed=11)
    per_kind = [c for kind in KINDS for c in characters(2, seed=5, kinds=[kind])]
    few = [c for kind in FEW_JOINT_KINDS for c in characters(3, seed=5, kinds=[kind])]
    return mixed + per_kind + few


def _kind(shape):
    return shape.name.split("_", 1)[1]


def test_deterministic_by_seed():
    a, b, c = characters(3, seed=7), characters(3, seed=7), characters(3, seed=8)
    for (sa, ra), (sb, rb) in zip(a, b):
        assert sa.name == sb.name and ra.names == rb.names
        np.testing.assert_array_equal(sa.vertices, sb.vertices)
        np.testing.assert_array_equal(sa.faces, sb.faces)
        np.testing.assert_array_equal(ra.joints, rb.joints)
        np.testing.assert_array_equal(ra.parents, rb.parents)
    assert any(len(sa.vertices) != len(sc.vertices) or not np.array_equal(sa.vertices, sc.vertices)
               for (sa, _), (sc, _) in zip(a, c))
    shapes = character_shapes(3, seed=7)
    for s, (sa, _) in zip(shapes, a):
        assert s.name == sa.name
        np.testing.assert_array_equal(s.vertices, sa.vertices)


def test_every_kind_generates():
    rng = np.random.default_rng(0)
    for kind in KINDS:
        shape, rig = random_character(rng, kind)
        assert shape.name == kind and rig.meta["kind"] == kind
        lo, hi = JOINT_COUNT_RANGES[kind]
        assert lo <= len(rig.names) <= hi, (kind, len(rig.names))
    for kind in ("biped", "quadruped"):
        shapes = character_shapes(3, seed=2, kinds=[kind])
        assert all(_kind(s) == kind for s in shapes)


def test_few_joint_kinds_only_on_request():
    """The default mix never draws the few-joint kinds (seeded sets stay as they were); asked for,
    they give the small rigs the main kinds never do."""
    assert not set(FEW_JOINT_KINDS) & set(KINDS)
    assert all(_kind(s) in KINDS for s in character_shapes(12, seed=4))
    few = characters(12, seed=4, kinds=FEW_JOINT_KINDS)
    counts = [len(rig.names) for _, rig in few]
    assert {_kind(s) for s, _ in few} == set(FEW_JOINT_KINDS)
    assert max(counts) <= 17 and np.median(counts) < min(JOINT_COUNT_RANGES[k][0] for k in KINDS)


def test_joints_strictly_inside(batch):
    for shape, rig in batch:
        q = SurfaceQuery(shape.vertices, shape.faces)
        assert q.inside(rig.joints).all(), shape.name
        _, sq, _ = q.closest(rig.joints)
        assert np.sqrt(sq).min() > 0.005, shape.name  # not on the skin


def test_mesh_closed_single_component_outward(batch):
    for shape, _ in batch:
        v, f = shape.vertices, shape.faces
        assert v.dtype == np.float64 and f.dtype == np.int64
        assert 1000 <= len(f) <= 30000, (shape.name, len(f))
        assert np.array_equal(np.unique(f), np.arange(len(v)))  # no unused vertices
        m = trimesh.Trimesh(v, f, process=False)
        assert m.is_watertight and m.is_winding_consistent, shape.name
        assert is_closed_manifold(f)
        assert m.volume > 0, shape.name  # outward orientation
        n = len(v)
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
        ncomp, _ = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
        assert ncomp == 1, shape.name
        area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
        assert area.min() > 1e-9, shape.name


def test_unit_box_frame(batch):
    for shape, rig in batch:
        lo, hi = shape.vertices.min(axis=0), shape.vertices.max(axis=0)
        np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=1e-12)
        assert np.isclose((hi - lo).max(), 1.0)
        if _kind(shape) not in FEW_JOINT_KINDS:  # fish float, slimes rest on a round body
            assert rig.joints[:, 1].min() - lo[1] < 0.1, shape.name  # feet (or belly) near the bottom


def test_rig_valid(batch):
    for shape, rig in batch:
        kind = _kind(shape)
        rig.validate_tree()
        assert rig.names[rig.root] == ("thorax" if kind == "multileg" else "hips")
        lo, hi = JOINT_COUNT_RANGES[kind]
        assert lo <= len(rig.names) <= hi, (shape.name, len(rig.names))
        np.testing.assert_array_equal(shape.targets, rig.joints)
        assert rig.deforming.all() and rig.weights is None
        assert pdist(rig.joints).min() > 0.0025, shape.name
        left = {n[2:] for n in rig.names if n.startswith("l_")}
        right = {n[2:] for n in rig.names if n.startswith("r_")}
        assert left == right and (left or kind in ("serpent", "swimmer", "blob")), shape.name


def test_variety(batch):
    counts = {len(rig.names) for _, rig in batch}
    assert len(counts) >= 6
    aspects = np.array([np.ptp(s.vertices, axis=0) for s, _ in batch])
    assert np.ptp(aspects[:, 1]) > 0.3  # heights differ widely in the unit box
    kinds = {_kind(s) for s, _ in batch[:10]}
    assert len(kinds) >= 3
    bipeds = characters(4, seed=21, kinds=["biped"])
    ext = np.array([np.ptp(s.vertices, axis=0) for s, _ in bipeds])
    assert np.ptp(ext[:, 0]) > 0.03 or np.ptp(ext[:, 2]) > 0.03


def test_resolution_controls_density():
    coarse, _ = random_character(np.random.default_rng(3), "quadruped", resolution=40)
    fine, _ = random_character(np.random.default_rng(3), "quadruped", resolution=80)
    assert len(coarse.faces) < len(fine.faces)


def test_bad_arguments():
    rng = np.random.default_rng(0)
    with pytest.raises(PdtError):
        random_character(rng, "dragon")
    with pytest.raises(PdtError):
        random_character(rng, "biped", resolution=8)
    with pytest.raises(PdtError):
        characters(2, seed=0, kinds=[])
