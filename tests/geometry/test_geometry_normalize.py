import json

import numpy as np
import pytest

from pdt.errors import PdtError
from pdt.geometry.normalize import Normalization, fit_unit_box


def test_unit_box_and_round_trip():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500, 3)) * [3.0, 0.2, 7.0] + [100.0, -5.0, 2.0]
    norm = fit_unit_box(pts)
    unit = norm.apply(pts)
    lo, hi = unit.min(axis=0), unit.max(axis=0)
    np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=1e-12)
    assert np.isclose((hi - lo).max(), 1.0)
    assert np.all(unit >= -0.5 - 1e-12) and np.all(unit <= 0.5 + 1e-12)
    np.testing.assert_allclose(norm.undo(unit), pts, rtol=1e-12, atol=1e-10)


def test_dict_round_trip():
    norm = fit_unit_box(np.array([[0.0, 0, 0], [2, 1, 1]]))
    back = Normalization.from_dict(json.loads(json.dumps(norm.to_dict())))
    assert back == norm
    np.testing.assert_allclose(back.center, [1.0, 0.5, 0.5])
    assert back.scale == 0.5


@pytest.mark.parametrize("pts", [np.ones((4, 3)), np.zeros((0, 3)), np.array([[0.0, 0, np.inf], [1, 1, 1]])])
def test_degenerate_inputs(pts):
    with pytest.raises(PdtError):
        fit_unit_box(pts)


def test_bad_dict():
    with pytest.raises(PdtError):
        Normalization.from_dict({"center": [0, 0], "scale": 1})
    with pytest.raises(PdtError):
        Normalization.from_dict({"center": [0, 0, 0], "scale": -1})
