"""Checking point arrays handed to pdt's functions (one message style everywhere)."""
from __future__ import annotations

import numpy as np

from pdt.errors import PdtError


def as_points(points, name: str) -> np.ndarray:
    """points -> (N, 3) float64; an empty input gives (0, 3). Raises PdtError for another shape or
    non-finite coordinates, naming `name` and the first bad point."""
    p = np.asarray(points, dtype=np.float64)
    if p.size == 0:
        return np.zeros((0, 3))
    if p.ndim != 2 or p.shape[1] != 3:
        raise PdtError(f"{name} must have shape (N, 3), got {p.shape}")
    if not np.isfinite(p).all():
        bad = ~np.isfinite(p).all(axis=1)
        raise PdtError(f"{name}: {int(bad.sum())} points have NaN or infinite coordinates (first is point {int(np.argmax(bad))})")
    return p
