"""Skeleton metrics: joints (CD-J2J, Hungarian precision / recall / IoU) and bones (CD-J2B, CD-B2B).

Conventions (write them into every report; see `CONVENTIONS`):
- The ground-truth joints are first merged with `merge_close_joints(truth, merge_tol)` (RigNet
  stores duplicated roots; merge_tol = 0.0025 in the unit-box frame). Predicted joints are used as
  given. All distances are Euclidean, in the frame the joints are given in (the unit box).
- CD-J2J = (mean_p min_g |p - g| + mean_g min_p |p - g|) / 2: the AVERAGE of the two directed
  means. This is how RigNet's evaluation code computes its Chamfer distances (as we recall it: the
  sum of the two directed means, halved; not re-checked against its source here) and reads as the
  paper's "average bi-directional distance". Note that the point-cloud CD of `metrics.chamfer` is
  the SUM of the two directed means (twice this value for the same sets); both directed terms are
  returned, so either convention can be reported.
- Matching: one-to-one Hungarian assignment (scipy's linear_sum_assignment) minimising the total
  Euclidean distance between predicted and ground-truth joints (min(P, G) pairs); a matched pair
  with distance <= tolerance (0.1) is a hit. precision = hits / P, recall = hits / G,
  IoU = hits / (P + G - hits). Hungarian minimises total distance, not the number of hits, which is
  the paper's (and RigNet's) definition; it can differ from greedy nearest-first matching.
- Empty sets: precision, recall and IoU are 0 when P = 0 or G = 0; every Chamfer term that needs a
  nearest neighbour in an empty set is inf (as `metrics.chamfer`), so an empty prediction can never
  look good when averaged.
- CD-J2B = (mean over joints of A of the distance to the nearest bone segment of B + the same from
  B to A) / 2. CD-B2B = (mean over the bone curves of A of the distance to the nearest bone segment
  of B + the same from B to A) / 2, where "mean over the bone curves" is the length-weighted mean,
  computed by the midpoint rule on sub-segments no longer than `step` (0.005) with the exact
  point-to-segment distance on the other side. RigNet's B2B samples points along the bones at a
  fixed spacing and averages over the samples with equal weights (to our recollection of its code);
  that is the same length-weighted mean up to the sampling error, which the midpoint rule keeps at
  O(step^2).
  A skeleton with no bone (or no joint) gives inf for the terms that need its bones.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from pdt.errors import PdtError
from pdt.geometry.checks import as_points
from pdt.rigging.rig import merge_close_joints

CONVENTIONS = (
    "joints: ground truth merged within 0.0025 first; CD-J2J = average (not sum) of the two directed "
    "mean nearest-joint distances (RigNet); Hungarian matching on Euclidean distance, a pair within "
    "0.1 is a hit, precision = hits/pred, recall = hits/truth, IoU = hits/(pred+truth-hits); empty "
    "sets: precision/recall/IoU 0, CD inf. bones: CD-J2B = average of the two directed mean "
    "joint-to-nearest-segment distances; CD-B2B = average of the two directed length-weighted mean "
    "distances from one skeleton's bone curves to the other's segments (midpoint rule, step 0.005)."
)


def _points(a, name: str) -> np.ndarray:
    return as_points(a, name)


def _bones(b, num_joints: int, name: str) -> np.ndarray:
    e = np.asarray(b)
    if e.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if e.ndim != 2 or e.shape[1] != 2:
        raise PdtError(f"{name} must have shape (B, 2), got {e.shape}")
    e = e.astype(np.int64)
    if e.min() < 0 or e.max() >= num_joints:
        raise PdtError(f"{name}: joint index out of range (0..{num_joints - 1})")
    return e


def _directed_mean(src: np.ndarray, dst: np.ndarray) -> float:
    """mean over src of the distance to the nearest dst point; inf if either is empty."""
    if len(src) == 0 or len(dst) == 0:
        return float("inf")
    d, _ = cKDTree(dst).query(src)
    return float(d.mean())


def joint_metrics(
    pred: np.ndarray, truth: np.ndarray, tolerance: float = 0.1, merge_tol: float = 0.0025
) -> dict[str, float]:
    """Joint metrics between predicted joints (P, 3) and ground-truth joints (G, 3).

    Returns {"CD-J2J", "J2J pred->truth", "J2J truth->pred", "precision", "recall", "IoU",
    "hits", "num_pred", "num_truth"} (num_truth counts the merged ground truth). See the module
    docstring for the conventions.
    """
    if tolerance < 0 or merge_tol < 0:
        raise PdtError(f"joint metrics: tolerance ({tolerance}) and merge_tol ({merge_tol}) must be >= 0")
    p = _points(pred, "predicted joints")
    g = _points(truth, "ground-truth joints")
    if merge_tol > 0 and len(g):
        g, _ = merge_close_joints(g, merge_tol)
    n_p, n_g = len(p), len(g)
    to_truth, to_pred = _directed_mean(p, g), _directed_mean(g, p)
    hits = int(np.count_nonzero(_hungarian_hits(p, g, tolerance)))
    union = n_p + n_g - hits
    return {
        "CD-J2J": (to_truth + to_pred) / 2,
        "J2J pred->truth": to_truth,
        "J2J truth->pred": to_pred,
        "precision": hits / n_p if n_p and n_g else 0.0,
        "recall": hits / n_g if n_p and n_g else 0.0,
        "IoU": hits / union if n_p and n_g else 0.0,
        "hits": hits,
        "num_pred": n_p,
        "num_truth": n_g,
    }


def _hungarian_hits(p: np.ndarray, g: np.ndarray, tolerance: float) -> np.ndarray:
    """(P,) bool: predicted joint i is a hit (its Hungarian partner lies within `tolerance`)."""
    flags = np.zeros(len(p), dtype=bool)
    if len(p) and len(g):
        cost = np.linalg.norm(p[:, None, :] - g[None, :, :], axis=-1)  # (P, G)
        rows, cols = linear_sum_assignment(cost)
        flags[rows[cost[rows, cols] <= tolerance]] = True
    return flags


def hit_flags(pred: np.ndarray, truth: np.ndarray, tolerance: float = 0.1, merge_tol: float = 0.0025) -> np.ndarray:
    """(P,) bool: which predicted joints `joint_metrics` counts as hits (same merge and matching)."""
    p = _points(pred, "predicted joints")
    g = _points(truth, "ground-truth joints")
    if merge_tol > 0 and len(g):
        g, _ = merge_close_joints(g, merge_tol)
    return _hungarian_hits(p, g, tolerance)


def point_segment_distance(points: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray) -> np.ndarray:
    """Distances (M, S) from points (M, 3) to the segments [seg_a[s], seg_b[s]] ((S, 3) each).

    A zero-length segment is its point."""
    d = seg_b - seg_a  # (S, 3)
    dd = np.einsum("sk,sk->s", d, d)
    rel = points[:, None, :] - seg_a[None, :, :]  # (M, S, 3)
    t = np.einsum("msk,sk->ms", rel, d) / np.where(dd > 0, dd, 1.0)
    t = np.clip(np.where(dd > 0, t, 0.0), 0.0, 1.0)
    return np.linalg.norm(rel - t[..., None] * d[None, :, :], axis=-1)


def _nearest_segment(points: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """(M,) distance from each point to the nearest segment, in chunks to bound memory."""
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        out[s : s + chunk] = point_segment_distance(points[s : s + chunk], seg_a, seg_b).min(axis=1)
    return out


def bone_samples(joints: np.ndarray, bones: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints (N, 3) of sub-segments no longer than `step` along every bone, and their
    weights (N,) = sub-segment lengths (a zero-length bone gives its point with weight 0)."""
    a, b = joints[bones[:, 0]], joints[bones[:, 1]]
    length = np.linalg.norm(b - a, axis=1)
    n = np.maximum(1, np.ceil(length / step).astype(np.int64))
    bone = np.repeat(np.arange(len(bones)), n)
    k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)  # index of the sub-segment in its bone
    t = (k + 0.5) / n[bone]
    return a[bone] + t[:, None] * (b - a)[bone], (length / n)[bone]


