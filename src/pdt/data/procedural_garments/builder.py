"""Mesh assembly for procedural garments: the Builder that collects vertices, triangles and index
lines (centimetres), panel pairs, tubes, rings and wrinkles, and the finished ProceduralGarment."""
from __future__ import annotations

from dataclasses import dataclass

import igl
import numpy as np

from pdt.geometry.normalize import fit_unit_box

MIN_FACE_AREA = 1e-8  # unit-box frame; a draw with a smaller face is redrawn


@dataclass
class ProceduralGarment:
    """A procedural garment in the unit-box frame.

    vertices (V, 3) float64; faces (F, 3) int64, consistently oriented; seams: interior
    feature lines, each a vertex-index path (closed ones repeat their first index at the end);
    openings: the boundary loops of the mesh, closed vertex-index paths (first index repeated);
    every edge of the mesh used by one face is on exactly one opening, and no line edge is
    listed twice. name: kind plus the variant drawn (e.g. "top-long-sleeves").
    """

    vertices: np.ndarray
    faces: np.ndarray
    seams: list[np.ndarray]
    openings: list[np.ndarray]
    name: str
    kind: str

    @property
    def lines(self) -> list[np.ndarray]:
        """Seams then openings, as vertex-index paths."""
        return list(self.seams) + list(self.openings)

    def line_edges(self) -> np.ndarray:
        """(L, 2) int64, the edges (i < j) of all lines."""
        pairs = [np.stack([p[:-1], p[1:]], axis=1) for p in self.lines if len(p) > 1]
        return np.unique(np.sort(np.concatenate(pairs), axis=1), axis=0)

    def polylines(self) -> list[np.ndarray]:
        """The lines as (k, 3) float64 point arrays (seams first, then openings)."""
        return [self.vertices[p] for p in self.lines]


# ---------------------------------------------------------------------------------------------
# mesh assembly


