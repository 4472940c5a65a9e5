"""Joint and bone metrics on hand-checkable skeletons."""
import math

import numpy as np
import pytest

from pdt.errors import PdtError
from pdt.evaluation.joint_metrics import (
    CONVENTIONS,
    bone_metrics,
    bone_samples,
    hit_flags,
    joint_metrics,
    point_segment_distance,
)


def _grid_joints():
    """27 joints on a 0.2-spaced grid: every nearest other joint is 0.2 away."""
    g = np.arange(3) * 0.2
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)


def test_identical_sets():
    j = _grid_joints()
    m = joint_metrics(j, j)
    assert m["CD-J2J"] == 0.0
    assert m["IoU"] == m["precision"] == m["recall"] == 1.0
    assert m["num_pred"] == m["num_truth"] == m["hits"] == 27


def test_known_shift_gives_the_shift():
    j = _grid_joints()
    shift = np.array([0.03, -0.04, 0.0])  # length 0.05: well under half the spacing and the tolerance
    m = joint_metrics(j + shift, j)
    assert m["CD-J2J"] == pytest.approx(0.05)
    assert m["J2J pred->truth"] == pytest.approx(0.05) and m["J2J truth->pred"] == pytest.approx(0.05)
    assert m["IoU"] == 1.0
    # beyond the tolerance every pair misses, but the CD is unchanged
    m = joint_metrics(j + shift, j, tolerance=0.049)
    assert m["hits"] == 0 and m["IoU"] == 0.0 and m["CD-J2J"] == pytest.approx(0.05)


def test_one_extra_far_joint():
    j = _grid_joints()
    g = len(j)
    m = joint_metrics(np.vstack([j, [[5.0, 5.0, 5.0]]]), j)
    assert m["precision"] == pytest.approx(g / (g + 1))
    assert m["recall"] == 1.0
    assert m["IoU"] == pytest.approx(g / (g + 1))
    far = np.linalg.norm([5.0 - 0.4] * 3)  # nearest truth joint of the extra one is (0.4, 0.4, 0.4)
    assert m["J2J pred->truth"] == pytest.approx(far / (g + 1))
    assert m["J2J truth->pred"] == 0.0


def test_duplicated_ground_truth_joints_are_merged():
    truth = np.array([[0.0, 0, 0], [0.001, 0, 0], [0.5, 0, 0]])  # a RigNet-style duplicated root
    pred = np.array([[0.0005, 0, 0], [0.5, 0, 0]])
    m = joint_metrics(pred, truth)
    assert m["num_truth"] == 2 and m["recall"] == 1.0 and m["precision"] == 1.0
    assert m["CD-J2J"] == pytest.approx(0.0, abs=1e-15)  # the merged joint is the pair's mean
    m0 = joint_metrics(pred, truth, merge_tol=0.0)
    assert m0["num_truth"] == 3 and m0["recall"] == pytest.approx(2 / 3)
    # joints 0.003 apart are two joints
    assert joint_metrics(pred, [[0.0, 0, 0], [0.003, 0, 0]])["num_truth"] == 2


def _greedy_hits(pred, truth, tol):
    """Nearest pair first, without replacement (the matching that Hungarian is not)."""
    d = np.linalg.norm(pred[:, None] - truth[None], axis=-1)
    hits = 0
    for _ in range(min(d.shape)):
        i, k = np.unravel_index(np.argmin(d), d.shape)
        hits += d[i, k] <= tol
        d[i, :] = np.inf
        d[:, k] = np.inf
    return hits


def test_hungarian_differs_from_greedy():
    # on a line: b=-0.09, x=0, a=0.01, y=0.1. Greedy takes a-x (0.01) first and leaves b-y (0.19, a
    # miss); the minimum-total assignment is b-x + a-y (0.09 + 0.09 < 0.01 + 0.19), two hits.
    pred = np.array([[0.01, 0, 0], [-0.09, 0, 0]])
    truth = np.array([[0.0, 0, 0], [0.1, 0, 0]])
    assert _greedy_hits(pred, truth, 0.1) == 1
    m = joint_metrics(pred, truth, tolerance=0.1)
    assert m["hits"] == 2 and m["precision"] == 1.0 and m["IoU"] == 1.0
    # CD-J2J: pred -> truth (0.01 + 0.09) / 2, truth -> pred (0.01 + 0.09) / 2
    assert m["CD-J2J"] == pytest.approx(0.05)


def test_empty_sets():
    j = _grid_joints()
    for pred, truth in [(np.zeros((0, 3)), j), (j, np.zeros((0, 3))), ([], [])]:
        m = joint_metrics(pred, truth)
        assert m["precision"] == m["recall"] == m["IoU"] == 0.0
        assert m["CD-J2J"] == math.inf


