"""Feature-line metrics on hand-checkable point sets."""
import numpy as np
import pytest

from pdt.errors import PdtError
from pdt.evaluation.line_metrics import CONVENTIONS, line_metrics, tolerance_key
from pdt.evaluation.metrics import chamfer


def _line(n=101):
    """Points 0.01 apart on the x axis from 0 to 1."""
    return np.stack([np.linspace(0, 1, n), np.zeros(n), np.zeros(n)], 1)


def test_identical_sets():
    a = _line()
    m = line_metrics(a, a)
    assert m["CD"] == 0.0 and m["num_pred"] == m["num_truth"] == 101
    for tau in (0.005, 0.01, 0.02):
        assert m[f"precision@{tau:g}"] == m[f"recall@{tau:g}"] == m[f"F@{tau:g}"] == 1.0


def test_known_offset():
    truth = _line()
    pred = truth + [0, 0.008, 0]  # every point 0.008 from its twin, the nearest truth point
    m = line_metrics(pred, truth)
    assert m["CD_pred_to_truth"] == pytest.approx(0.008)
    assert m["CD_truth_to_pred"] == pytest.approx(0.008)
    assert m["CD"] == pytest.approx(0.016) == pytest.approx(chamfer(pred, truth)), "the sum, as metrics.chamfer"
    assert m["precision@0.005"] == m["recall@0.005"] == m["F@0.005"] == 0.0
    assert m["precision@0.01"] == m["recall@0.01"] == m["F@0.01"] == 1.0
    assert m["F@0.02"] == 1.0


def test_missing_half_of_the_truth():
    truth = _line()
    pred = truth[truth[:, 0] < 0.495]  # 50 points: x = 0 .. 0.49
    m = line_metrics(pred, truth, tolerances=[0.005])
    assert m["precision@0.005"] == 1.0
    assert m["recall@0.005"] == pytest.approx(50 / 101)
    assert m["F@0.005"] == pytest.approx(2 * (50 / 101) / (1 + 50 / 101))
    # with a tolerance of 0.1 the 10 truth points x = 0.50 .. 0.59 are reached too
    assert line_metrics(pred, truth, tolerances=[0.1])["recall@0.1"] == pytest.approx(60 / 101)
    # CD by hand: the missing truth points x = 0.50 .. 1.00 are (x - 0.49) from the prediction
    missing = np.arange(50, 101) * 0.01 - 0.49
    assert m["CD"] == pytest.approx(missing.sum() / 101)


def test_exactly_half_recall_and_spurious_predictions():
    truth = np.array([[0.0, 0, 0], [1, 0, 0]])
    pred = np.array([[0.0, 0, 0.001], [0, 5, 0], [0, 6, 0], [0, 7, 0]])
    m = line_metrics(pred, truth, tolerances=(0.01,))
    assert m["recall@0.01"] == 0.5 and m["precision@0.01"] == 0.25
    assert m["F@0.01"] == pytest.approx(2 * 0.5 * 0.25 / 0.75)
    assert m["CD_pred_to_truth"] == pytest.approx((0.001 + 5 + 6 + 7) / 4)
    assert m["CD_truth_to_pred"] == pytest.approx((0.001 + np.sqrt(1 + 1e-6)) / 2)


def test_tolerance_is_inclusive():
    m = line_metrics(np.array([[0.0, 0, 0]]), np.array([[0.0, 0.25, 0]]), tolerances=(0.25,))
    assert m["precision@0.25"] == m["recall@0.25"] == 1.0


def test_empty_prediction_and_truth():
    truth = _line()
    for pred, gt in ((np.zeros((0, 3)), truth), ([], truth), (truth, np.zeros((0, 3)))):
        m = line_metrics(pred, gt)
        assert m["CD"] == float("inf")
        assert all(m[tolerance_key(k, t)] == 0.0 for k in ("precision", "recall", "F") for t in (0.005, 0.01, 0.02))
    assert line_metrics([], truth)["num_pred"] == 0


def test_bad_inputs_and_conventions():
    a = _line()
    with pytest.raises(PdtError, match="shape"):
        line_metrics(a[:, :2], a)
    bad = a.copy()
    bad[3, 0] = np.nan
    with pytest.raises(PdtError, match="NaN"):
        line_metrics(a, bad)
    for tol in ((0.0,), (-1,), (float("inf"),), ("x",)):
        with pytest.raises(PdtError, match="tolerance"):
            line_metrics(a, a, tolerances=tol)
    assert set(line_metrics(a, a, tolerances=0.01)) >= {"precision@0.01", "recall@0.01", "F@0.01"}
    assert "sum of the two directed means" in CONVENTIONS and "recall@tau" in CONVENTIONS
    assert tolerance_key("F", 0.01) == "F@0.01"
