"""Procedural garments with exact feature lines (seams and openings), for pretraining.

Every garment is built from structured quad grids (split into triangles) whose vertices are
shared where panels are stitched, so the mesh is one connected, edge-manifold, open surface and
every feature line is known by construction as a path of mesh vertices:

  "skirt"     a front and a back panel around the hips, side seams, 0-3 extra gores per panel
              (vertical seams), optional centre front / back seams, a waistband seam and
              optionally a hip yoke seam (horizontal rings); openings: waist and hem;
  "top"       a shirt / T-shirt / tank top: front and back torso panels with side seams up to
              the armpits, shoulder seams either side of the neck opening, optional centre
              front (placket), centre back, princess seams, hem band and back yoke; sleeves
              (none, short, 3/4 or long) are tubes grown out of the armhole loop, which then is
              an (interior) armhole seam; each sleeve has an underarm seam, optionally a second
              seam and a cuff band; openings: hem, neck, cuffs (or the armholes when sleeveless);
  "dress"     the same torso carried down to the knees or below with a flared skirt part and a
              waist seam; sleeves as for tops, more often sleeveless;
  "trousers"  trousers or shorts: a front and a back panel from the waist to the crotch, the
              crotch seam (centre front, through the crotch, up the centre back), side seams
              continuing down the outer legs, inseams down the inner legs, a waistband seam,
              optionally a back yoke and turn-ups; the two legs are tubes grown from the two
              halves of the crotch ring, closed by a shared bridge of vertices through the
              crotch; openings: waist and the two leg hems;
  "sleeve"    a single sleeve tube: underarm seam, optional second seam and cuff band;
              openings: armhole and cuff.

Proportions are random (centimetres, y up, like GarmentCode), the surface gets a smooth
low-frequency "wrinkle" displacement along the vertex normals (0.2-1 cm), and the result is
brought into the unit-box frame. Correct line labels matter more than realism here: the
shapes are plausible silhouettes, not draped cloth.
"""

from __future__ import annotations

from dataclasses import dataclass

import igl
import numpy as np

from pdt.data.garments import sample_segments
from pdt.data.shape import Shape
from pdt.errors import PdtError
from pdt.geometry.normalize import fit_unit_box

KINDS = ("skirt", "top", "dress", "trousers", "sleeve")
KIND_WEIGHTS = (0.2, 0.25, 0.2, 0.25, 0.1)  # used when kind is None
N_LINE_SAMPLES = 2048
TARGET_FACES = (2500, 5000)  # faces drawn uniformly in this range (approximately met)
MIN_FACE_AREA = 1e-8  # unit-box frame; a draw with a smaller face is redrawn
MAX_TRIES = 10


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


def random_garment(
    rng: np.random.Generator, kind: str | None = None, n_line_samples: int = N_LINE_SAMPLES
) -> tuple[Shape, list[np.ndarray]]:
    """One random garment of `kind` (one of KINDS, None for a weighted random kind).

    Returns the Shape (unit-box frame; targets = `n_line_samples` points uniform by length on
    the seams and openings) and the feature lines as (k, 3) polylines in the same frame
    (seams first, then openings; closed lines repeat their first point)."""
    g = random_garment_mesh(rng, kind)
    edges = g.line_edges()
    targets = sample_segments(g.vertices[edges[:, 0]], g.vertices[edges[:, 1]], n_line_samples, rng)
    return Shape(g.vertices, g.faces, targets, g.name), g.polylines()


def random_garment_mesh(rng: np.random.Generator, kind: str | None = None) -> ProceduralGarment:
    """The mesh and index lines of one random garment (see `random_garment`)."""
    if kind is None:
        kind = str(rng.choice(KINDS, p=KIND_WEIGHTS))
    if kind not in KINDS:
        raise PdtError(f"unknown garment kind {kind!r}; choose one of {', '.join(KINDS)}")
    build = {"skirt": _skirt, "top": _top, "dress": _dress, "trousers": _trousers, "sleeve": _sleeve}[kind]
    for _ in range(MAX_TRIES):
        # draw the garment once at a nominal resolution, then again (same draws) with the edge
        # length that gives about the target face count
        seed = int(rng.integers(2**63))
        target = float(rng.uniform(*TARGET_FACES))
        b = _Builder(edge=2.5)
        build(b, np.random.default_rng(seed))
        faces = sum(len(f) for f in b.faces)
        b = _Builder(edge=float(np.clip(2.5 * np.sqrt(faces / target), 0.4, 6.0)))
        sub = np.random.default_rng(seed)
        variant = build(b, sub)
        g = b.finish(sub, kind, variant)
        if g is not None:
            return g
    raise PdtError(f"could not build a valid {kind!r} garment in {MAX_TRIES} tries")  # pragma: no cover


