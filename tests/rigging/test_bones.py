"""Skeleton assembly from predicted joints: MST bone tree, bone-heat skin weights, linear blend skinning."""

import numpy as np
import pytest
import trimesh
from skimage.measure import marching_cubes

from pdt.errors import PdtError
from pdt.rigging.rig import Rig
from pdt.rigging.bones import connect_joints
from pdt.rigging.skinning import linear_blend_skinning, skin_weights


def capsule_union(segments, radius, h=0.03, pad=0.08):
    """Closed, outward-oriented mesh of a union of capsules (marching cubes of the SDF)."""
    seg = [(np.asarray(a, float), np.asarray(b, float)) for a, b in segments]
    pts = np.array([p for s in seg for p in s])
    lo = pts.min(0) - radius - pad
    hi = pts.max(0) + radius + pad
    axes = [np.arange(lo[i], hi[i] + h, h) for i in range(3)]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    d = np.full(X.shape[:3], np.inf)
    for a, b in seg:
        ab = b - a
        t = np.clip(((X - a) @ ab) / (ab @ ab), 0, 1)
        d = np.minimum(d, np.linalg.norm(X - a - t[..., None] * ab, axis=-1) - radius)
    v, f, _, _ = marching_cubes(d, 0.0, spacing=(h, h, h))
    v = v + lo
    f = f.astype(np.int64)
    if trimesh.Trimesh(v, f, process=False).volume < 0:
        f = f[:, ::-1]
    return np.ascontiguousarray(v), np.ascontiguousarray(f)


def bone_set(rig):
    """Bones as a set of unordered pairs of rounded joint positions (independent of joint order)."""
    key = lambda p: tuple(np.round(p, 6))  # noqa: E731
    return {frozenset((key(rig.joints[a]), key(rig.joints[b]))) for a, b in rig.bones}


def pairs(*edges):
    return {frozenset((tuple(map(float, a)), tuple(map(float, b)))) for a, b in edges}


@pytest.fixture(scope="module")
def arm():
    """A straight two-segment arm along x: shoulder (0,0,0), elbow (1,0,0), wrist (2,0,0)."""
    v, f = capsule_union([((0, 0, 0), (1, 0, 0)), ((1, 0, 0), (2, 0, 0))], 0.15)
    joints = np.array([[1.0, 0, 0], [2.0, 0, 0], [0.0, 0, 0]])  # unordered
    rig = connect_joints(joints, v, f, root=2)
    return v, f, rig


@pytest.fixture(scope="module")
def arm_heat(arm):
    v, f, rig = arm
    return skin_weights(v, f, rig)


def joint_at(rig, p):
    return int(np.argmin(np.linalg.norm(rig.joints - np.asarray(p, float), axis=1)))


# ----------------------------------------------------------------------------- (a) tree avoids air


def test_u_tube_tree_does_not_cross_the_gap():
    v, f = capsule_union([((-0.2, 1, 0), (-0.2, 0, 0)), ((-0.2, 0, 0), (0.2, 0, 0)), ((0.2, 0, 0), (0.2, 1, 0))], 0.07)
    joints = np.array([[-0.2, 1, 0], [0.2, 1, 0], [-0.2, 0.5, 0], [0.2, 0.5, 0], [-0.2, 0, 0], [0.2, 0, 0], [0, 0, 0]])
    u_path = pairs(((-0.2, 1, 0), (-0.2, 0.5, 0)), ((-0.2, 0.5, 0), (-0.2, 0, 0)), ((-0.2, 0, 0), (0, 0, 0)),
                   ((0, 0, 0), (0.2, 0, 0)), ((0.2, 0, 0), (0.2, 0.5, 0)), ((0.2, 0.5, 0), (0.2, 1, 0)))
    rig = connect_joints(joints, v, f)
    rig.validate_tree()
    assert bone_set(rig) == u_path
    assert np.all(rig.meta["outside_fraction"] < 0.05)
    # the plain Euclidean MST does take the shortcuts across the gap: the test is meaningful
    plain = connect_joints(joints, v, f, outside_penalty=0.0)
    assert pairs(((-0.2, 1, 0), (0.2, 1, 0))) <= bone_set(plain)
    assert plain.meta["outside_fraction"].max() > 0.5


# ----------------------------------------------------------------------------- (b) tree and root


@pytest.fixture(scope="module")
def tee():
    v, f = capsule_union([((0, -1, 0), (0, 0, 0)), ((-1, 0, 0), (1, 0, 0))], 0.12)
    joints = np.array([[1, 0, 0], [0, -0.5, 0], [-0.5, 0, 0], [0, 0, 0], [0, -1, 0], [-1, 0, 0], [0.5, 0, 0]], float)
    return v, f, joints


