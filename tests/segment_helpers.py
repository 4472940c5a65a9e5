"""Test helper shared by the garment tests: exact point-to-segment distances near the segments."""

import numpy as np
from scipy.spatial import cKDTree


def segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) distance from each point to the nearest of the segments a[i] -> b[i] (exact for
    distances up to 1e-3; larger ones are reported as at least that)."""
    d = b - a
    dd = np.maximum((d * d).sum(1), 1e-300)
    radius = 0.5 * float(np.sqrt(dd.max())) + 1e-3
    cand = cKDTree((a + b) / 2).query_ball_point(points, radius)
    rows = np.repeat(np.arange(len(points)), [len(c) for c in cand])
    cols = np.concatenate([np.asarray(c, dtype=np.int64) for c in cand])
    out = np.full(len(points), 1e-3)
    if len(cols):
        p = points[rows]
        t = np.clip(((p - a[cols]) * d[cols]).sum(-1) / dd[cols], 0.0, 1.0)
        dist = np.linalg.norm(a[cols] + t[:, None] * d[cols] - p, axis=1)
        np.minimum.at(out, rows, dist)
    return out
