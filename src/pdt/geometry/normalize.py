"""The unit-box frame every shape is brought into before anything else.

Centre of the axis-aligned bounding box at the origin, largest side 1, so coordinates lie in
[-0.5, 0.5]. Keep the `Normalization` and `undo` it on every output written for the user.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pdt.errors import PdtError


@dataclass(frozen=True)
class Normalization:
    """The map p -> (p - center) * scale.

    center: (3,) float64, the original AABB centre. scale: float, 1 / largest original side.
    """

    center: np.ndarray
    scale: float

    def apply(self, points: np.ndarray) -> np.ndarray:
        """points (..., 3) in the original frame -> (..., 3) float64 in the unit-box frame."""
        return (np.asarray(points, dtype=np.float64) - self.center) * self.scale

    def undo(self, points: np.ndarray) -> np.ndarray:
        """points (..., 3) in the unit-box frame -> (..., 3) float64 in the original frame."""
        return np.asarray(points, dtype=np.float64) / self.scale + self.center

    def to_dict(self) -> dict:
        """JSON-ready: {"center": [x, y, z], "scale": s}."""
        return {"center": [float(c) for c in self.center], "scale": float(self.scale)}

    @classmethod
    def from_dict(cls, d: dict) -> "Normalization":
        try:
            center = np.asarray(d["center"], dtype=np.float64)
            scale = float(d["scale"])
        except (KeyError, TypeError, ValueError) as exc:
            raise PdtError(f"bad normalization record {d!r}: {exc}") from None
        if center.shape != (3,) or not np.isfinite(center).all() or not (np.isfinite(scale) and scale > 0):
            raise PdtError(f"bad normalization record {d!r}: need a finite 3-vector center and a positive scale")
        return cls(center, scale)

    def __eq__(self, other) -> bool:
        return isinstance(other, Normalization) and np.array_equal(self.center, other.center) and self.scale == other.scale

    def __hash__(self) -> int:
        return hash((tuple(self.center.tolist()), self.scale))


def fit_unit_box(points: np.ndarray) -> Normalization:
    """The Normalization taking `points` (N, 3) into the unit box [-0.5, 0.5]^3, largest side 1.

    Raises PdtError when there are no points, non-finite points, or all extents are zero
    (relative to the coordinates' magnitude), since no scale is then defined.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise PdtError(f"cannot normalise: expected a non-empty (N, 3) point array, got shape {points.shape}")
    if not np.isfinite(points).all():
        raise PdtError("cannot normalise: points contain NaN or infinite coordinates")
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = float((hi - lo).max())
    if not extent > 1e-12 * float(np.abs(points).max()) or extent == 0.0:
        raise PdtError(f"cannot normalise: the shape is degenerate (all {len(points)} points at one position)")
    return Normalization((lo + hi) / 2.0, 1.0 / extent)