def test_tee_tree_and_root_at_junction(tee):
    v, f, joints = tee
    rig = connect_joints(joints, v, f)
    rig.validate_tree()
    assert rig.names == [f"joint_{k}" for k in range(7)]
    assert rig.root == 0 and np.allclose(rig.joints[0], 0)
    assert np.all(rig.parents[1:] < np.arange(1, 7))  # breadth-first: parents come first
    assert np.allclose(joints[rig.meta["source_index"]], rig.joints)
    assert bone_set(rig) == pairs(((0, 0, 0), (0.5, 0, 0)), ((0.5, 0, 0), (1, 0, 0)), ((0, 0, 0), (-0.5, 0, 0)),
                                  ((-0.5, 0, 0), (-1, 0, 0)), ((0, 0, 0), (0, -0.5, 0)), ((0, -0.5, 0), (0, -1, 0)))
    # a given root (an input index) is honoured
    rig2 = connect_joints(joints, v, f, root=4)
    assert np.allclose(rig2.joints[rig2.root], [0, -1, 0])
    assert bone_set(rig2) == bone_set(rig)


def test_biped_roots_at_hips():
    hip, spine, chest, head = (0, 1.0, 0), (0, 1.3, 0), (0, 1.6, 0), (0, 1.9, 0)
    segs, joints = [], [hip, spine, chest, head]
    for s in (-1, 1):
        knee, foot = (0.15 * s, 0.5, 0), (0.15 * s, 0, 0)
        shoulder, elbow, hand = (0.2 * s, 1.6, 0), (0.5 * s, 1.6, 0), (0.8 * s, 1.6, 0)
        segs += [(hip, knee), (knee, foot), (chest, hand)]
        joints += [knee, foot, shoulder, elbow, hand]
    segs.append((hip, head))
    v, f = capsule_union(segs, 0.07, h=0.035)
    rig = connect_joints(np.array(joints, float), v, f)
    rig.validate_tree()
    assert np.allclose(rig.joints[rig.root], hip)


def test_root_tie_broken_by_centroid():
    box = trimesh.creation.box(extents=(2.0, 0.3, 0.3))
    blob = trimesh.creation.icosphere(subdivisions=2, radius=0.6)
    blob.apply_translation((0.9, 0, 0))
    mesh = trimesh.util.concatenate([box, blob])  # overlapping parts: |winding| still counts as inside
    joints = np.array([[-0.8, 0, 0], [0.8, 0, 0]])
    rig = connect_joints(joints, mesh.vertices, mesh.faces)
    assert np.allclose(rig.joints[rig.root], [0.8, 0, 0])
    assert rig.parents.tolist() == [-1, 0]


def test_empty_and_single_joint(tee):
    v, f, _ = tee
    empty = connect_joints(np.zeros((0, 3)), v, f)
    assert len(empty.joints) == 0 and len(empty.parents) == 0
    one = connect_joints([[0, 0, 0]], v, f)
    one.validate_tree()
    assert one.names == ["joint_0"] and one.parents.tolist() == [-1] and len(one.bones) == 0
    w = skin_weights(v, f, one)
    assert w.shape == (len(v), 1) and np.allclose(w, 1)


# ----------------------------------------------------------------------------- (c) weights


@pytest.mark.parametrize("method", ["heat", "distance"])
def test_weights_valid_and_dominated_by_driving_joint(arm, arm_heat, method):
    v, f, rig = arm
    w = arm_heat if method == "heat" else skin_weights(v, f, rig, method="distance")
    shoulder, elbow, wrist = (joint_at(rig, p) for p in ((0, 0, 0), (1, 0, 0), (2, 0, 0)))
    assert rig.root == shoulder
    assert w.shape == (len(v), 3) and w.dtype == np.float64
    assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1)
    assert np.all(w[:, wrist] == 0)  # leaf
    assert np.all(w[(w > 0) & (w < 1e-4)] == 0)  # tiny weights clipped
    x = v[:, 0]
    floor = 0.9 if method == "heat" else 0.75
    assert w[(x > 0.1) & (x < 0.6), shoulder].min() > floor  # upper arm: bone shoulder->elbow
    assert w[(x > 1.4) & (x < 1.9), elbow].min() > floor  # forearm: bone elbow->wrist


def test_heat_weights_on_tee_character(tee):
    v, f, joints = tee
    rig = connect_joints(joints, v, f)
    w = skin_weights(v, f, rig)
    assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1)
    leaves = np.setdiff1d(np.arange(7), rig.parents)
    assert len(leaves) == 3 and np.all(w[:, leaves] == 0)
    mid_arm = joint_at(rig, (0.5, 0, 0))
    sel = (v[:, 0] > 0.65) & (v[:, 0] < 0.9)
    assert w[sel, mid_arm].mean() > 0.9


