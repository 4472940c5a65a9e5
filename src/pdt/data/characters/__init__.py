"""Procedural rigged characters (a closed skin mesh plus its skeleton) for rigging pretraining.

Kinds (see `random_character`):
  "biped"      upright: hips, 2-4 spine joints, 1-4 neck joints, head; clavicles (mostly),
               arms from T- to A-pose with a slight elbow bend, legs with feet and toes;
               optional tail, jaw, ears, horns, belly;
  "quadruped"  horizontal spine, neck (sometimes very long), elongated head, four legs
               (scapula / upper arm / forearm / paw in front, thigh / shin / hock / paw behind),
               upright or sprawled (lizard-like); optional tail (mostly), jaw, ears, horns;
  "bird"       tilted egg body, curved 2-5 joint neck, head with a beak, wings folded or spread
               (capsules plus flat feather ellipsoids), digitigrade legs, a fanned tail;
  "multileg"   insects (3 leg pairs, antennae) and spiders (4 leg pairs, palps): thorax
               root, head, 1-3 abdomen segments, legs of 4 joints each;
  "serpent"    an 11-22 joint sinuous body on the ground, the front sometimes raised (cobra),
               head with an optional jaw;
  "theropod"   tail-heavy biped: horizontal spine, long tapering tail, short arms, a neck
               and a long head, digitigrade legs.
Proportions (limb lengths, thicknesses, segment counts) are random, and the pose is the rest
pose plus small random rotations at every joint (structured knee / elbow bends).

The body is a smooth union (polynomial smooth-min) of tapered capsules around the bones and
ellipsoids (torso segments, pelvis, head, belly, wings) evaluated on a regular grid, only in
each primitive's padded bounding box, and meshed with marching cubes. Every joint is a bone
endpoint whose capsule radius is at least MIN_RADIUS_VOXELS voxels, so the field is below
-MIN_RADIUS_VOXELS voxels at every joint and the body is connected by construction (every
bone's capsule contains both its joints). The mesh is closed, oriented outward, reduced to its
largest connected component and normalised to the unit box (y up, feet at y = -0.5, facing
+z, the character's left at +x). A draw failing any check (a joint outside the mesh by the
winding number, an open or split surface, joints closer than MIN_JOINT_GAP) is redrawn.

`Shape.targets` are the joint positions (J, 3); the `Rig` has the same joints, one root (the
hips; the thorax for "multileg"), all joints deforming, no skin weights, and
meta = {"kind": kind}. Joint names are those of the bone starting at the joint ("l_forearm" is
the elbow); leaves end in "_end" (or "_toe" / tail tips "tail_N").
"""

from __future__ import annotations

import numpy as np

from pdt.data.characters.body import MIN_JOINT_GAP, bounds, grid_field, is_closed_manifold, march, point_field, primitives, valid
from pdt.data.characters.critters import FEW_JOINT_BUILDERS, FEW_JOINT_KINDS
from pdt.data.characters.kinds import BUILDERS
from pdt.data.shape import Shape
from pdt.errors import PdtError
from pdt.geometry.normalize import fit_unit_box
from pdt.rigging.rig import Rig

__all__ = ["KINDS", "KIND_WEIGHTS", "DEFAULT_RESOLUTION", "MIN_RADIUS_VOXELS", "MIN_JOINT_GAP", "JOINT_COUNT_RANGES",
           "FEW_JOINT_KINDS",
           "random_character", "characters", "character_shapes", "is_closed_manifold"]

KINDS = ("biped", "quadruped", "bird", "multileg", "serpent", "theropod")
KIND_WEIGHTS = (0.24, 0.24, 0.13, 0.14, 0.11, 0.14)  # used when kind is None
DEFAULT_RESOLUTION = 64  # grid cells along the largest side of the body's bounding box
MIN_RADIUS_VOXELS = 1.8  # every capsule / ellipsoid radius is at least this many voxels
MAX_TRIES = 8
# plausible joint counts per kind (inclusive), checked by the tests
JOINT_COUNT_RANGES = {
    "biped": (18, 46),
    "quadruped": (22, 50),
    "bird": (20, 40),
    "multileg": (26, 46),
    "serpent": (10, 26),
    "theropod": (22, 46),
    "swimmer": (4, 12),
    "blob": (3, 17),
}
_BUILDERS = {**BUILDERS, **FEW_JOINT_BUILDERS}