def test_bad_input():
    with pytest.raises(PdtError, match="shape"):
        joint_metrics(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(PdtError, match="out of range"):
        bone_metrics(np.zeros((2, 3)), [[0, 2]], np.zeros((2, 3)), [[0, 1]])


def test_point_segment_distance_against_dense_sampling():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(50, 3))
    a, b = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
    a[3] = b[3]  # a zero-length segment
    t = np.linspace(0, 1, 20001)
    dense = a[:, None] + t[None, :, None] * (b - a)[:, None]  # (S, T, 3)
    naive = np.linalg.norm(pts[:, None, None] - dense[None], axis=-1).min(axis=2)
    assert np.allclose(point_segment_distance(pts, a, b), naive, atol=1e-3)


def test_bone_samples_cover_the_bones_by_length():
    joints = np.array([[0.0, 0, 0], [1, 0, 0], [1, 0.3, 0]])
    pts, w = bone_samples(joints, np.array([[0, 1], [1, 2]]), 0.1)
    assert len(pts) == 10 + 3 and w.sum() == pytest.approx(1.3)
    assert np.allclose(pts[:10, 0], np.arange(10) * 0.1 + 0.05)


# the L-shaped truth: bones (0,0,0)-(1,0,0) and (1,0,0)-(1,1,0); the prediction: one bone
# (0,0.2,0)-(1,0.2,0), parallel to the first truth bone at 0.2.
L_TRUTH = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]]), np.array([[0, 1], [1, 2]])
L_PRED = np.array([[0.0, 0.2, 0], [1, 0.2, 0]]), np.array([[0, 1]])


def test_two_bone_skeleton_exact_values():
    m = bone_metrics(*L_PRED, *L_TRUTH)
    # joints -> bones: pred (0,.2) is 0.2 from the first bone, (1,.2) lies on the second: mean 0.1.
    # truth (0,0) and (1,0) are 0.2 from the pred bone, (1,1) is 0.8: mean 0.4.
    assert m["J2B pred->truth"] == pytest.approx(0.1)
    assert m["J2B truth->pred"] == pytest.approx(0.4)
    assert m["CD-J2B"] == pytest.approx(0.25)
    # bones -> bones: along the pred bone (x, .2) the distance is min(0.2, 1 - x):
    # 0.8 * 0.2 + int_0.8^1 (1 - x) dx = 0.18. Along the truth bones: 0.2 on the first (length 1),
    # |y - 0.2| on the second: int_0^1 |y - .2| dy = 0.34; length-weighted (0.2 + 0.34) / 2 = 0.27.
    assert m["B2B pred->truth"] == pytest.approx(0.18, abs=1e-12)
    assert m["B2B truth->pred"] == pytest.approx(0.27, abs=1e-12)
    assert m["CD-B2B"] == pytest.approx(0.225, abs=1e-12)
    # and the joints alone: pred -> truth 0.2, truth -> pred (0.2 + 0.2 + 0.8) / 3
    assert joint_metrics(L_PRED[0], L_TRUTH[0])["CD-J2J"] == pytest.approx((0.2 + 0.4) / 2)


def test_bone_metrics_identical_shifted_and_merged():
    j, b = L_TRUTH
    m = bone_metrics(j, b, j, b)
    assert m["CD-J2B"] == 0.0 and m["CD-B2B"] == 0.0
    m = bone_metrics(j + [0, 0, 0.05], b, j, b)
    assert m["CD-J2B"] == pytest.approx(0.05) and m["CD-B2B"] == pytest.approx(0.05)
    # a duplicated root in the truth (bone dup -> root of length 0.001) is merged away; reversed and
    # repeated bones count once
    jd = np.vstack([j, [[0.001, 0, 0]]])
    bd = np.array([[3, 0], [0, 1], [1, 0], [1, 2]])
    md = bone_metrics(*L_PRED, jd, bd)
    assert md["J2B truth->pred"] == pytest.approx(0.4, abs=1e-3)
    assert md["B2B truth->pred"] == pytest.approx(0.27, abs=1e-3)


def test_bone_metrics_without_bones_are_inf():
    j, b = L_TRUTH
    m = bone_metrics(j, np.zeros((0, 2), int), j, b)
    assert m["CD-J2B"] == math.inf and m["CD-B2B"] == math.inf
    assert m["J2B pred->truth"] == 0.0  # the predicted joints still lie on the true bones


def test_conventions_name_the_choices():
    assert "average" in CONVENTIONS and "Hungarian" in CONVENTIONS and "0.0025" in CONVENTIONS


def test_hit_flags_are_the_hits_joint_metrics_counts():
    rng = np.random.default_rng(0)
    for _ in range(20):
        pred, truth = rng.uniform(-0.5, 0.5, (rng.integers(1, 15), 3)), rng.uniform(-0.5, 0.5, (rng.integers(1, 15), 3))
        flags = hit_flags(pred, truth, 0.2)
        assert flags.shape == (len(pred),)
        assert int(flags.sum()) == joint_metrics(pred, truth, 0.2)["hits"]
