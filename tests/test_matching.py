import numpy as np
import pytest

from pdt.errors import PdtError
from pdt.matching import match


def test_matches_brute_force():
    rng = np.random.default_rng(0)
    ref, targets = rng.uniform(-0.5, 0.5, (2000, 3)), rng.uniform(-0.5, 0.5, (37, 3))
    x0, index = match(ref, targets)
    brute = np.argmin(((ref[:, None] - targets[None]) ** 2).sum(-1), axis=1)
    np.testing.assert_array_equal(index, brute)
    np.testing.assert_array_equal(x0, targets[brute])
    assert x0.shape == (2000, 3) and index.dtype == np.int64


def test_single_target_and_empty_ref():
    x0, index = match(np.random.default_rng(1).normal(size=(5, 3)), np.array([[1.0, 2, 3]]))
    np.testing.assert_array_equal(x0, np.tile([1.0, 2, 3], (5, 1)))
    assert match(np.zeros((0, 3)), np.ones((2, 3)))[0].shape == (0, 3)


def test_no_targets_raises():
    with pytest.raises(PdtError, match="no target"):
        match(np.zeros((4, 3)), np.zeros((0, 3)))
