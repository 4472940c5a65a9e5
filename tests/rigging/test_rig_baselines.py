"""Classical skeleton baseline on shapes whose medial axis is known: unions of capsules meshed by
marching cubes of their signed distance (irregular triangles, like a scan), and trimesh primitives."""
import sys
import time

import igl
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from pdt.errors import PdtError
from pdt.evaluation.joint_metrics import point_segment_distance
from pdt.geometry.proximity import SurfaceQuery
from pdt.rigging.baselines import DEFAULT_TARGET_JOINTS, as_rig, skeletonize_joints


def capsules(segments, radii, h):
    """Marching-cubes mesh (outward faces) of the union of capsules [a, b] of the given radii, at
    grid spacing h. Its medial axis is the union of the segments."""
    a = np.array([s[0] for s in segments], float)
    b = np.array([s[1] for s in segments], float)
    r = np.broadcast_to(np.asarray(radii, float), (len(a),))
    lo = np.minimum(a, b).min(0) - r.max() - 2.3 * h
    hi = np.maximum(a, b).max(0) + r.max() + 2.3 * h
    n = np.ceil((hi - lo) / h).astype(int) + 1
    xs, ys, zs = (lo[i] + h * np.arange(n[i]) for i in range(3))
    gz, gy, gx = np.meshgrid(zs, ys, xs, indexing="ij")  # igl's grid order
    grid = np.ascontiguousarray(np.stack([gx.ravel(), gy.ravel(), gz.ravel()], 1))
    inside = np.max(r - point_segment_distance(grid, a, b), axis=1)  # > 0 inside
    v, f, _ = igl.marching_cubes(np.ascontiguousarray(inside), grid, *map(int, n), 0.0)
    return np.asarray(v, float), np.asarray(f, np.int64)[:, ::-1].copy()


def axis_distance(points, segments):
    a = np.array([s[0] for s in segments], float)
    b = np.array([s[1] for s in segments], float)
    return point_segment_distance(points, a, b).min(axis=1)


def degrees(joints, bones):
    return np.bincount(bones.ravel(), minlength=len(joints))


def check_tree(joints, bones):
    assert joints.shape[1] == 3 and bones.shape == (len(joints) - 1, 2)
    assert (bones[:, 0] < bones[:, 1]).all(), "parents come before their children"
    as_rig(joints, bones)  # one tree, rooted at joints[0]


def tips_matched(ends, tips, tol):
    """Every tip has its own end joint within tol (and there are as many ends as tips)."""
    d = np.linalg.norm(ends[:, None] - tips[None], axis=-1)
    return len(ends) == len(tips) and (d.min(axis=0) <= tol).all() and len(set(d.argmin(axis=0))) == len(tips)


R = 0.08
T_SHAPE = [((-0.5, 0, 0), (0.5, 0, 0)), ((0, 0, 0), (0, -0.8, 0))]
T_TIPS = np.array([[-0.5 - R, 0, 0], [0.5 + R, 0, 0], [0, -0.8 - R, 0]])


def test_tube_joints_on_the_axis_ends_at_the_tips():
    seg = [((0, 0, 0), (1, 0, 0))]
    v, f = capsules(seg, R, 0.02)
    joints, bones = skeletonize_joints(v, f)
    check_tree(joints, bones)
    assert len(joints) == DEFAULT_TARGET_JOINTS
    assert (axis_distance(joints, seg) < R).all()
    assert (np.linalg.norm(joints[:, 1:], axis=1) < 0.3 * R).all(), "joints lie on the axis"
    deg = degrees(joints, bones)
    assert (deg <= 2).all()
    assert tips_matched(joints[deg == 1], np.array([[-R, 0, 0], [1 + R, 0, 0]]), R)
    length = np.linalg.norm(joints[bones[:, 0]] - joints[bones[:, 1]], axis=1)
    assert length.max() < 1.3 * np.median(length), "joints are evenly spaced along the branch"


@pytest.mark.parametrize("h", [0.015, 0.03])
def test_t_junction_branch_point_and_tips_in_any_pose(h):
    v, f = capsules(T_SHAPE, R, h)
    rot = Rotation.from_euler("xyz", [30, -50, 70], degrees=True).as_matrix()
    shift = np.array([3.0, -1.0, 2.0])
    joints, bones = skeletonize_joints(v @ rot.T + shift, f)
    check_tree(joints, bones)
    joints = (joints - shift) @ rot  # back to the shape's frame: joints are in mesh coordinates
    assert (axis_distance(joints, T_SHAPE) < R).all()
    deg = degrees(joints, bones)
    branch = joints[deg >= 3]
    assert len(branch) == 1 and np.linalg.norm(branch[0]) < 0.5 * R, "the branch point is at the junction"
    assert tips_matched(joints[deg == 1], T_TIPS, R)


