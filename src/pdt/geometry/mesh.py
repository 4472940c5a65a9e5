"""The `Mesh` that pdt's readers return, and the largest coordinate they accept."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_COORDINATE = 1e12  # |x| beyond this: squared distances overflow float32 work and extents lose precision


@dataclass
class Mesh:
    """A triangle mesh or, when `faces` is None, a point cloud.

    vertices: (V, 3) float64, finite.
    faces: (F, 3) int64 indices into `vertices`, or None for a point cloud.
    """

    vertices: np.ndarray
    faces: np.ndarray | None = None

    @property
    def is_point_cloud(self) -> bool:
        return self.faces is None
