"""The lines a mesh shows exactly: its open boundaries (garment openings) and non-manifold edges.

A garment's openings (hem, neck, cuffs, waist) are its boundary loops: edges used by one face.
Geometry finds them exactly, so `pdt lines` takes them from the mesh and lets the network place the
seams (`sample.line_boundary`, on by default; `pdt lines --no-boundary` for the network alone).
Non-manifold edges (three faces or more: panels stitched edge to edge) are taken too, as the
`sharp` baseline does. Vertices at the same position are welded first, so that the vertices a UV
or normal seam duplicates do not show up as boundaries.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from pdt.data.garments import chain_edges
from pdt.lines.baselines import feature_edges
from pdt.lines.polylines import resample_polyline

BOUNDARY_RADIUS = 0.005  # unit-box frame: network points this close to a boundary give way to it


def boundary_chains(vertices: np.ndarray, faces: np.ndarray) -> list[np.ndarray]:
    """The boundary and non-manifold edges of a mesh as chains of positions (k, 3), in the
    mesh's coordinates; a closed loop repeats its first point. Empty for a closed manifold mesh."""
    v, edges = feature_edges(vertices, faces, angle_deg=180.0, crest=False)
    return [v[c] for c in chain_edges(edges) if len(c) >= 2]


def resample_chain(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points along a chain (k, 3) no farther apart than `spacing` along it, both ends included (a
    closed chain, which repeats its first point, gives that point once)."""
    closed = len(points) > 2 and np.array_equal(points[0], points[-1])
    return resample_polyline(points[:-1] if closed else points, closed, spacing, at_most=True)


def merge_boundary(points: np.ndarray, chains: list[np.ndarray], spacing: float,
                   radius: float = BOUNDARY_RADIUS) -> tuple[np.ndarray, np.ndarray]:
    """Line points (unit-box frame) with the boundary chains (same frame) taken from the mesh.

    Returns (the points farther than `radius` from every boundary, the boundary sampled at
    `spacing`): the network's points near an opening are replaced by exact samples of it, at the
    density of the network's own lines."""
    if not chains:
        return points, np.zeros((0, 3))
    fine = np.concatenate([resample_chain(c, radius / 2) for c in chains])
    far = cKDTree(fine).query(points)[0] > radius if len(points) else np.zeros(0, dtype=bool)
    samples = np.concatenate([resample_chain(c, spacing) for c in chains])
    return points[far], samples
