"""Metrics shared by the engine's demo and tests (applications add their own)."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def keypoint_recovery(predicted: np.ndarray, truth: np.ndarray, tolerance: float) -> dict[str, float]:
    """recall = share of true points with a predicted point within `tolerance`;
    precision = share of predicted points within `tolerance` of a true point. Empty sets score 0."""
    if len(predicted) == 0 or len(truth) == 0:
        return {"recall": 0.0, "precision": 0.0}
    d_true, _ = cKDTree(predicted).query(truth)
    d_pred, _ = cKDTree(truth).query(predicted)
    return {"recall": float(np.mean(d_true <= tolerance)), "precision": float(np.mean(d_pred <= tolerance))}