def _canonical_bones(bones: np.ndarray) -> np.ndarray:
    """Drop self-loops and repeated bones (in either direction)."""
    e = bones[bones[:, 0] != bones[:, 1]]
    if len(e) == 0:
        return e.reshape(0, 2)
    return np.unique(np.sort(e, axis=1), axis=0)


def bone_metrics(
    pred_joints: np.ndarray,
    pred_bones: np.ndarray,
    true_joints: np.ndarray,
    true_bones: np.ndarray,
    step: float = 0.005,
    merge_tol: float = 0.0025,
) -> dict[str, float]:
    """CD-J2B and CD-B2B between a predicted skeleton (joints (P, 3), bones (B, 2) joint index
    pairs) and the ground truth (joints (G, 3), bones (C, 2)).

    Ground-truth joints closer than merge_tol are merged first (bones remapped; bones between
    merged joints dropped). Returns {"CD-J2B", "J2B pred->truth", "J2B truth->pred", "CD-B2B",
    "B2B pred->truth", "B2B truth->pred"}; see the module docstring for the conventions.
    """
    if step <= 0 or merge_tol < 0:
        raise PdtError(f"bone metrics: step ({step}) must be > 0 and merge_tol ({merge_tol}) >= 0")
    pj = _points(pred_joints, "predicted joints")
    tj = _points(true_joints, "ground-truth joints")
    pb = _canonical_bones(_bones(pred_bones, len(pj), "predicted bones"))
    tb = _bones(true_bones, len(tj), "ground-truth bones")
    if merge_tol > 0 and len(tj):
        tj, labels = merge_close_joints(tj, merge_tol)
        tb = labels[tb]
    tb = _canonical_bones(tb)

    def j2b(joints, other_joints, other_bones) -> float:
        if len(joints) == 0 or len(other_bones) == 0:
            return float("inf")
        a, b = other_joints[other_bones[:, 0]], other_joints[other_bones[:, 1]]
        return float(_nearest_segment(joints, a, b).mean())

    def b2b(joints, bones, other_joints, other_bones) -> float:
        if len(bones) == 0 or len(other_bones) == 0:
            return float("inf")
        pts, w = bone_samples(joints, bones, step)
        if w.sum() <= 0:  # only zero-length bones (cannot happen after _canonical_bones unless joints coincide)
            w = np.ones_like(w)
        a, b = other_joints[other_bones[:, 0]], other_joints[other_bones[:, 1]]
        return float(np.sum(w * _nearest_segment(pts, a, b)) / w.sum())

    j_pt, j_tp = j2b(pj, tj, tb), j2b(tj, pj, pb)
    b_pt, b_tp = b2b(pj, pb, tj, tb), b2b(tj, tb, pj, pb)
    return {
        "CD-J2B": (j_pt + j_tp) / 2,
        "J2B pred->truth": j_pt,
        "J2B truth->pred": j_tp,
        "CD-B2B": (b_pt + b_tp) / 2,
        "B2B pred->truth": b_pt,
        "B2B truth->pred": b_tp,
    }
