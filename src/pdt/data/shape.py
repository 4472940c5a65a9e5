"""A training shape: a triangle mesh plus the structure points the model learns to produce."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Shape:
    """vertices: (V, 3) float64, unit-box frame; faces: (F, 3) int64 into `vertices`;
    targets: (K, 3) float64, the structure points (for keypoints: the unique vertices);
    name: identifier for logs and caches."""

    vertices: np.ndarray
    faces: np.ndarray
    targets: np.ndarray
    name: str

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.faces = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        self.targets = np.asarray(self.targets, dtype=np.float64).reshape(-1, 3)
