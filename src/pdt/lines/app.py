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
from pdt.pipeline import sample

LINE_FORMATS = (".obj", ".ply", ".json")
DEDUPE = 0.002  # unit-box frame: points closer than this are merged before polyline extraction


@dataclass
class LinesResult:
    points: np.ndarray  # (M, 3) predicted line points after deduplication, input coordinates
    polylines: list[Polyline]  # ordered polylines, input coordinates
    raw_points: np.ndarray  # (N, 3) the transformed points before deduplication
    notes: list[str] = field(default_factory=list)
    # (K, 3) the network's line points alone (filtered, deduplicated), before the mesh's boundaries
    # replaced those near them; equal to `points` when no boundary was taken from the mesh
    network_points: np.ndarray | None = None
    boundary_polylines: int = 0  # how many of `polylines` (the last ones) are the mesh's own boundaries


def density_filter(points: np.ndarray, radius: float, neighbours: int) -> np.ndarray:
    """The points (unit-box frame) with at least `neighbours` others within `radius`: a point that
    reached a line has the other points of that line around it, one left stranded between lines has
    few (not in the paper; neighbours = 0 keeps every point)."""
    from scipy.spatial import cKDTree

    if neighbours <= 0 or len(points) == 0:
        return points
    counts = np.array([len(x) - 1 for x in cKDTree(points).query_ball_point(points, radius)])
    return points[counts >= neighbours]


def extract_lines(mesh: Mesh, *, model=None, points: np.ndarray | None = None, num_points: int | None = None,
                  steps: int | None = None, seed: int = 0, dedupe: float = DEDUPE, progress: bool = False,
                  neighbours: int | None = None, radius: float | None = None, boundary: bool | None = None,
                  **polyline_options) -> LinesResult:
    """Feature lines of `mesh` from a lines model, or from given line `points` (M, 3).
    PDT's points go through `density_filter(radius, neighbours)` first (default: the checkpoint's
    sample.line_radius and sample.line_neighbours); given points are used as they are.
    boundary (default: the checkpoint's sample.line_boundary): take the mesh's open boundaries and
    non-manifold edges from the mesh itself (`pdt.lines.boundary`): they become exact polylines,
    sampled at the network's own spacing, and the network's points near them give way; the network
    places the rest (the seams). Not applied to given points."""
    from pdt.geometry.normalize import fit_unit_box
    from pdt.lines.boundary import boundary_chains, merge_boundary
    from pdt.lines.polylines import line_spacing

    notes: list[str] = []
    if points is None:
        if model is None:
            raise PdtError("feature lines need a checkpoint (--checkpoint) or line points (--points-file)")
        res = sample(model, mesh, num_points=num_points, steps=steps, sga="surface", seed=seed, progress=progress)
        points, notes = res.points, list(res.notes)
        sc = model.config.sample
        k = sc.line_neighbours if neighbours is None else int(neighbours)
        r = sc.line_radius if radius is None else float(radius)
        boundary = sc.line_boundary if boundary is None else bool(boundary)
    else:
        k, r, boundary = 0, 0.0, False
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not np.all(np.isfinite(points)):
        raise PdtError("line points must be finite")
    norm = fit_unit_box(mesh.vertices)
    raw = points
    unit = density_filter(norm.apply(points), r, k)
    if len(unit) < 2:
        raise PdtError(f"only {len(unit)} line points: nothing to connect")
    unit = dedupe_points(unit, dedupe)
    network = unit
    given_chains = boundary_chains(mesh.vertices, mesh.faces) if boundary else []
    chains = [norm.apply(c) for c in given_chains]
    if chains:
        spacing = float(np.clip(line_spacing(unit), max(dedupe, 1e-3), 0.02))
        seams, samples = merge_boundary(unit, chains, spacing)
        unit = np.concatenate([seams, samples])
        lines = extract_polylines(seams, **polyline_options) if len(seams) >= 2 else []
    else:
        lines = extract_polylines(unit, **polyline_options)
    out = [Polyline(norm.undo(pl.points), pl.closed) for pl in lines]
    if not out and not chains:
        notes.append("no polyline was long enough to keep (are the points on lines? is the checkpoint trained?)")
    for c in given_chains:  # the mesh's own boundaries, exact: a closed loop repeats its first point
        closed = len(c) > 2 and np.array_equal(c[0], c[-1])
        out.append(Polyline(c[:-1] if closed else c, closed))
    return LinesResult(norm.undo(unit), out, raw, notes, norm.undo(network), len(chains))