# ----------------------------------------------------------------------------- (d) linear blend skinning


def rot_z(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def test_lbs_elbow_bend(arm, arm_heat):
    v, f, rig = arm
    w = arm_heat
    elbow = joint_at(rig, (1, 0, 0))
    e = rig.joints[elbow]
    posed = linear_blend_skinning(v, rig, w, {elbow: rot_z(90)})
    moved = np.linalg.norm(posed - v, axis=1)
    rigid = (v - e) @ rot_z(90).T + e
    expected = np.linalg.norm(rigid - v, axis=1)
    x = v[:, 0]
    fore = x > 1.5
    assert np.all(np.abs(moved[fore] - expected[fore]) < 0.1 * expected[fore])
    assert np.linalg.norm(posed[fore] - rigid[fore], axis=1).max() < 0.1
    upper = x < 0.6
    assert moved[upper].max() < 0.03
    # smooth falloff around the elbow: binned displacement ratio rises monotonically, through
    # intermediate values
    ratio = moved / np.maximum(expected, 1e-9)
    edges = np.arange(0.6, 1.45, 0.1)
    means = np.array([ratio[(x >= a) & (x < a + 0.1)].mean() for a in edges])
    assert np.all(np.diff(means) > 0)
    assert ((w[:, elbow] > 0.2) & (w[:, elbow] < 0.8)).sum() > 50
    # a rotation at the root moves everything rigidly, composed with the elbow's
    s = rig.joints[rig.root]
    both = linear_blend_skinning(v, rig, w, {rig.root: rot_z(30), elbow: rot_z(90)})
    tip = x > 1.8
    want = (rigid[tip] - s) @ rot_z(30).T + s
    assert np.linalg.norm(both[tip] - want, axis=1).max() < 0.05
    rig.weights = w
    assert np.allclose(linear_blend_skinning(v, rig, None, {}), v)
    rig.weights = None


# ----------------------------------------------------------------------------- (e) awkward meshes


def test_multi_component_isolated_vertex_and_degenerate_face(arm):
    v, f, rig = arm
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.2)
    sphere.apply_translation((1.0, 1.5, 0))  # a part with no bone inside, disconnected from the arm
    iso = np.array([[1.8, 0.4, 0.0]])  # on no face
    v2 = np.vstack([v, sphere.vertices, iso])
    f2 = np.vstack([f, sphere.faces + len(v), [[0, 0, 1]], [[0, 1, 1]]])  # + degenerate faces
    n_iso = len(v2) - 1
    # a zero-area (collinear) triangle too
    v2 = np.vstack([v2, v[:1] + [[0, 0, 0.0]], v[:1] + [[1e-9, 0, 0]]])
    f2 = np.vstack([f2, [[0, len(v2) - 2, len(v2) - 1]]])
    elbow = joint_at(rig, (1, 0, 0))
    for method in ("heat", "distance"):
        w = skin_weights(v2, f2, rig, method=method)
        assert w.shape == (len(v2), 3)
        assert np.isfinite(w).all() and np.all(w >= 0) and np.allclose(w.sum(axis=1), 1)
        assert w[n_iso, elbow] == 1.0  # nearest bone: elbow->wrist, driven by the elbow
        assert np.allclose(w[len(v):len(v) + len(sphere.vertices)].sum(axis=1), 1)


def test_seam_duplicates_get_the_same_weights(arm, arm_heat):
    v, f, rig = arm
    # unweld the faces on one side of a plane through the forearm, as an exported UV seam would
    side = v[f].mean(axis=1)[:, 1] > 0
    seam_v = np.unique(f[side])
    copy = np.full(len(v), -1)
    copy[seam_v] = len(v) + np.arange(len(seam_v))
    f2 = f.copy()
    f2[side] = copy[f[side]]
    v2 = np.vstack([v, v[seam_v]])
    w = skin_weights(v2, f2, rig)
    assert np.allclose(w[:len(v)], arm_heat, atol=1e-8)
    assert np.allclose(w[len(v):], arm_heat[seam_v], atol=1e-8)


def test_open_mesh_weights():
    tube = trimesh.creation.cylinder(radius=0.15, height=2.0, sections=24)
    keep = np.abs(tube.face_normals[:, 2]) < 0.5  # drop the caps: an open tube along z
    v, f = tube.vertices, tube.faces[keep]
    rig = connect_joints([[0, 0, -0.9], [0, 0, 0], [0, 0, 0.9]], v, f, root=0)
    assert bone_set(rig) == pairs(((0, 0, -0.9), (0, 0, 0)), ((0, 0, 0), (0, 0, 0.9)))
    w = skin_weights(v, f, rig)
    assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1)


