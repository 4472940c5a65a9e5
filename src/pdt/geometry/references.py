"""Where the reference points sit: one helper for training (`pdt.data.dataset`) and sampling
(`pdt.pipeline.sample`), so that both place them alike (`data.reference`).

- surface: the surface samples themselves (the paper);
- medial: each moved to the middle of the body along its normal (`pdt.geometry.medial`; joints);
- snapped: each moved onto the nearest sharp feature of the surface within the remeshing pipeline's
  feature-snapping radius (`pdt.remesh.features.snap_to_features`, the same radius that `pdt remesh`
  uses on the transformed points): a point near a corner starts on the corner, so for remeshing
  F(ref) is zero where the corner is an artist vertex and the network learns the residual.
  Not in the paper.
The normals stay the surface's in every case.
"""
from __future__ import annotations

import numpy as np

from pdt.errors import PdtError

REFERENCES = ("surface", "medial", "snapped")


def place_references(kind: str, vertices: np.ndarray, faces: np.ndarray, samples: np.ndarray,
                     normals: np.ndarray) -> np.ndarray:
    """(N, 3) reference points for the surface `samples` (N, 3) with face `normals`, on the mesh
    (`vertices`, `faces`, the unit-box frame), as `kind` (one of REFERENCES) places them."""
    if kind == "surface":
        return samples
    if kind == "medial":
        from pdt.geometry.medial import medial_points

        return medial_points(vertices, faces, samples, normals)[0]
    if kind == "snapped":
        from pdt.remesh.features import FEATURE_SNAP, snap_to_features

        return snap_to_features(samples, vertices, faces, FEATURE_SNAP)
    raise PdtError(f"unknown reference placement {kind!r}; use one of {', '.join(REFERENCES)}")