class Builder:
    """Vertices, triangles and index lines of a garment under construction (centimetres)."""

    def __init__(self, edge: float):
        self.edge = edge  # target edge length
        self.chunks: list[np.ndarray] = []
        self.count = 0
        self.faces: list[np.ndarray] = []
        self.seams: list[np.ndarray] = []
        self.openings: list[np.ndarray] = []

    def add(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        self.chunks.append(points)
        idx = np.arange(self.count, self.count + len(points), dtype=np.int64)
        self.count += len(points)
        return idx

    def positions(self, idx: np.ndarray) -> np.ndarray:
        return np.concatenate(self.chunks)[np.asarray(idx)]

    def grid(self, idx: np.ndarray, periodic: bool = False) -> None:
        """Triangulate the quads of an index grid (rows x columns), alternating diagonals."""
        if periodic:
            idx = np.hstack([idx, idx[:, :1]])
        a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
        ii, jj = np.meshgrid(np.arange(a.shape[0]), np.arange(a.shape[1]), indexing="ij")
        alt = ((ii + jj) % 2 == 1)[..., None]
        t1 = np.where(alt, np.stack([a, b, d], -1), np.stack([a, b, c], -1))
        t2 = np.where(alt, np.stack([b, c, d], -1), np.stack([a, c, d], -1))
        self.faces.append(np.concatenate([t1.reshape(-1, 3), t2.reshape(-1, 3)]))

    def seam(self, path, closed: bool = False) -> None:
        path = np.asarray(path, dtype=np.int64)
        self.seams.append(np.append(path, path[0]) if closed else path)

    def opening(self, loop) -> None:
        loop = np.asarray(loop, dtype=np.int64)
        self.openings.append(np.append(loop, loop[0]))

    def finish(self, rng: np.random.Generator, kind: str, variant: str) -> ProceduralGarment | None:
        vertices = np.concatenate(self.chunks)
        faces = np.concatenate(self.faces).astype(np.int64)
        faces, _ = igl.bfs_orient(faces)
        faces = np.asarray(faces, dtype=np.int64)
        vertices = vertices + wrinkles(rng, vertices, faces)
        norm = fit_unit_box(vertices)
        vertices = norm.apply(vertices)
        v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
        if 0.5 * np.linalg.norm(np.cross(v1 - v0, v2 - v0), axis=1).min() < MIN_FACE_AREA:
            return None
        name = kind if not variant else f"{kind}-{variant}"
        return ProceduralGarment(vertices, faces, self.seams, self.openings, name, kind)


def wrinkles(rng: np.random.Generator, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) smooth displacement along the area-weighted vertex normals: a sum of 4-7 random
    plane waves with wavelengths of 15-60 cm, about 0.2-1 cm in amplitude."""
    n = np.zeros_like(vertices)
    fn = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    m = int(rng.integers(4, 8))
    directions = rng.normal(size=(m, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    wavenumbers = 2 * np.pi / rng.uniform(15.0, 60.0, size=m)
    phases = rng.uniform(0, 2 * np.pi, size=m)
    weights = rng.normal(size=m)
    field = np.sin(vertices @ (directions * wavenumbers[:, None]).T + phases) @ weights
    field *= rng.uniform(0.2, 1.0) / max(float(np.abs(field).max()), 1e-12)
    return field[:, None] * n


def smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def even(x: float, lo: int) -> int:
    return max(lo, 2 * int(round(x / 2)))


def ring(F: np.ndarray, B: np.ndarray, row: int) -> np.ndarray:
    """The closed ring of a panel pair at a row where both sides are stitched: front left to
    right, then back right to left (first index not repeated)."""
    return np.concatenate([F[row, :], B[row, -2:0:-1]])


def panel_pair(b: Builder, front: np.ndarray, back: np.ndarray, side_rows: int, neck_cols: int | None):
    """A front and a back panel (rows x columns grids of points, column 0 on the wearer's right
    side at x < 0, row 0 at the bottom) stitched at both side columns for the lowest `side_rows`
    rows and, with `neck_cols`, along the top row's first and last `neck_cols` + 1 columns (the
    shoulders; the top row's middle stays open: the neck). Returns their index grids."""
    rows, cols = front.shape[:2]
    F = b.add(front.reshape(-1, 3)).reshape(rows, cols)
    shared = np.zeros((rows, cols), dtype=bool)
    shared[:side_rows, 0] = shared[:side_rows, -1] = True
    if neck_cols is not None:
        shared[-1, : neck_cols + 1] = shared[-1, cols - 1 - neck_cols :] = True
    B = np.empty_like(F)
    B[shared] = F[shared]
    B[~shared] = b.add(back[~shared])
    b.grid(F)
    b.grid(B)
    return F, B


def panel_positions(W, D, A, y, ncols: int, neck=None):
    """Front and back point grids (rows x ncols) around an elliptic body section: half-width
    W, half-depth D and armhole half-opening A per row, y (rows x ncols) heights. neck = (first
    neck column jn, profile weight per row, front / back forward offsets)."""
    H = ncols - 1
    s = np.arange(ncols) / H
    c, sn = np.cos(np.pi * s), np.sin(np.pi * s)
    x = -W[:, None] * c[None, :]
    zf = A[:, None] + D[:, None] * sn[None, :]
    zb = -zf.copy()
    if neck is not None:
        jn, row_w, nf, nb = neck
        prof = neck_profile(ncols, jn)
        zf = zf + nf * prof[None, :] * row_w[:, None]
        zb = zb - nb * prof[None, :] * row_w[:, None]
    front = np.stack([x, y[0], zf], axis=-1)
    back = np.stack([x, y[1], zb], axis=-1)
    return front, back


def neck_profile(ncols: int, jn: int) -> np.ndarray:
    """0 on the shoulder columns (j <= jn or j >= H - jn), rising to 1 at the centre."""
    H = ncols - 1
    j = np.arange(ncols)
    inside = (j > jn) & (j < H - jn)
    prof = np.zeros(ncols)
    prof[inside] = np.sin(np.pi * (j[inside] - jn) / (H - 2 * jn)) ** 0.6
    return prof


def extend_tube(
    b: Builder, loop: np.ndarray, direction, length: float, end_ratio: float, up_hint, side_gap: float | None = None
) -> np.ndarray:
    """Grow a tube out of a closed vertex loop: rows of points that blend, over the first rows,
    from the translated loop into circles perpendicular to `direction`, the radius going from
    the loop's mean radius to `end_ratio` times it (with `side_gap`, at most the distance of
    the circle's centre from the plane x = 0 minus the gap, so two legs do not overlap).
    Returns the index grid (rows x len(loop)), row 0 being `loop`."""
    p0 = b.positions(loop)
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    u = np.asarray(up_hint, float)
    u = u - (u @ d) * d
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    c0 = p0.mean(axis=0)
    rel = p0 - c0
    theta = np.unwrap(np.arctan2(rel @ v, rel @ u))
    r0 = float(np.linalg.norm(rel - np.outer(rel @ d, d), axis=1).mean())
    n = max(2, int(round(length / b.edge)))
    blend = max(1.0, min(n / 2, 4.0))
    rows = [loop]
    for k in range(1, n + 1):
        s = k / n
        centre = c0 + d * length * s
        radius = r0 * (1 + (end_ratio - 1) * s)
        if side_gap is not None:
            radius = max(0.25 * r0, min(radius, abs(centre[0]) - side_gap))
        circle = centre + radius * (np.outer(np.cos(theta), u) + np.outer(np.sin(theta), v))
        w = float(smoothstep(k / blend))
        rows.append(b.add((1 - w) * (p0 + d * length * s) + w * circle))
    grid = np.stack(rows)
    b.grid(grid, periodic=True)
    return grid