def garment_shapes_procedural(n: int, seed: int, kinds=None, n_line_samples: int = N_LINE_SAMPLES) -> list[Shape]:
    """`n` random garments, the same list for the same seed; kinds drawn uniformly from `kinds`
    (None = all KINDS with KIND_WEIGHTS); names f"{index:05d}_{name}"."""
    rng = np.random.default_rng(seed)
    kinds = None if kinds is None else [str(k) for k in kinds]
    if kinds is not None and not kinds:
        raise PdtError("garment_shapes_procedural: `kinds` is empty; give at least one of " + ", ".join(KINDS))
    for k in kinds or ():
        if k not in KINDS:
            raise PdtError(f"unknown garment kind {k!r}; choose one of {', '.join(KINDS)}")
    shapes = []
    for i in range(n):
        kind = None if kinds is None else kinds[int(rng.integers(len(kinds)))]
        s, _ = random_garment(rng, kind, n_line_samples)
        s.name = f"{i:05d}_{s.name}"
        shapes.append(s)
    return shapes


# ---------------------------------------------------------------------------------------------
# mesh assembly


class _Builder:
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
        vertices = vertices + _wrinkles(rng, vertices, faces)
        norm = fit_unit_box(vertices)
        vertices = norm.apply(vertices)
        v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
        if 0.5 * np.linalg.norm(np.cross(v1 - v0, v2 - v0), axis=1).min() < MIN_FACE_AREA:
            return None
        name = kind if not variant else f"{kind}-{variant}"
        return ProceduralGarment(vertices, faces, self.seams, self.openings, name, kind)


