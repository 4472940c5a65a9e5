"""Random low-poly polyhedra whose unique vertices are the target keypoints.

Kinds:
  "box"      an anisotropic box (8 vertices);
  "prism"    a regular n-gon prism, n in 3..8 (2n vertices);
  "pyramid"  an n-gon pyramid, n in 3..8, apex above a random point of the base (n + 1);
  "hull"     the convex hull of 5-12 random points (its extreme points, 4-12 vertices);
  "union"    2-3 of the above, each overlapping an earlier one (they share an interior
             point). The union is the simplest acceptable one: the parts' triangles are
             concatenated (no boolean, so the surfaces interpenetrate and the hidden parts of
             the surface are kept), keypoints = all parts' vertices.
Every part gets a random anisotropic scale and a random rotation; the result is normalised
to the unit box and vertices closer than 1e-5 (of the unit extent) are welded, so
`targets == vertices`. Single parts are convex hulls, hence closed and outward-oriented.
"""

from __future__ import annotations

import numpy as np
import trimesh

from pdt.data.shape import Shape
from pdt.geometry.weld import weld_positions
from pdt.errors import PdtError
from pdt.geometry.normalize import fit_unit_box

KINDS = ("box", "prism", "pyramid", "hull", "union")
KIND_WEIGHTS = (0.15, 0.2, 0.2, 0.25, 0.2)  # used when kind is None
WELD_TOLERANCE = 1e-5  # in the unit-box frame, i.e. relative to the largest side


def random_polyhedron(rng: np.random.Generator, kind: str | None = None) -> Shape:
    """One random polyhedron of `kind` (one of KINDS, or None for a weighted random kind)."""
    if kind is None:
        kind = str(rng.choice(KINDS, p=KIND_WEIGHTS))
    if kind not in KINDS:
        raise PdtError(f"unknown polyhedron kind {kind!r}; choose one of {', '.join(KINDS)}")
    if kind == "union":
        parts = [_part(rng, str(rng.choice(KINDS[:-1]))) for _ in range(int(rng.integers(2, 4)))]
        vertices, faces, names = _place_overlapping(rng, parts)
        name = "union(" + "+".join(names) + ")"
    else:
        vertices, faces, name = _part(rng, kind)
    vertices = fit_unit_box(vertices).apply(vertices)
    vertices, faces = weld_positions(vertices, faces, WELD_TOLERANCE)
    return Shape(vertices, faces, vertices.copy(), name)


def procedural_shapes(n: int, seed: int) -> list[Shape]:
    """`n` random polyhedra, the same list for the same seed; names are prefixed by index."""
    rng = np.random.default_rng(seed)
    shapes = []
    for i in range(n):
        s = random_polyhedron(rng)
        s.name = f"{i:05d}_{s.name}"
        shapes.append(s)
    return shapes


def _part(rng: np.random.Generator, kind: str) -> tuple[np.ndarray, np.ndarray, str]:
    """Vertices (V, 3) and faces (F, 3) of one convex part, randomly scaled and rotated."""
    if kind == "box":
        points, name = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float), "box"
    elif kind in ("prism", "pyramid"):
        k = int(rng.integers(3, 9))
        angle = rng.uniform(0, 2 * np.pi) + np.arange(k) * 2 * np.pi / k
        ring = np.stack([np.cos(angle), np.zeros(k), np.sin(angle)], axis=1)
        if kind == "prism":
            points = np.concatenate([ring + [0, -1, 0], ring + [0, 1, 0]])
        else:
            apex = np.array([rng.uniform(-0.5, 0.5), 1.5, rng.uniform(-0.5, 0.5)])
            points = np.concatenate([ring + [0, -0.5, 0], apex[None]])
        name = f"{kind}{k}"
    else:  # hull
        points = rng.normal(size=(int(rng.integers(5, 13)), 3))
        name = "hull"
    points = points * rng.uniform(0.3, 1.0, size=3)
    points = points @ random_rotation(rng).T
    hull = trimesh.convex.convex_hull(points)
    used = np.unique(hull.faces)  # interior points of a random hull are not vertices
    remap = np.full(len(hull.vertices), -1)
    remap[used] = np.arange(len(used))
    vertices = np.asarray(hull.vertices, dtype=np.float64)[used]
    if kind == "hull":
        name = f"hull{len(vertices)}"
    return vertices, remap[np.asarray(hull.faces)].astype(np.int64), name


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix (3, 3) (QR of a Gaussian matrix, sign-fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _place_overlapping(rng: np.random.Generator, parts):
    """Scale each part to a random size and translate it so that a random interior point of it
    (a convex combination of its vertices) lands on a random interior point of an earlier part:
    convex parts sharing a point overlap. Returns concatenated vertices, faces, part names."""
    placed, all_f, names, offset = [], [], [], 0
    for vertices, faces, name in parts:
        v = fit_unit_box(vertices).apply(vertices) * rng.uniform(0.5, 1.0)
        if placed:
            host = placed[int(rng.integers(len(placed)))]
            v = v + rng.dirichlet(np.ones(len(host))) @ host - rng.dirichlet(np.ones(len(v))) @ v
        placed.append(v)
        all_f.append(faces + offset)
        names.append(name)
        offset += len(v)
    return np.concatenate(placed), np.concatenate(all_f), names


