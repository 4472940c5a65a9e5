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

import numpy as np

from pdt.data.garments import sample_segments
from pdt.data.procedural_garments.builder import MIN_FACE_AREA, Builder, ProceduralGarment
from pdt.data.procedural_garments.kinds import BUILDERS
from pdt.data.shape import Shape
from pdt.errors import PdtError

__all__ = ["KINDS", "KIND_WEIGHTS", "N_LINE_SAMPLES", "TARGET_FACES", "MIN_FACE_AREA", "ProceduralGarment",
           "random_garment", "random_garment_mesh", "garment_shapes_procedural"]

KINDS = ("skirt", "top", "dress", "trousers", "sleeve")
KIND_WEIGHTS = (0.2, 0.25, 0.2, 0.25, 0.1)  # used when kind is None
N_LINE_SAMPLES = 2048
TARGET_FACES = (2500, 5000)  # faces drawn uniformly in this range (approximately met)
MAX_TRIES = 10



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
    build = BUILDERS[kind]
    for _ in range(MAX_TRIES):
        # draw the garment once at a nominal resolution, then again (same draws) with the edge
        # length that gives about the target face count
        seed = int(rng.integers(2**63))
        target = float(rng.uniform(*TARGET_FACES))
        b = Builder(edge=2.5)
        build(b, np.random.default_rng(seed))
        faces = sum(len(f) for f in b.faces)
        b = Builder(edge=float(np.clip(2.5 * np.sqrt(faces / target), 0.4, 6.0)))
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
