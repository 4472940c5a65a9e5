"""Feature-line metrics: Chamfer distance and precision / recall / F-score at distance tolerances.

Conventions (write them into every report; see `CONVENTIONS`):
- pred (P, 3): the predicted line points (the network's output points, or samples of the
  extracted polylines); truth (G, 3): dense samples of the ground-truth seams and boundaries.
  Euclidean distances, in the unit-box frame of the reference shape, as `metrics.py`.
- CD = mean_p min_g |p - g| + mean_g min_p |p - g|: the SUM of the two directed mean nearest
  distances, exactly `metrics.chamfer` (not the average used by the joint metrics). Both directed
  terms are returned too ("CD_pred_to_truth", "CD_truth_to_pred").
- For each tolerance tau (default 0.005, 0.01, 0.02): precision@tau = share of predicted points
  with a truth point within tau (distance <= tau); recall@tau = share of truth points with a
  predicted point within tau; F@tau = 2 precision recall / (precision + recall), 0 when both are 0.
  These are point-level, not matched one-to-one: many predicted points may share one truth point.
- Empty sets: an empty prediction (or truth) gives CD inf and precision, recall, F 0, as
  `metrics.chamfer` and `metrics.keypoint_recovery` do.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from pdt.errors import PdtError
from pdt.geometry.checks import as_points

CONVENTIONS = (
    "lines: CD = mean_p min_g |p-g| + mean_g min_p |p-g| (sum of the two directed means, as "
    "metrics.chamfer; Euclidean, unit-box frame) between predicted line points and dense ground-truth "
    "line samples; precision@tau = share of predicted points within tau of a truth point, "
    "recall@tau = share of truth points within tau of a predicted point, F@tau their harmonic mean "
    "(0 when both 0); point-level, no one-to-one matching; empty sets: CD inf, scores 0."
)

DEFAULT_TOLERANCES = (0.005, 0.01, 0.02)


def _points(a, name: str) -> np.ndarray:
    return as_points(a, f"line_metrics: {name}")


def tolerance_key(kind: str, tau: float) -> str:
    """The result key of a per-tolerance score, e.g. tolerance_key("F", 0.01) == "F@0.01"."""
    return f"{kind}@{tau:g}"


def line_metrics(pred: np.ndarray, truth: np.ndarray, tolerances=DEFAULT_TOLERANCES) -> dict[str, float]:
    """CD and precision / recall / F-score at each tolerance between predicted line points (P, 3)
    and ground-truth line samples (G, 3); conventions in the module docstring.

    Returns {"CD", "CD_pred_to_truth", "CD_truth_to_pred", "num_pred", "num_truth"} and, for each
    tau, "precision@tau", "recall@tau", "F@tau" (keys from `tolerance_key`, tau formatted with %g).
    Raises PdtError for a bad shape, non-finite points or a tolerance that is not a positive number.
    """
    p = _points(pred, "pred")
    g = _points(truth, "truth")
    taus = []
    for tau in np.atleast_1d(np.asarray(tolerances, dtype=object)).tolist():
        try:
            t = float(tau)
        except (TypeError, ValueError):
            raise PdtError(f"line_metrics: tolerance {tau!r} is not a number") from None
        if not np.isfinite(t) or t <= 0:
            raise PdtError(f"line_metrics: tolerances must be positive and finite, got {tau!r}")
        taus.append(t)
    out: dict[str, float] = {"num_pred": len(p), "num_truth": len(g)}
    if len(p) == 0 or len(g) == 0:
        out.update({"CD": float("inf"), "CD_pred_to_truth": float("inf"), "CD_truth_to_pred": float("inf")})
        for t in taus:
            out.update({tolerance_key("precision", t): 0.0, tolerance_key("recall", t): 0.0, tolerance_key("F", t): 0.0})
        return out
    d_pred, _ = cKDTree(g).query(p)  # each predicted point to the nearest truth point
    d_truth, _ = cKDTree(p).query(g)
    out["CD_pred_to_truth"] = float(d_pred.mean())
    out["CD_truth_to_pred"] = float(d_truth.mean())
    out["CD"] = out["CD_pred_to_truth"] + out["CD_truth_to_pred"]
    for t in taus:
        precision = float(np.mean(d_pred <= t))
        recall = float(np.mean(d_truth <= t))
        f = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
        out.update({tolerance_key("precision", t): precision, tolerance_key("recall", t): recall, tolerance_key("F", t): f})
    return out