def random_character(rng: np.random.Generator, kind: str | None = None,
                     resolution: int = DEFAULT_RESOLUTION) -> tuple[Shape, Rig]:
    """One random character of `kind` (one of KINDS, None for a weighted random kind), meshed
    on a grid of about `resolution` cells along its largest side. Returns (Shape, Rig), both in
    the unit-box frame; Shape.targets == Rig.joints, Shape.name == kind."""
    if kind is None:
        kind = str(rng.choice(KINDS, p=KIND_WEIGHTS))
    if kind not in _BUILDERS:
        raise PdtError(f"unknown character kind {kind!r}; choose one of {', '.join(_BUILDERS)}")
    resolution = int(resolution)
    if resolution < 24:
        raise PdtError(f"character resolution must be at least 24, got {resolution}")
    for attempt in range(MAX_TRIES):
        # the last tries thicken the body (thin parts are what fails at low resolution)
        result = _attempt(rng, kind, resolution, min_voxels=MIN_RADIUS_VOXELS + 0.4 * max(0, attempt - 3))
        if result is not None:
            return result
    raise PdtError(f"could not generate a valid {kind} character in {MAX_TRIES} tries at resolution {resolution}")


def characters(n: int, seed: int, kinds=None, resolution: int = DEFAULT_RESOLUTION) -> list[tuple[Shape, Rig]]:
    """`n` random (Shape, Rig) pairs, the same list for the same seed; kinds drawn uniformly
    from `kinds` (None = all KINDS with KIND_WEIGHTS); names f"{index:05d}_{kind}"."""
    rng = np.random.default_rng(seed)
    kinds = None if kinds is None else [str(k) for k in kinds]
    if kinds is not None and not kinds:
        raise PdtError("characters: `kinds` is empty; give at least one of " + ", ".join(KINDS))
    out = []
    for i in range(n):
        kind = None if kinds is None else kinds[int(rng.integers(len(kinds)))]
        shape, rig = random_character(rng, kind, resolution)
        shape.name = f"{i:05d}_{shape.name}"
        out.append((shape, rig))
    return out


def character_shapes(n: int, seed: int, kinds=None, resolution: int = DEFAULT_RESOLUTION) -> list[Shape]:
    """The Shapes of `characters(n, seed, kinds, resolution)` (targets = joint positions)."""
    return [shape for shape, _ in characters(n, seed, kinds, resolution)]


def _attempt(rng, kind, resolution, min_voxels):
    """One draw: skeleton, pose, field, mesh, checks. None when a check fails."""
    sk = _BUILDERS[kind](rng)
    joints, ells = sk.pose(rng)
    parents = np.array(sk.parents, dtype=np.int64)
    child = np.flatnonzero(parents >= 0)
    cap_a, cap_b = joints[parents[child]], joints[child]
    cap_ra = np.array(sk.r_start)[child]
    cap_rb = np.array(sk.radius)[child]
    ell_c = np.array([e[0] for e in ells]).reshape(-1, 3)
    ell_ax = np.array([e[1] for e in ells]).reshape(-1, 3, 3)
    ell_r = np.array([e[2] for e in ells]).reshape(-1, 3)
    if len(child) == 0:
        return None
    # voxel size from the unpadded body box, then thin parts are thickened to >= min_voxels voxels
    lo, hi = bounds(cap_a, cap_b, cap_ra, cap_rb, ell_c, ell_ax, ell_r)
    h = float((hi - lo).max()) / resolution
    rmin = min_voxels * h
    cap_ra, cap_rb, ell_r = np.maximum(cap_ra, rmin), np.maximum(cap_rb, rmin), np.maximum(ell_r, rmin)
    blend = rng.uniform(0.4, 0.9)  # smooth-min width relative to each primitive's smallest radius
    prims = primitives(cap_a, cap_b, cap_ra, cap_rb, ell_c, ell_ax, ell_r, blend)
    kmax = max(p[-1] for p in prims)
    lo, hi = bounds(cap_a, cap_b, cap_ra, cap_rb, ell_c, ell_ax, ell_r)
    pad = kmax + 3 * h
    origin = lo - pad - h
    shape = np.ceil((hi + pad + h - origin) / h).astype(int) + 1
    field = grid_field(prims, origin, h, shape, pad)
    at_joints = point_field(prims, joints)
    if not (at_joints < -min(0.9 * min_voxels, 1.0) * h).all():
        return None
    mesh = march(field, origin, h)
    if mesh is None:
        return None
    vertices, faces = mesh
    norm = fit_unit_box(vertices)
    vertices, joints = norm.apply(vertices), norm.apply(joints)
    if not valid(vertices, faces, joints):
        return None
    names = list(sk.names)
    rig = Rig(names, joints, parents, np.ones(len(names), dtype=bool), None, {"kind": kind})
    return Shape(vertices, faces, joints.copy(), kind), rig
