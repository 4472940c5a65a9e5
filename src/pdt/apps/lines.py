"""Garment feature lines (paper 5.3): garment mesh -> PDT points on seams and boundaries -> polylines.

PDT with surface SGA moves every reference point onto a line; lines need no clustering (the method
notes), only a light deduplication of points that landed on top of each other; then
`extract_polylines` builds the neighbourhood graph, its spanning forest, prunes spurs and orders
the points into polylines (closing loops such as hems and cuffs). Input coordinates throughout.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.io import Mesh
from pdt.lines.polylines import Polyline, dedupe_points, extract_polylines

LINE_FORMATS = (".obj", ".ply", ".json")
DEDUPE = 0.002  # unit-box frame: points closer than this are merged before polyline extraction


@dataclass
class LinesResult:
    points: np.ndarray  # (M, 3) predicted line points after deduplication, input coordinates
    polylines: list[Polyline]  # ordered polylines, input coordinates
    raw_points: np.ndarray  # (N, 3) the transformed points before deduplication
    notes: list[str] = field(default_factory=list)


def extract_lines(mesh: Mesh, *, model=None, points: np.ndarray | None = None, num_points: int | None = None,
                  steps: int | None = None, seed: int = 0, dedupe: float = DEDUPE, progress: bool = False,
                  **polyline_options) -> LinesResult:
    """Feature lines of `mesh` from a lines model, or from given line `points` (M, 3)."""
    from pdt.geometry.normalize import fit_unit_box

    notes: list[str] = []
    if points is None:
        if model is None:
            raise PdtError("feature lines need a checkpoint (--checkpoint) or line points (--points-file)")
        from pdt.api import sample

        res = sample(model, mesh, num_points=num_points, steps=steps, sga="surface", seed=seed, progress=progress)
        points, notes = res.points, list(res.notes)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not np.all(np.isfinite(points)):
        raise PdtError("line points must be finite")
    if len(points) < 2:
        raise PdtError(f"only {len(points)} line points: nothing to connect")
    norm = fit_unit_box(mesh.vertices)
    unit = dedupe_points(norm.apply(points), dedupe)
    lines = extract_polylines(unit, **polyline_options)
    out = [Polyline(norm.undo(pl.points), pl.closed) for pl in lines]
    if not out:
        notes.append("no polyline was long enough to keep (are the points on lines? is the checkpoint trained?)")
    return LinesResult(norm.undo(unit), out, points, notes)
