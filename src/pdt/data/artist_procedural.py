"""Procedural artist-like low-poly shapes whose unique vertices are the target keypoints.

Kinds (see `random_artist_shape`):
  "bevel_box"   a box with chamfered or few-segment rounded edges (all edges, or only the
                vertical ones), per-axis bevel sizes;
  "cylinder"    a 3-12 segment (optionally elliptic) cylinder with 1-3 height segments, each
                cap an n-gon (ear-clipped) or a fan around a centre vertex;
  "cone"        a 3-12 segment cone (apex possibly off-axis) or frustum, optional mid ring;
  "extrusion"   a random star-shaped simple polygon (3-12 corners, or a regular one)
                extruded, optionally tapered and shifted, optionally with a chamfered top;
  "lathe"       a random profile polyline (2-7 points, rising) revolved with 4-12 segments,
                each end a pole, a fan or an n-gon;
  "union", "difference"
                2-3 of the primitives above with random placements, rotations and
                anisotropic scales, combined with manifold3d booleans (first minus the rest).
Every shape is a closed, consistently outward-oriented triangle mesh, normalised to the unit
box (`fit_unit_box`), welded at WELD_TOLERANCE, without zero-area faces, with 8 to
`max_vertices` vertices; `targets` are the vertices. A draw failing these checks is redrawn
(MAX_TRIES times), then a plain chamfered box is returned.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from pdt.data.procedural import random_rotation
from pdt.data.shape import Shape
from pdt.geometry.weld import weld_positions
from pdt.errors import PdtError
from pdt.geometry.normalize import fit_unit_box

PRIMITIVES = ("bevel_box", "cylinder", "cone", "extrusion", "lathe")
KINDS = PRIMITIVES + ("union", "difference")
KIND_WEIGHTS = (0.14, 0.12, 0.12, 0.16, 0.14, 0.16, 0.16)  # used when kind is None
WELD_TOLERANCE = 1e-5  # unit-box frame, i.e. relative to the largest side
MIN_FACE_AREA = 1e-9  # unit-box frame; smaller faces count as degenerate
MIN_VERTEX_GAP = 1e-3  # unit-box frame; closer vertex pairs (boolean near-duplicates) are rejected
MIN_VERTICES = 8
SIMPLIFY_TOLERANCE = 2e-3  # boolean results: collapse features below this (parts are ~unit size)
MAX_TRIES = 20


def random_artist_shape(rng: np.random.Generator, kind: str | None = None, max_vertices: int = 2000) -> Shape:
    """One random shape of `kind` (one of KINDS, None for a weighted random kind) with at most
    `max_vertices` vertices. name = the kind actually produced ("bevel_box" after fallback)."""
    if kind is None:
        kind = str(rng.choice(KINDS, p=KIND_WEIGHTS))
    if kind not in KINDS:
        raise PdtError(f"unknown artist shape kind {kind!r}; choose one of {', '.join(KINDS)}")
    if max_vertices < MIN_VERTICES:
        raise PdtError(f"max_vertices must be at least {MIN_VERTICES}, got {max_vertices}")
    for _ in range(MAX_TRIES):
        if kind in ("union", "difference"):
            drawn = _boolean(rng, kind)
            mesh = None if drawn is None else drawn[:2]
        else:
            mesh = _place_single(rng, _primitive(rng, kind))
        result = None if mesh is None else _finish(*mesh, max_vertices)
        if result is not None:
            return Shape(result[0], result[1], result[0].copy(), kind)
    box = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * [0.5, 0.4, 0.3]
    vertices, faces = _finish(*_hull(box), max_vertices)
    return Shape(vertices, faces, vertices.copy(), "bevel_box")


def artist_shapes(n: int, seed: int, kinds=None, max_vertices: int = 2000) -> list[Shape]:
    """`n` random shapes, the same list for the same seed; kinds drawn from `kinds` (uniformly;
    None = all KINDS with KIND_WEIGHTS); names f"{index:05d}_{kind}"."""
    rng = np.random.default_rng(seed)
    kinds = None if kinds is None else [str(k) for k in kinds]
    if kinds is not None and not kinds:
        raise PdtError("artist_shapes: `kinds` is empty; give at least one of " + ", ".join(KINDS))
    shapes = []
    for i in range(n):
        kind = None if kinds is None else kinds[int(rng.integers(len(kinds)))]
        s = random_artist_shape(rng, kind, max_vertices)
        s.name = f"{i:05d}_{s.name}"
        shapes.append(s)
    return shapes


# ----------------------------------------------------------------------------- primitives


def _primitive(rng: np.random.Generator, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float64 and outward faces (F, 3) int64 of one primitive, roughly in
    [-1, 1]^3, z up, before placement."""
    if kind == "bevel_box":
        return _bevel_box(rng)
    if kind == "cylinder":
        k, ellipse = int(rng.integers(3, 13)), rng.uniform(0.5, 1.0) if rng.random() < 0.3 else 1.0
        ring = _regular(rng, k) * [1.0, ellipse, 0.0]
        z = np.linspace(-1, 1, int(rng.integers(2, 5)))
        return _stack([ring + [0, 0, zi] for zi in z], _cap(rng), _cap(rng))
    if kind == "cone":
        k = int(rng.integers(3, 13))
        ring = _regular(rng, k)
        if rng.random() < 0.5:  # pointed, optional mid ring
            apex = np.array([*rng.uniform(-0.4, 0.4, 2) * (rng.random() < 0.4), 1.0])
            rings = [ring - [0, 0, 1]]
            if rng.random() < 0.35:
                t = rng.uniform(0.3, 0.7)
                rings.append(ring * (1 - t) + [0, 0, -1] + t * (apex + [0, 0, 1]))
            return _stack(rings, _cap(rng), apex)
        top = rng.uniform(0.2, 0.8)
        rings = [ring - [0, 0, 1], ring * [top, top, 0] + [0, 0, 1]]
        return _stack(rings, _cap(rng), _cap(rng))
    if kind == "extrusion":
        poly = _star_polygon(rng)
        taper = rng.uniform(0.35, 1.0) if rng.random() < 0.5 else 1.0
        shift = rng.uniform(-0.3, 0.3, 2) if rng.random() < 0.25 else np.zeros(2)
        levels = [(0.0, 1.0)]
        if rng.random() < 0.3:
            levels.append((rng.uniform(0.3, 0.7), None))
        if rng.random() < 0.35:  # chamfered top: a ring just below the top, then an inset top
            d = rng.uniform(0.05, 0.2)
            levels += [(1.0 - d, None), (1.0, (1.0 - d) * rng.uniform(0.6, 0.9))]
        else:
            levels.append((1.0, None))
        rings = []
        for t, s in levels:
            s = (1 - t) + t * taper if s is None else s * taper
            rings.append(np.column_stack([poly * s + t * shift, np.full(len(poly), 2 * t - 1)]))
        return _stack(rings, _cap(rng), _cap(rng))
    if kind == "lathe":
        m, k = int(rng.integers(2, 8)), int(rng.integers(4, 13))
        z = np.cumsum(rng.uniform(0.3, 1.0, m))
        z = 2 * (z - z[0]) / max(z[-1] - z[0], 1e-9) - 1 if m > 1 else np.zeros(1)
        r = rng.uniform(0.25, 1.0, m)
        ring = _regular(rng, k)
        rings = [ring * [ri, ri, 0] + [0, 0, zi] for ri, zi in zip(r, z)]
        ends = []
        for sign, zi in ((-1, z[0]), (1, z[-1])):
            ends.append(np.array([0, 0, zi + sign * rng.uniform(0.15, 0.6)]) if rng.random() < 0.4 else _cap(rng))
        return _stack(rings, ends[0], ends[1])
    raise PdtError(f"unknown primitive kind {kind!r}")