def test_large_mesh_goes_through_proxy(arm, arm_heat):
    v, f, rig = arm
    w = skin_weights(v, f, rig, max_vertices=800)
    assert w.shape == arm_heat.shape and np.all(w >= 0) and np.allclose(w.sum(axis=1), 1)
    err = np.abs(w - arm_heat)
    assert err.mean() < 0.01 and err.max() < 0.1


@pytest.mark.parametrize("case", ["flipped", "double_sided", "fin", "soup"])
def test_proxy_survives_awkward_topology(case):
    sphere = trimesh.creation.icosphere(subdivisions=3)
    v, f = np.array(sphere.vertices), np.array(sphere.faces)
    if case == "flipped":  # inconsistent orientation
        f[::3] = f[::3, ::-1]
    elif case == "double_sided":
        f = np.vstack([f, f[:, ::-1]])
    elif case == "fin":  # a non-manifold edge
        e = f[0, :2]
        v = np.vstack([v, [[0, 0, 2.0]]])
        f = np.vstack([f, [[e[0], e[1], len(v) - 1]], [[e[1], e[0], len(v) - 1]]])
    else:  # unwelded triangle soup
        v, f = v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3)
    rig = connect_joints([[0, 0, -0.5], [0, 0, 0], [0, 0, 0.5]], v, f, root=0)
    w = skin_weights(v, f, rig, max_vertices=100)
    assert w.shape == (len(v), 3) and np.isfinite(w).all() and np.all(w >= 0) and np.allclose(w.sum(axis=1), 1)
    top = v[:, 2] > 0.7
    assert w[top, 1].mean() > 0.6  # the top cap follows the middle joint (bone middle -> top)


# ----------------------------------------------------------------------------- (f) bad input


def test_bad_input(arm):
    v, f, rig = arm
    with pytest.raises(PdtError, match="NaN"):
        connect_joints([[0, 0, 0], [np.nan, 0, 0]], v, f)
    with pytest.raises(PdtError, match="shape"):
        connect_joints(np.zeros((3, 2)), v, f)
    with pytest.raises(PdtError, match="root"):
        connect_joints([[0, 0, 0], [1, 0, 0]], v, f, root=5)
    with pytest.raises(PdtError, match="outside_penalty"):
        connect_joints([[0, 0, 0], [1, 0, 0]], v, f, outside_penalty=-1)
    with pytest.raises(PdtError, match="out of range"):
        connect_joints([[0, 0, 0], [1, 0, 0]], v, f + len(v))
    with pytest.raises(PdtError, match="no faces"):
        connect_joints([[0, 0, 0], [1, 0, 0]], v, np.zeros((0, 3), int))
    with pytest.raises(PdtError, match="sample_step"):
        connect_joints([[0, 0, 0], [1, 0, 0]], v, f, sample_step=0)
    with pytest.raises(PdtError, match="heat_constant"):
        skin_weights(v, f, rig, heat_constant="hot")
    with pytest.raises(PdtError, match="max_vertices"):
        skin_weights(v, f, rig, max_vertices=0)
    bad_v = v.copy()
    bad_v[0, 0] = np.nan
    with pytest.raises(PdtError, match="NaN"):
        skin_weights(bad_v, f, rig)
    with pytest.raises(PdtError, match="method"):
        skin_weights(v, f, rig, method="voodoo")
    with pytest.raises(PdtError, match="no joints"):
        skin_weights(v, f, Rig(names=[], joints=np.zeros((0, 3)), parents=[]))
    two_roots = Rig(names=["a", "b"], joints=[[0, 0, 0], [1, 0, 0]], parents=[-1, -1])
    with pytest.raises(PdtError, match="root"):
        skin_weights(v, f, two_roots)
    w = np.full((len(v), 3), 1 / 3)
    with pytest.raises(PdtError, match="shape"):
        linear_blend_skinning(v, rig, w[:, :2], {})
    with pytest.raises(PdtError, match="3x3"):
        linear_blend_skinning(v, rig, w, {0: np.eye(2)})
    with pytest.raises(PdtError, match="rotation"):
        linear_blend_skinning(v, rig, w, {0: 2 * np.eye(3)})
    with pytest.raises(PdtError, match="joint index"):
        linear_blend_skinning(v, rig, w, {7: np.eye(3)})
    with pytest.raises(PdtError, match="no skin weights"):
        linear_blend_skinning(v, rig, None, {})
