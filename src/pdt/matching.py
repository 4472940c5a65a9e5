"""The matching function F of the paper: each reference point -> its nearest target point.

The training target of noisy point i is x0_i = F(ref_i). Targets per task: mesh keypoints
(unique artist-mesh vertices), skeleton joints, or dense samples on feature lines.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from pdt.errors import PdtError


def match(ref: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """F(ref): the nearest target (Euclidean, KD-tree) for every reference point.

    ref: (N, 3) float; targets: (K, 3) float, K >= 1. Returns x0 (N, 3) float64 = targets[index]
    and index (N,) int64. Raises PdtError when there are no targets or the shapes are wrong.
    """
    ref = np.asarray(ref, dtype=np.float64)
    targets = np.asarray(targets, dtype=np.float64)
    if ref.ndim != 2 or ref.shape[1] != 3:
        raise PdtError(f"matching: reference points must have shape (N, 3), got {ref.shape}")
    if targets.ndim != 2 or targets.shape[1] != 3:
        raise PdtError(f"matching: targets must have shape (K, 3), got {targets.shape}")
    if len(targets) == 0:
        raise PdtError("matching: the shape has no target points (K = 0)")
    if len(ref) == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    _, index = cKDTree(targets).query(ref, k=1)
    index = np.asarray(index, dtype=np.int64)
    return targets[index], index