def _bevel_box(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of the corners of an inner box offset by bevel direction sets: a chamfer
    (axis directions), a 2-segment round (octant of an octahedral sphere), or vertical-only
    bevels (a quarter arc of 1-3 segments in the xy plane)."""
    half = rng.uniform(0.4, 1.0, 3)
    style = rng.choice(["chamfer", "round", "vertical"], p=[0.45, 0.2, 0.35])
    if style == "vertical":
        s = int(rng.integers(1, 4))
        a = np.linspace(0, np.pi / 2, s + 1)
        dirs = np.column_stack([np.cos(a), np.sin(a), np.zeros(s + 1)])
        bevel = np.array([*rng.uniform(0.1, 0.45, 2) * half[:2].min(), 0.0])
    else:
        dirs = np.eye(3)
        if style == "round":
            dirs = np.concatenate([dirs, [[1, 1, 0], [1, 0, 1], [0, 1, 1], [1, 1, 1]]])
            dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        bevel = rng.uniform(0.1, 0.45, 3) * half.min()
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    points = (corners[:, None] * (half - bevel + dirs[None] * bevel)).reshape(-1, 3)
    return _hull(points)


def _regular(rng: np.random.Generator, k: int) -> np.ndarray:
    """A regular k-gon (k, 3) of radius 1 at z = 0, counter-clockwise, random phase."""
    a = rng.uniform(0, 2 * np.pi) + np.arange(k) * 2 * np.pi / k
    return np.column_stack([np.cos(a), np.sin(a), np.zeros(k)])


def _star_polygon(rng: np.random.Generator) -> np.ndarray:
    """A simple counter-clockwise polygon (k, 2), star-shaped around the origin: k in 3..12
    corners at increasing angles (every gap < pi) with random radii, alternating radii (a
    star) or a regular polygon."""
    k = int(rng.integers(3, 13))
    style = rng.choice(["random", "star", "regular"], p=[0.55, 0.25, 0.2])
    if style == "star":
        k = max(k + k % 2, 6)
    gaps = np.ones(k) if style == "regular" else rng.uniform(0.75, 1.25, k)
    a = rng.uniform(0, 2 * np.pi) + np.concatenate([[0], np.cumsum(gaps[:-1])]) * 2 * np.pi / gaps.sum()
    r = np.ones(k)
    if style == "random":
        r = rng.uniform(0.4, 1.0, k)
    elif style == "star":
        r[1::2] = rng.uniform(0.35, 0.75)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def _cap(rng: np.random.Generator) -> str:
    """A random cap style for `_stack`: "fan" (a centre vertex) or "ngon"."""
    return "fan" if rng.random() < 0.4 else "ngon"


def _stack(rings: list[np.ndarray], bottom, top) -> tuple[np.ndarray, np.ndarray]:
    """A closed tube through `rings` (each (k, 3), counter-clockwise seen from +z, stacked
    bottom to top), closed at each end by "fan" (centre vertex), "ngon" (ear-clipped ring)
    or a point (3,) (a pole). Returns vertices (V, 3) and outward faces (F, 3)."""
    k = len(rings[0])
    verts = list(rings)
    faces = []
    j = np.arange(k)
    for i in range(len(rings) - 1):
        a, b = i * k + j, (i + 1) * k + j
        a1, b1 = i * k + (j + 1) % k, (i + 1) * k + (j + 1) % k
        faces += [np.column_stack([a, a1, b1]), np.column_stack([a, b1, b])]
    n = len(rings) * k
    for end, ring, base, flip in ((bottom, rings[0], 0, True), (top, rings[-1], n - k, False)):
        if isinstance(end, str) and end == "ngon":
            tri = _ear_clip(ring[:, :2]) + base
        else:
            centre = ring.mean(axis=0) if isinstance(end, str) else np.asarray(end, float)
            verts.append(centre[None])
            c = sum(len(v) for v in verts) - 1
            tri = np.column_stack([np.full(k, c), base + j, base + (j + 1) % k])
        faces.append(tri[:, ::-1] if flip else tri)
    return np.concatenate(verts).astype(np.float64), np.concatenate(faces).astype(np.int64)


def _ear_clip(poly: np.ndarray) -> np.ndarray:
    """Triangles (k - 2, 3), counter-clockwise, of the simple counter-clockwise polygon
    `poly` (k, 2); each step clips the valid ear with the largest smallest angle."""
    idx = list(range(len(poly)))
    tris = []
    while len(idx) > 3:
        best, best_q = None, -1.0
        for m in range(len(idx)):
            p, q, r = idx[m - 1], idx[m], idx[(m + 1) % len(idx)]
            a, b, c = poly[p], poly[q], poly[r]
            if _cross(b - a, c - a) <= 1e-12:
                continue
            others = [poly[o] for o in idx if o not in (p, q, r)]
            if any(_cross(b - a, o - a) >= 0 and _cross(c - b, o - b) >= 0 and _cross(a - c, o - c) >= 0 for o in others):
                continue
            quality = min(_angle(a, b, c), _angle(b, c, a), _angle(c, a, b))
            if quality > best_q:
                best, best_q = m, quality
        if best is None:  # numerically stuck: fall back to a fan from the first vertex
            break
        tris.append([idx[best - 1], idx[best], idx[(best + 1) % len(idx)]])
        idx.pop(best)
    tris += [[idx[0], idx[i], idx[i + 1]] for i in range(1, len(idx) - 1)]
    return np.array(tris, dtype=np.int64)


def _cross(u: np.ndarray, v: np.ndarray) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def _angle(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """The angle at `a` of triangle abc (2-vectors)."""
    u, v = b - a, c - a
    return float(np.arccos(np.clip(u @ v / (np.linalg.norm(u) * np.linalg.norm(v) + 1e-300), -1, 1)))


def _hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of `points` (N, 3): its extreme vertices (V, 3) and outward faces (F, 3)."""
    hull = trimesh.convex.convex_hull(points)
    used = np.unique(hull.faces)
    remap = np.full(len(hull.vertices), -1)
    remap[used] = np.arange(len(used))
    return np.asarray(hull.vertices, dtype=np.float64)[used], remap[np.asarray(hull.faces)].astype(np.int64)


# ----------------------------------------------------------------------------- placement, booleans


def _axis_rotation(rng: np.random.Generator) -> np.ndarray:
    """A random axis-aligned rotation (3, 3): a signed permutation with determinant +1."""
    q = np.eye(3)[rng.permutation(3)] * rng.choice([-1.0, 1.0], 3)
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _place(rng: np.random.Generator, mesh, free_rotation: float) -> tuple[np.ndarray, np.ndarray]:
    """`mesh` (vertices (V, 3), faces (F, 3)) scaled anisotropically along its own axes, then
    rotated: freely with probability `free_rotation`, else axis-aligned."""
    vertices, faces = mesh
    rot = random_rotation(rng) if rng.random() < free_rotation else _axis_rotation(rng)
    return (vertices * rng.uniform(0.4, 1.0, 3)) @ rot.T, faces


def _place_single(rng: np.random.Generator, mesh):
    return _place(rng, mesh, free_rotation=0.3)


def _boolean(rng: np.random.Generator, op: str):
    """A union or difference of 2-3 placed primitives: (vertices (V, 3), faces (F, 3), parts)
    with parts the operands [(vertices, faces), ...] in the same frame, or None when the
    boolean failed, is not one body, or (for a difference) removed < 3 % or > 85 % of the
    first operand's volume (for a union: added < 3 % to the largest part)."""
    import manifold3d

    parts = []
    for i in range(int(rng.integers(2, 4))):
        v, f = _place(rng, _primitive(rng, str(rng.choice(PRIMITIVES))), free_rotation=0.5)
        v = fit_unit_box(v).apply(v) * (1.0 if i == 0 else rng.uniform(0.35, 0.9))
        if i:  # centre the new part on a random surface point of the first (or an earlier) part
            host_v, host_f = parts[0 if op == "difference" else int(rng.integers(len(parts)))]
            tri = host_v[host_f[int(rng.integers(len(host_f)))]]
            v = v + rng.dirichlet(np.ones(3)) @ tri
        parts.append((v, f))
    solids = [manifold3d.Manifold(manifold3d.Mesh64(vert_properties=np.ascontiguousarray(v, np.float64),
                                                    tri_verts=np.ascontiguousarray(f, np.uint64))) for v, f in parts]
    if any(s.status() != manifold3d.Error.NoError or s.is_empty() for s in solids):
        return None
    result = solids[0]
    for s in solids[1:]:
        result = result + s if op == "union" else result - s
    if result.is_empty() or len(result.decompose()) != 1:
        return None
    vol, first = result.volume(), solids[0].volume()
    if op == "difference" and not 0.15 * first < vol < 0.97 * first:
        return None
    if op == "union" and not vol > 1.03 * max(s.volume() for s in solids):
        return None
    out = result.simplify(SIMPLIFY_TOLERANCE).to_mesh64()
    return np.asarray(out.vert_properties, np.float64)[:, :3], np.asarray(out.tri_verts, np.int64), parts


# ----------------------------------------------------------------------------- validation


def _finish(vertices: np.ndarray, faces: np.ndarray, max_vertices: int):
    """Normalise (V, 3) / (F, 3) to the unit box, weld, drop collapsed faces and unused
    vertices; return (vertices (V', 3) float64, faces (F', 3) int64), or None when the result
    is not a watertight, consistently wound, positive-volume mesh with faces of area >=
    MIN_FACE_AREA, vertices at least MIN_VERTEX_GAP apart, MIN_VERTICES..max_vertices of them."""
    if len(vertices) < MIN_VERTICES or len(faces) < 4:
        return None
    vertices = fit_unit_box(vertices).apply(vertices)
    vertices, faces = weld_positions(vertices, faces, WELD_TOLERANCE)
    if not MIN_VERTICES <= len(vertices) <= max_vertices:
        return None
    vertices = fit_unit_box(vertices).apply(vertices)  # welding may move the box slightly
    if len(cKDTree(vertices).query_pairs(MIN_VERTEX_GAP)):
        return None
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if area.min() < MIN_FACE_AREA:
        return None
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if not (mesh.is_watertight and mesh.is_winding_consistent):
        return None
    if mesh.volume < 0:
        faces = faces[:, ::-1].copy()
    elif not mesh.volume > 0:
        return None
    return vertices, np.ascontiguousarray(faces, np.int64)