def test_star_one_hub_five_tips():
    arms = [((0, 0, 0), (0.6 * np.cos(a), 0.6 * np.sin(a), 0)) for a in np.linspace(0, 2 * np.pi, 6)[:-1]]
    v, f = capsules(arms, R, 0.02)
    joints, bones = skeletonize_joints(v, f)
    check_tree(joints, bones)
    deg = degrees(joints, bones)
    branch = joints[deg >= 3]
    assert len(branch) == 1 and np.linalg.norm(branch[0]) < R
    assert deg.max() == 5
    tips = np.array([b for _, b in arms]) * (0.6 + R) / 0.6
    assert tips_matched(joints[deg == 1], tips, R)
    assert (axis_distance(joints, arms) < R).all()


def test_character_like_shape_has_a_rig_sized_skeleton():
    # spine, head, two two-bone arms and legs, of different thicknesses
    segs = [((0, 0.05, 0), (0, 0.45, 0)), ((0, 0.5, 0), (0, 0.62, 0)),
            ((0, 0.4, 0), (-0.2, 0.4, 0)), ((-0.2, 0.4, 0), (-0.45, 0.4, 0)),
            ((0, 0.4, 0), (0.2, 0.4, 0)), ((0.2, 0.4, 0), (0.45, 0.4, 0)),
            ((0, 0.05, 0), (-0.1, -0.2, 0)), ((-0.1, -0.2, 0), (-0.12, -0.45, 0)),
            ((0, 0.05, 0), (0.1, -0.2, 0)), ((0.1, -0.2, 0), (0.12, -0.45, 0))]
    radii = np.array([0.09, 0.07, 0.04, 0.035, 0.04, 0.035, 0.05, 0.045, 0.05, 0.045])
    v, f = capsules(segs, radii, 0.015)
    joints, bones = skeletonize_joints(v, f)
    check_tree(joints, bones)
    assert 15 <= len(joints) <= 50
    a = np.array([s[0] for s in segs]); b = np.array([s[1] for s in segs])
    assert ((point_segment_distance(joints, a, b) - radii).min(axis=1) < 0).all(), "inside some limb"
    deg = degrees(joints, bones)
    tips = np.array([[0, 0.69, 0], [-0.485, 0.4, 0], [0.485, 0.4, 0], [-0.12, -0.495, 0], [0.12, -0.495, 0]])
    assert tips_matched(joints[deg == 1], tips, 0.07)  # head, hands, feet
    hubs = joints[deg >= 3]
    assert len(hubs) == 2  # pelvis and shoulders
    assert np.linalg.norm(hubs - [0, 0.05, 0], axis=1).min() < 0.09
    assert np.linalg.norm(hubs - [0, 0.4, 0], axis=1).min() < 0.09


def test_noisy_shuffled_mesh_keeps_the_structure():
    v, f = capsules(T_SHAPE, R, 0.02)
    rng = np.random.default_rng(0)
    edge = np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1).mean()
    v = v + rng.normal(size=v.shape) * 0.3 * edge
    perm = rng.permutation(len(v))
    joints, bones = skeletonize_joints(v[perm], np.argsort(perm)[f])
    deg = degrees(joints, bones)
    assert (deg >= 3).sum() == 1 and np.linalg.norm(joints[deg >= 3][0]) < R
    assert tips_matched(joints[deg == 1], T_TIPS, R)


def test_spacing_and_target_control_the_joint_count():
    seg = [((0, 0, 0), (1, 0, 0))]
    v, f = capsules(seg, R, 0.02)
    joints, bones = skeletonize_joints(v, f, spacing=0.1)
    length = np.linalg.norm(joints[bones[:, 0]] - joints[bones[:, 1]], axis=1)
    assert np.allclose(length, length.mean(), rtol=0.1) and 0.09 < length.mean() < 0.11
    assert len(skeletonize_joints(v, f, target_joints=40)[0]) == 40
    assert len(skeletonize_joints(v, f, target_joints=1)[0]) == 2, "never fewer than the end points"


