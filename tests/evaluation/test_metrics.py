"""Metrics on hand-checkable cases."""
import numpy as np
import pytest
import trimesh

from pdt.evaluation import chamfer, keypoint_recovery, mmd_cov_1nna
from pdt.geometry.sampling import sample_surface


def _sphere_samples(n, seed):
    m = trimesh.creation.icosphere(4, radius=0.5)
    return sample_surface(np.asarray(m.vertices), np.asarray(m.faces), n, np.random.default_rng(seed))[0]


def test_identical_sets():
    a = _sphere_samples(2000, 0)
    assert chamfer(a, a) == 0.0 and chamfer(a, a, squared=True) == 0.0
    m = mmd_cov_1nna(a, a)
    assert m["MMD"] == 0.0 and m["COV"] == 1.0
    assert m["1-NNA"] == pytest.approx(0.5), "every point's twin is a tie between the labels"


def test_two_samples_of_one_surface_are_indistinguishable():
    m = mmd_cov_1nna(_sphere_samples(8192, 1), _sphere_samples(8192, 2))
    assert abs(m["1-NNA"] - 0.5) < 0.03
    assert 0.5 < m["COV"] < 0.8  # independent samples cover a share of each other's points


def test_far_apart_and_hand_values():
    a = np.array([[0.0, 0, 0], [1, 0, 0]])
    b = np.array([[0.0, 0, 3], [1, 0, 3]])
    assert chamfer(a, b) == pytest.approx(6.0)
    assert chamfer(a, b, squared=True) == pytest.approx(18.0)
    m = mmd_cov_1nna(a, b)
    assert m["1-NNA"] == 1.0 and m["MMD"] == pytest.approx(3.0) and m["COV"] == 1.0
    m = mmd_cov_1nna(np.array([[0.0, 0, 0]]), b)
    assert m["COV"] == 0.5
    c = np.array([[0.0, 0, 0], [2, 0, 0]])
    assert chamfer(a, c) == pytest.approx((0 + 1) / 2 + (0 + 1) / 2)


def test_keypoint_recovery():
    truth = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    pred = np.array([[0.01, 0, 0], [1, 0.02, 0], [5, 5, 5]])
    r = keypoint_recovery(pred, truth, 0.05)
    assert r == {"recall": 0.5, "precision": pytest.approx(2 / 3)}
    assert keypoint_recovery(np.zeros((0, 3)), truth, 0.05) == {"recall": 0.0, "precision": 0.0}