def _wrinkles(rng: np.random.Generator, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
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


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _even(x: float, lo: int) -> int:
    return max(lo, 2 * int(round(x / 2)))


def _ring(F: np.ndarray, B: np.ndarray, row: int) -> np.ndarray:
    """The closed ring of a panel pair at a row where both sides are stitched: front left to
    right, then back right to left (first index not repeated)."""
    return np.concatenate([F[row, :], B[row, -2:0:-1]])


def _panel_pair(b: _Builder, front: np.ndarray, back: np.ndarray, side_rows: int, neck_cols: int | None):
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


def _panel_positions(W, D, A, y, ncols: int, neck=None):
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
        prof = _neck_profile(ncols, jn)
        zf = zf + nf * prof[None, :] * row_w[:, None]
        zb = zb - nb * prof[None, :] * row_w[:, None]
    front = np.stack([x, y[0], zf], axis=-1)
    back = np.stack([x, y[1], zb], axis=-1)
    return front, back


def _neck_profile(ncols: int, jn: int) -> np.ndarray:
    """0 on the shoulder columns (j <= jn or j >= H - jn), rising to 1 at the centre."""
    H = ncols - 1
    j = np.arange(ncols)
    inside = (j > jn) & (j < H - jn)
    prof = np.zeros(ncols)
    prof[inside] = np.sin(np.pi * (j[inside] - jn) / (H - 2 * jn)) ** 0.6
    return prof


def _extend_tube(
    b: _Builder, loop: np.ndarray, direction, length: float, end_ratio: float, up_hint, side_gap: float | None = None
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
        w = float(_smoothstep(k / blend))
        rows.append(b.add((1 - w) * (p0 + d * length * s) + w * circle))
    grid = np.stack(rows)
    b.grid(grid, periodic=True)
    return grid


# ---------------------------------------------------------------------------------------------
# kinds


def _skirt(b: _Builder, rng: np.random.Generator) -> str:
    y_w = rng.uniform(95, 112)
    length = rng.uniform(30, 90)
    y_hem = y_w - length
    w_waist = rng.uniform(13, 18)
    w_hip = w_waist + rng.uniform(3, 7)
    style = str(rng.choice(["pencil", "a-line", "flared"], p=[0.3, 0.4, 0.3]))
    flare = {"pencil": rng.uniform(-3, 0.5), "a-line": rng.uniform(2, 10), "flared": rng.uniform(10, 30)}[style]
    ctrl_y = [y_hem, max(y_hem + 1, y_w - 20), y_w]
    ctrl_w = [w_hip + flare * length / 60, w_hip, w_waist]
    R = max(4, int(round(length / b.edge)))
    t = np.arange(R + 1) / R
    ys = y_hem + (y_w - y_hem) * t
    W = np.interp(ys, ctrl_y, ctrl_w)
    D = W * rng.uniform(0.6, 0.8)
    half = np.pi * np.sqrt((W.max() ** 2 + D.max() ** 2) / 2)
    ncols = _even(half / b.edge, 8) + 1
    y = np.repeat(ys[:, None], ncols, axis=1)
    front, back = _panel_positions(W, D, np.zeros(R + 1), (y, y), ncols)
    F, B = _panel_pair(b, front, back, R + 1, None)
    H = ncols - 1
    b.seam(F[:, 0])
    b.seam(F[:, H])
    for P in (F, B):
        for j in _gore_columns(rng, H):
            b.seam(P[:, j])
    wb = int(rng.integers(1, 3))
    if R - wb > 1:
        b.seam(_ring(F, B, R - wb), closed=True)
    i_hip = int(round(R * (y_w - 18 - y_hem) / length))
    if rng.random() < 0.35 and 1 <= i_hip < R - wb - 1:
        b.seam(_ring(F, B, i_hip), closed=True)
    b.opening(_ring(F, B, R))
    b.opening(_ring(F, B, 0))
    return style


def _gore_columns(rng: np.random.Generator, H: int) -> list[int]:
    """0-3 interior columns of a panel carrying vertical seams (a centre seam, or symmetric
    pairs)."""
    choice = int(rng.choice(4, p=[0.35, 0.25, 0.25, 0.15]))
    cols = set()
    if choice in (1, 3):
        cols.add(H // 2)
    if choice in (2, 3):
        j = int(round(H * rng.uniform(0.18, 0.35)))
        cols.update({j, H - j})
    return sorted(c for c in cols if 0 < c < H)


def _torso(b: _Builder, rng: np.random.Generator, length: float, hem_flare: float, sleeve: str, waist_seam: bool):
    """Front and back torso panels from the hem to the shoulders with a neck opening and two
    armholes, plus sleeves (sleeve in "none", "short", "three-quarter", "long")."""
    e = b.edge
    y_sh = rng.uniform(138, 150)
    arm_h = rng.uniform(17, 24)
    y_arm = y_sh - arm_h
    y_hem = y_sh - length
    w_chest = rng.uniform(15, 21)
    w_sh = w_chest + rng.uniform(-1, 3)
    y_waist = y_sh - rng.uniform(38, 45)
    w_waist = w_chest - rng.uniform(0, 4)
    y_hip = y_sh - 60
    w_hip = w_chest + rng.uniform(-1, 3)
    ctrl = sorted({y_hem: w_hip + hem_flare, y_hip: w_hip, y_waist: w_waist, y_arm: w_chest, y_sh: w_sh}.items())
    ctrl = [(yy, ww) for yy, ww in ctrl if yy >= y_hem - 1e-9]
    R = max(8, int(round(length / e)))
    i_arm = min(R - 3, max(2, int(round(R * (y_arm - y_hem) / length))))
    t = np.arange(R + 1) / R
    ys = y_hem + length * t
    W = np.interp(ys, [c[0] for c in ctrl], [c[1] for c in ctrl])
    u = np.clip((np.arange(R + 1) - i_arm) / (R - i_arm), 0.0, 1.0)
    depth = rng.uniform(0.55, 0.75)
    D = np.where(np.arange(R + 1) <= i_arm, W * depth, W[i_arm] * depth * np.sqrt(np.clip(1 - u**2, 0, 1)))
    A = rng.uniform(4.5, 7.5) * np.sin(np.pi * u)  # armhole half-opening, 0 up to the armpit
    half = np.pi * np.sqrt((w_chest**2 + (w_chest * depth) ** 2) / 2)
    ncols = _even(half / e, 10) + 1
    H = ncols - 1
    neck_w = rng.uniform(7, 11)
    jn = int(np.floor(H * np.arccos(min(0.95, neck_w / w_sh)) / np.pi))
    jn = int(np.clip(jn, 1, H // 2 - 2))
    prof = _neck_profile(ncols, jn)
    drop_f, drop_b = rng.uniform(4, 15), rng.uniform(0.5, 4)
    y_f = y_hem + (y_sh - drop_f * prof[None, :] - y_hem) * t[:, None]
    y_b = y_hem + (y_sh - drop_b * prof[None, :] - y_hem) * t[:, None]
    neck = (jn, u**2, rng.uniform(1, 5), rng.uniform(0.5, 3))
    front, back = _panel_positions(W, D, A, (y_f, y_b), ncols, neck)
    F, B = _panel_pair(b, front, back, i_arm + 1, jn)
    # seams: sides up to the armpits, shoulders either side of the neck
    b.seam(F[: i_arm + 1, 0])
    b.seam(F[: i_arm + 1, H])
    b.seam(F[R, : jn + 1])
    b.seam(F[R, H - jn :])
    if rng.random() < 0.4:
        b.seam(F[:, H // 2])  # centre front / placket, up to the neckline
    if rng.random() < 0.4:
        b.seam(B[:, H // 2])  # centre back
    if rng.random() < 0.3 and jn >= 2:
        j = int(rng.integers(1, jn + 1))
        for P in (F, B):
            b.seam(P[:, j])
            b.seam(P[:, H - j])
    if rng.random() < 0.35:
        b.seam(_ring(F, B, int(rng.integers(1, 3))), closed=True)  # hem band
    if waist_seam:
        i_w = int(round(R * (y_waist - y_hem) / length))
        b.seam(_ring(F, B, int(np.clip(i_w, 3, i_arm - 1))), closed=True)
    if rng.random() < 0.3 and R - i_arm >= 4:
        b.seam(B[int(rng.integers(i_arm + 1, R - 1)), :])  # back yoke, armhole to armhole
    b.opening(_ring(F, B, 0))
    b.opening(np.concatenate([F[R, jn : H - jn + 1], B[R, H - jn - 1 : jn : -1]]))
    armholes = []
    for col in (0, H):
        armholes.append(np.concatenate([F[i_arm:, col], B[R - 1 : i_arm : -1, col]]))
    if sleeve == "none":
        for loop in armholes:
            b.opening(loop)
        return
    length_s = {"short": rng.uniform(12, 25), "three-quarter": rng.uniform(35, 45), "long": rng.uniform(52, 62)}[sleeve]
    end = {"short": rng.uniform(0.8, 1.05), "three-quarter": rng.uniform(0.6, 0.9), "long": rng.uniform(0.45, 0.8)}[sleeve]
    alpha = np.deg2rad(rng.uniform(15, 50))
    two_piece = rng.random() < 0.3
    cuff = rng.random() < 0.4
    for loop, side in zip(armholes, (-1.0, 1.0)):
        grid = _extend_tube(b, loop, (side * np.cos(alpha), -np.sin(alpha), 0.0), length_s, end, (0.0, 0.0, 1.0))
        _sleeve_lines(b, rng, grid, loop_is_seam=True, two_piece=two_piece, cuff=cuff, tip=R - i_arm)


def _sleeve_lines(b, rng, grid, loop_is_seam: bool, two_piece: bool, cuff: bool, tip: int) -> None:
    n = len(grid) - 1
    if loop_is_seam:
        b.seam(grid[0], closed=True)  # armhole seam
    else:
        b.opening(grid[0])
    b.seam(grid[:, 0])  # underarm seam
    if two_piece:
        b.seam(grid[:, tip])
    if cuff and n >= 4:
        b.seam(grid[n - int(rng.integers(1, 3))], closed=True)
    b.opening(grid[n])


def _top(b: _Builder, rng: np.random.Generator) -> str:
    sleeve = str(rng.choice(["none", "short", "three-quarter", "long"], p=[0.2, 0.35, 0.15, 0.3]))
    _torso(b, rng, rng.uniform(48, 75), rng.uniform(-1, 4), sleeve, waist_seam=False)
    return {"none": "sleeveless"}.get(sleeve, f"{sleeve}-sleeves")


def _dress(b: _Builder, rng: np.random.Generator) -> str:
    sleeve = str(rng.choice(["none", "short", "three-quarter", "long"], p=[0.45, 0.3, 0.1, 0.15]))
    _torso(b, rng, rng.uniform(85, 125), rng.uniform(0, 25), sleeve, waist_seam=rng.random() < 0.7)
    return {"none": "sleeveless"}.get(sleeve, f"{sleeve}-sleeves")


def _trousers(b: _Builder, rng: np.random.Generator) -> str:
    e = b.edge
    y_w = rng.uniform(95, 110)
    rise = rng.uniform(22, 32)
    y_c = y_w - rise
    w_hip = rng.uniform(17, 24)
    w_waist = w_hip - rng.uniform(0, 5)
    depth = rng.uniform(0.6, 0.8)
    R = max(4, int(round(rise / e)))
    t = np.arange(R + 1) / R
    W = np.where(t <= 0.5, w_hip, w_hip + (w_waist - w_hip) * (t - 0.5) / 0.5)
    D = W * depth
    half = np.pi * np.sqrt((w_hip**2 + (w_hip * depth) ** 2) / 2)
    ncols = _even(half / e, 8) + 1
    H = ncols - 1
    y = np.repeat((y_c + rise * t)[:, None], ncols, axis=1)
    front, back = _panel_positions(W, D, np.zeros(R + 1), (y, y), ncols)
    F, B = _panel_pair(b, front, back, R + 1, None)
    # the crotch bridge: k (odd) vertices from the back centre to the front centre
    d_c = D[0]
    k = max(1, int(round(2 * d_c / e)) - 1)
    k += 1 - k % 2
    s = np.arange(1, k + 1) / (k + 1)
    dip = rng.uniform(0, 4)
    bridge = b.add(np.stack([np.zeros(k), y_c - dip * np.sin(np.pi * s), -d_c + 2 * d_c * s], axis=1))
    mid = H // 2
    left = np.concatenate([F[0, mid::-1], B[0, 1 : mid + 1], bridge])
    right = np.concatenate([B[0, mid:], F[0, H - 1 : mid - 1 : -1], bridge[::-1]])
    style = str(rng.choice(["shorts", "long"], p=[0.3, 0.7]))
    if style == "shorts":
        length, end = rng.uniform(12, 30), rng.uniform(0.85, 1.1)
    else:
        length, end = y_c - rng.uniform(3, 12), float(rng.choice([rng.uniform(0.45, 0.75), rng.uniform(0.9, 1.3)], p=[0.8, 0.2]))
    beta = np.deg2rad(rng.uniform(0, 8))
    turn_up = rng.random() < 0.25
    b.seam(np.concatenate([F[R::-1, mid], bridge[::-1], B[:, mid]]))  # crotch seam, front to back
    for loop, side in ((left, -1.0), (right, 1.0)):
        grid = _extend_tube(b, loop, (side * np.sin(beta), -np.cos(beta), 0.0), length, end, (0.0, 0.0, 1.0), side_gap=1.0)
        n = len(grid) - 1
        outer = int(np.flatnonzero(loop == (F[0, 0] if side < 0 else F[0, H]))[0])
        inner = int(np.flatnonzero(loop == bridge[k // 2])[0])
        b.seam(np.concatenate([F[R:0:-1, 0 if side < 0 else H], grid[:, outer]]))  # side seam
        b.seam(grid[:, inner])  # inseam
        if turn_up and n >= 4:
            b.seam(grid[n - 1], closed=True)
        b.opening(grid[n])
    wb = int(rng.integers(1, 3))
    b.seam(_ring(F, B, R - wb), closed=True)  # waistband
    if rng.random() < 0.4 and R - wb >= 4:
        b.seam(B[int(rng.integers(2, R - wb - 1)), :])  # back yoke, side to side
    b.opening(_ring(F, B, R))
    return style


def _sleeve(b: _Builder, rng: np.random.Generator) -> str:
    e = b.edge
    r = rng.uniform(6, 10)
    L = _even(2 * np.pi * r / e, 8)
    phi = 2 * np.pi * np.arange(L) / L
    squash = rng.uniform(0.7, 1.0)
    loop = b.add(np.stack([np.zeros(L), -r * np.cos(phi), squash * r * np.sin(phi)], axis=1))  # armpit first
    style = str(rng.choice(["short", "three-quarter", "long"]))
    length = {"short": rng.uniform(12, 25), "three-quarter": rng.uniform(35, 45), "long": rng.uniform(52, 62)}[style]
    end = {"short": rng.uniform(0.8, 1.05), "three-quarter": rng.uniform(0.6, 0.9), "long": rng.uniform(0.45, 0.8)}[style]
    alpha = np.deg2rad(rng.uniform(0, 50))
    grid = _extend_tube(b, loop, (-np.cos(alpha), -np.sin(alpha), 0.0), length, end, (0.0, 0.0, 1.0))
    _sleeve_lines(b, rng, grid, loop_is_seam=False, two_piece=rng.random() < 0.3, cuff=rng.random() < 0.4, tip=L // 2)
    return style