def test_coarse_primitive_and_flipped_faces():
    cyl = trimesh.creation.cylinder(radius=0.1, height=1.0, sections=32)  # 66 vertices, long triangles
    joints, bones = skeletonize_joints(cyl.vertices, cyl.faces)
    check_tree(joints, bones)
    assert np.abs(joints[:, :2]).max() < 0.01
    ends = np.sort(joints[degrees(joints, bones) == 1][:, 2])
    assert len(ends) == 2 and -0.5 < ends[0] < -0.3 and 0.3 < ends[1] < 0.5
    cap = trimesh.creation.capsule(height=1.0, radius=0.1, count=[16, 16])
    j1, b1 = skeletonize_joints(cap.vertices, cap.faces)
    j2, b2 = skeletonize_joints(cap.vertices, cap.faces[:, ::-1])
    assert np.abs(j1 - j2).max() < 1e-2 and (b1 == b2).all()
    assert SurfaceQuery(cap.vertices, cap.faces).inside(j2).all()


def test_torus_cycle_is_broken_and_joints_stay_inside():
    torus = trimesh.creation.torus(major_radius=0.5, minor_radius=0.1, major_sections=64, minor_sections=16)
    joints, bones = skeletonize_joints(torus.vertices, torus.faces)
    check_tree(joints, bones)
    core = np.abs(np.linalg.norm(joints[:, :2], axis=1) - 0.5)
    assert np.sqrt(core**2 + joints[:, 2] ** 2).max() < 0.1, "within the tube of the core circle"
    assert SurfaceQuery(torus.vertices, torus.faces).inside(joints).all()


def test_separate_parts_are_joined_and_tiny_parts_ignored():
    a = capsules([((0, 0, 0), (1, 0, 0))], R, 0.025)
    b = capsules([((0, 0.5, 0), (1, 0.5, 0))], R, 0.025)
    speck = capsules([((0.5, 1.0, 0), (0.52, 1.0, 0))], 0.01, 0.004)
    v = np.vstack([a[0], b[0], speck[0]])
    f = np.vstack([a[1], b[1] + len(a[0]), speck[1] + len(a[0]) + len(b[0])])
    joints, bones = skeletonize_joints(v, f)
    check_tree(joints, bones)
    assert (np.minimum(np.abs(joints[:, 1]), np.abs(joints[:, 1] - 0.5)) < 0.3 * R).all()
    assert (joints[:, 1] < 0.25).sum() >= 3 and (joints[:, 1] > 0.25).sum() >= 3


def test_bad_input():
    v, f = capsules([((0, 0, 0), (1, 0, 0))], R, 0.04)
    with pytest.raises(PdtError, match="unknown method"):
        skeletonize_joints(v, f, method="medial")
    with pytest.raises(PdtError, match="vertices"):
        skeletonize_joints(v[:, :2], f)
    with pytest.raises(PdtError, match="out of range"):
        skeletonize_joints(v, f + len(v))
    with pytest.raises(PdtError, match="spacing"):
        skeletonize_joints(v, f, spacing=0.0)
    with pytest.raises(PdtError, match="zero extent"):
        skeletonize_joints(np.zeros((3, 3)), [[0, 1, 2]])


def test_missing_skeletor_names_the_extra(monkeypatch):
    v, f = capsules([((0, 0, 0), (1, 0, 0))], R, 0.04)
    monkeypatch.setitem(sys.modules, "skeletor", None)  # import skeletor -> ImportError
    with pytest.raises(PdtError, match=r"pdt\[skeletor\]"):
        skeletonize_joints(v, f, method="teasar")


@pytest.mark.filterwarnings("ignore:The inplace keyword")  # inside skeletor, with pandas 3
@pytest.mark.parametrize("method", ["teasar", "skeletor-wavefront"])
def test_skeletor_methods_on_the_t(method):
    pytest.importorskip("skeletor")
    v, f = capsules(T_SHAPE, R, 0.02)
    joints, bones = skeletonize_joints(v, f, method=method)
    check_tree(joints, bones)
    assert (axis_distance(joints, T_SHAPE) < R).all()
    deg = degrees(joints, bones)
    branch = joints[deg >= 3]
    assert len(branch) == 1 and np.linalg.norm(branch[0]) < 2 * R
    assert tips_matched(joints[deg == 1], T_TIPS, 1.5 * R)


def test_timing_on_a_5k_vertex_mesh(capsys):
    v, f = capsules(T_SHAPE, R, 0.0155)
    assert 4500 < len(v) < 6500
    start = time.perf_counter()
    skeletonize_joints(v, f)
    seconds = time.perf_counter() - start
    with capsys.disabled():
        print(f"\nskeletonize_joints (wavefront): {len(v)} vertices in {seconds:.2f} s")
    assert seconds < 20
