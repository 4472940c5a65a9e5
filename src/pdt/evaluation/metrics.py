"""Metrics between point sets, in the unit-box frame of the reference shape.

Conventions (write them into every report; see `CONVENTIONS`):
- CD(A, B) = mean_a min_b |a - b| + mean_b min_a |a - b| (Euclidean); `squared=True` squares the
  distances (the point-cloud generation papers' variant).
- Point-level MMD, COV, 1-NNA between the output sample O and the reference sample R (8192 points
  each in the paper): MMD = mean over r in R of min_o |r - o|; COV = share of R that is the nearest
  R-point of some o in O; 1-NNA = leave-one-out 1-nearest-neighbour accuracy over O u R (0.5 ideal:
  O and R indistinguishable; 1 far apart). Points at one position are indistinguishable: their
  score is the share of the query's label there (so identical sets give 0.5).
- Keypoint recovery: recall = share of true points with a predicted point within tol; precision =
  share of predicted points within tol of a true point.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

CONVENTIONS = (
    "CD = mean_a min_b |a-b| + mean_b min_a |a-b| (Euclidean, unit-box frame of the reference); "
    "MMD, COV, 1-NNA at the point level between output and reference samples (1-NNA 0.5 is ideal); "
    "keypoint recall/precision at a tolerance in the same frame."
)


def chamfer(a: np.ndarray, b: np.ndarray, squared: bool = False) -> float:
    """Symmetric Chamfer distance between (Na, 3) and (Nb, 3) point sets."""
    if len(a) == 0 or len(b) == 0:
        return float("inf")
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    if squared:
        da, db = da**2, db**2
    return float(da.mean() + db.mean())


def mmd_cov_1nna(output: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """Point-level MMD, COV and 1-NNA between output samples O (No, 3) and reference samples R (Nr, 3)."""
    o, r = np.asarray(output, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    d_ro, _ = cKDTree(o).query(r)
    mmd = float(d_ro.mean())
    _, nearest_r = cKDTree(r).query(o)
    cov = float(len(np.unique(nearest_r)) / len(r))
    both = np.concatenate([o, r])
    label = np.concatenate([np.zeros(len(o), bool), np.ones(len(r), bool)])
    tree = cKDTree(both)
    d, idx = tree.query(both, k=2)  # the nearest is the point itself (or an exact duplicate)
    # leave one out: the nearest other point decides. Where the nearest other point sits at the very
    # same position, no classifier can tell the points there apart: the score is the share of the
    # query's label among all points at that position, itself included (identical sets give 0.5).
    nn = np.where(idx[:, 0] == np.arange(len(both)), idx[:, 1], idx[:, 0])
    dn = np.where(idx[:, 0] == np.arange(len(both)), d[:, 1], d[:, 0])
    correct = (label[nn] == label).astype(np.float64)
    same_pos = tree.query_ball_point(both[dn == 0], r=0.0) if np.any(dn == 0) else []
    for row, members in zip(np.flatnonzero(dn == 0), same_pos):
        correct[row] = np.mean(label[members] == label[row])
    return {"MMD": mmd, "COV": cov, "1-NNA": float(correct.mean())}


def keypoint_recovery(predicted: np.ndarray, truth: np.ndarray, tolerance: float) -> dict[str, float]:
    """recall = share of true points with a predicted point within `tolerance`;
    precision = share of predicted points within `tolerance` of a true point. Empty sets score 0."""
    if len(predicted) == 0 or len(truth) == 0:
        return {"recall": 0.0, "precision": 0.0}
    d_true, _ = cKDTree(predicted).query(truth)
    d_pred, _ = cKDTree(truth).query(predicted)
    return {"recall": float(np.mean(d_true <= tolerance)), "precision": float(np.mean(d_pred <= tolerance))}
