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

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from pdt.data.shape import Shape
from pdt.errors import PdtError
from pdt.geometry.normalize import fit_unit_box
from pdt.rigging.rig import Rig

KINDS = ("biped", "quadruped", "bird", "multileg", "serpent", "theropod")
KIND_WEIGHTS = (0.24, 0.24, 0.13, 0.14, 0.11, 0.14)  # used when kind is None
DEFAULT_RESOLUTION = 64  # grid cells along the largest side of the body's bounding box
MIN_RADIUS_VOXELS = 1.8  # every capsule / ellipsoid radius is at least this many voxels
MIN_JOINT_GAP = 0.004  # unit box; the evaluation merges joints closer than 0.0025
MAX_TRIES = 8
# plausible joint counts per kind (inclusive), checked by the tests
JOINT_COUNT_RANGES = {
    "biped": (18, 46),
    "quadruped": (22, 50),
    "bird": (20, 40),
    "multileg": (26, 46),
    "serpent": (10, 26),
    "theropod": (22, 46),
}


def random_character(rng: np.random.Generator, kind: str | None = None,
                     resolution: int = DEFAULT_RESOLUTION) -> tuple[Shape, Rig]:
    """One random character of `kind` (one of KINDS, None for a weighted random kind), meshed
    on a grid of about `resolution` cells along its largest side. Returns (Shape, Rig), both in
    the unit-box frame; Shape.targets == Rig.joints, Shape.name == kind."""
    if kind is None:
        kind = str(rng.choice(KINDS, p=KIND_WEIGHTS))
    if kind not in KINDS:
        raise PdtError(f"unknown character kind {kind!r}; choose one of {', '.join(KINDS)}")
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


# ----------------------------------------------------------------------------- skeleton


class _Skeleton:
    """Joints in a rest layout (y up, facing +z, left = +x), each with a capsule radius and
    pose parameters, plus ellipsoids attached rigidly to joints."""

    def __init__(self):
        self.names: list[str] = []
        self.parents: list[int] = []
        self.pos: list[np.ndarray] = []
        self.radius: list[float] = []  # capsule radius at this joint, for the bone ending here
        self.r_start: list[float] = []  # capsule radius at the parent end of the bone ending here
        self.sigma: list[float] = []  # std (radians) of the random rotation of this joint
        self.bend: list[np.ndarray] = []  # fixed rotation vector of this joint (rest bend)
        self.ellipsoids: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []

    def add(self, name, parent, pos, radius, r_start=None, sigma=0.06, bend=None) -> int:
        self.names.append(name)
        self.parents.append(int(parent))
        self.pos.append(np.asarray(pos, dtype=np.float64))
        self.radius.append(float(radius))
        self.r_start.append(float(radius if r_start is None else r_start))
        self.sigma.append(float(sigma))
        self.bend.append(np.zeros(3) if bend is None else np.asarray(bend, dtype=np.float64))
        return len(self.names) - 1

    def chain(self, names, parent, points, radii, r_start=None, sigma=0.06) -> list[int]:
        """Joints `names` at `points`, each the child of the previous (the first of `parent`)."""
        ids = []
        for i, (name, p, r) in enumerate(zip(names, points, radii)):
            parent = self.add(name, parent, p, r, r_start=r_start if i == 0 else None, sigma=sigma)
            ids.append(parent)
        return ids

    def ellipsoid(self, joint, centre, radii, axes=None):
        """An ellipsoid moving with `joint`; axes (3, 3) rows = its local axes (default: world)."""
        axes = np.eye(3) if axes is None else np.asarray(axes, dtype=np.float64)
        self.ellipsoids.append((int(joint), np.asarray(centre, float), axes, np.asarray(radii, float)))

    def segment_ellipsoid(self, joint, a, b, width, depth, extra=0.0, side_hint=(1.0, 0.0, 0.0)):
        """An ellipsoid around the segment a-b (attached to `joint`): length radius half the
        segment plus `extra`, `width` along side_hint (orthogonalised), `depth` on the third axis."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        axes = _frame(b - a, side_hint)
        half = 0.5 * float(np.linalg.norm(b - a)) + extra
        self.ellipsoid(joint, 0.5 * (a + b), (width, depth, half), axes)

    def pose(self, rng) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
        """Forward kinematics with per-joint rotations bend + N(0, sigma^2) (rotation vector).
        Returns posed joints (J, 3) and posed ellipsoids [(centre, axes (3, 3) rows, radii)]."""
        p0 = np.array(self.pos)
        n = len(p0)
        rot = np.zeros((n, 3, 3))
        pos = np.zeros((n, 3))
        for j in range(n):
            q = _rotation(self.bend[j] + rng.normal(size=3) * self.sigma[j])
            p = self.parents[j]
            if p < 0:
                rot[j], pos[j] = q, p0[j]
            else:
                pos[j] = pos[p] + rot[p] @ (p0[j] - p0[p])
                rot[j] = rot[p] @ q
        ells = []
        for j, c, axes, radii in self.ellipsoids:
            ells.append((pos[j] + rot[j] @ (c - p0[j]), axes @ rot[j].T, radii))
        return pos, ells


def _rotation(v: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of the rotation vector v (Rodrigues)."""
    theta = float(np.linalg.norm(v))
    if theta < 1e-12:
        return np.eye(3)
    k = v / theta
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(theta) * kx + (1 - math.cos(theta)) * (kx @ kx)


def _frame(direction, side_hint=(1.0, 0.0, 0.0)) -> np.ndarray:
    """Rows (x', y', z'): z' along `direction`, x' the side hint orthogonalised."""
    z = np.asarray(direction, float)
    z = z / max(np.linalg.norm(z), 1e-12)
    x = np.asarray(side_hint, float)
    x = x - (x @ z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 1.0, 0.0]) - z[1] * z
        if np.linalg.norm(x) < 1e-6:
            x = np.array([0.0, 0.0, 1.0]) - z[2] * z
    x = x / np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def _dir(yaw_deg, pitch_deg):
    """Unit vector: yaw about +y from +z toward +x, pitch up from the horizontal (degrees)."""
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    return np.array([math.cos(pitch) * math.sin(yaw), math.sin(pitch), math.cos(pitch) * math.cos(yaw)])


def _curve(start, directions, lengths):
    """Points start + cumulative sum of unit directions * lengths: (len(lengths), 3)."""
    steps = np.asarray(directions, float) * np.asarray(lengths, float)[:, None]
    return np.asarray(start, float) + np.cumsum(steps, axis=0)


def _head_extras(sk, rng, head, centre, hr, forward, p_ears=0.35, p_horns=0.15, p_jaw=0.25):
    """Optional jaw, ears and horns on a head ellipsoid centred at `centre` of size hr."""
    forward = np.asarray(forward, float)
    forward = forward / np.linalg.norm(forward)
    if rng.random() < p_jaw:
        jaw = sk.add("jaw", head, centre + hr * (-0.35 * np.array([0, 1, 0]) - 0.2 * forward), 0.35 * hr, sigma=0.08)
        sk.add("jaw_end", jaw, centre + hr * (-0.45 * np.array([0, 1, 0]) + 0.75 * forward), 0.25 * hr, sigma=0.05)
    if rng.random() < p_ears:
        length = hr * rng.uniform(0.5, 1.5)
        spread, tilt = rng.uniform(10, 60), rng.uniform(-20, 20)
        for side, prefix in ((1, "l"), (-1, "r")):
            base = centre + hr * np.array([0.55 * side, 0.55, -0.1])
            d = np.array([math.sin(math.radians(spread)) * side, math.cos(math.radians(spread)), math.sin(math.radians(tilt))])
            ear = sk.add(f"{prefix}_ear", head, base, 0.22 * hr, sigma=0.12)
            sk.add(f"{prefix}_ear_end", ear, base + length * d / np.linalg.norm(d), 0.1 * hr, sigma=0.05)
    if rng.random() < p_horns:
        length = hr * rng.uniform(0.6, 1.6)
        d = np.array([rng.uniform(0.2, 0.9), rng.uniform(0.4, 1.0), rng.uniform(-0.6, 0.6)])
        for side, prefix in ((1, "l"), (-1, "r")):
            base = centre + hr * np.array([0.4 * side, 0.75, 0.15])
            ds = d * [side, 1, 1]
            horn = sk.add(f"{prefix}_horn", head, base, 0.2 * hr, sigma=0.05)
            sk.add(f"{prefix}_horn_end", horn, base + length * ds / np.linalg.norm(ds), 0.07 * hr, sigma=0.05)


def _tail(sk, rng, parent, start, direction, length, count, r0, r1, curl, sigma=0.15, names=None):
    """A tail chain of `count` joints from `start` (the first joint) along `direction`,
    curling by `curl` degrees per segment in the vertical plane."""
    d0 = np.asarray(direction, float)
    d0 = d0 / np.linalg.norm(d0)
    yaw = math.degrees(math.atan2(d0[0], d0[2]))
    pitch = math.degrees(math.asin(np.clip(d0[1], -1, 1)))
    seg = length / max(count - 1, 1)
    pts = [np.asarray(start, float)]
    for i in range(1, count):
        pts.append(pts[-1] + seg * _dir(yaw, pitch + curl * i))
    radii = np.linspace(r0, r1, count)
    names = names or [f"tail_{i + 1}" for i in range(count)]
    return sk.chain(names, parent, pts, radii, sigma=sigma)


# ----------------------------------------------------------------------------- kinds


def _biped(rng) -> _Skeleton:
    sk = _Skeleton()
    U = rng.uniform
    t = U(0.75, 1.35)  # thickness
    leg = U(0.38, 0.52)
    thigh = leg * U(0.46, 0.54)
    ankle_h = U(0.035, 0.055)
    hip_w = U(0.06, 0.11)
    hips_y = leg + U(0.02, 0.05)
    pelvis_r = 0.07 * t
    hips = sk.add("hips", -1, (0, hips_y, 0), 0.6 * pelvis_r, sigma=0.0)
    sk.ellipsoid(hips, (0, hips_y - 0.01, 0), (hip_w + 0.05 * t, pelvis_r, pelvis_r * U(0.9, 1.2)))
    # spine: p_0 = hips, p_1..p_n spine joints, p_{n+1} = neck base
    n_sp = int(rng.integers(2, 5))
    spine_len = U(0.24, 0.34)
    arch = U(-0.03, 0.03)
    width, depth = U(0.1, 0.15) * t, U(0.065, 0.095) * t
    chest_gain = U(0.0, 0.3)
    pts = [np.array([0, hips_y + spine_len * i / (n_sp + 1), arch * math.sin(math.pi * i / (n_sp + 1))]) for i in range(n_sp + 2)]
    ids = [hips]
    for i in range(1, n_sp + 1):
        ids.append(sk.add(f"spine_{i}", ids[-1], pts[i], 0.6 * depth, sigma=0.05))
    for i in range(n_sp + 1):
        w = width * (1 + chest_gain * i / n_sp)
        sk.segment_ellipsoid(ids[i], pts[i], pts[i + 1], w, depth, extra=0.35 * depth)
    chest = ids[-1]
    if rng.random() < 0.35:  # belly
        sk.ellipsoid(ids[1], pts[1] + [0, 0, 0.35 * depth], (width * 0.9, spine_len * 0.3, depth * U(1.1, 1.45)))
    # neck and head
    top = pts[-1]
    long_neck = rng.random() < 0.15
    n_neck = int(rng.integers(2, 5)) if long_neck else int(rng.integers(1, 3))
    neck_len = U(0.12, 0.25) if long_neck else U(0.04, 0.09)
    neck_r = U(0.028, 0.045) * t
    tilt = U(-10, 15)
    neck_pts = _curve(top, [_dir(0, 90 - tilt)] * n_neck, [neck_len / n_neck] * n_neck)
    names = [f"neck_{i + 1}" for i in range(n_neck)] + ["head"]
    chain = sk.chain(names, chest, np.concatenate([[top], neck_pts]), [neck_r * 1.1] + [neck_r] * n_neck, sigma=0.08)
    head = chain[-1]
    hr = U(0.065, 0.1)
    hpos = neck_pts[-1]
    centre = hpos + hr * np.array([0, 0.85, 0.15])
    sk.ellipsoid(head, centre, (hr * U(0.8, 1.0), hr * U(1.0, 1.2), hr * U(0.9, 1.15)))
    sk.add("head_end", head, hpos + hr * np.array([0, 1.65, 0.15]), 0.4 * hr, r_start=0.5 * hr, sigma=0.0)
    _head_extras(sk, rng, head, centre, hr, (0, 0, 1))
    # arms
    shoulder_w = width * (1 + chest_gain) * U(0.95, 1.25)
    arm = U(0.3, 0.45)
    angle = U(0, 50)  # 0 = T-pose, 50 = A-pose (degrees below horizontal)
    r_ua = U(0.026, 0.042) * t
    clavicle = rng.random() < 0.8
    hand_end = rng.random() < 0.6
    elbow_bend = U(0.0, 0.35)
    for side, prefix in ((1, "l"), (-1, "r")):
        d = np.array([side * math.cos(math.radians(angle)), -math.sin(math.radians(angle)), 0])
        sh = top + [side * shoulder_w, -0.04, 0]
        parent = chest
        if clavicle:
            parent = sk.add(f"{prefix}_shoulder", chest, top + [side * 0.02, -0.03, 0.0], 0.8 * r_ua, sigma=0.04)
        ua = sk.add(f"{prefix}_upper_arm", parent, sh, r_ua, sigma=0.1)
        fa = sk.add(f"{prefix}_forearm", ua, sh + d * arm * 0.45, 0.8 * r_ua, sigma=0.06, bend=(0, -side * elbow_bend, 0))
        wrist = sh + d * arm * 0.85
        hd = sk.add(f"{prefix}_hand", fa, wrist, 0.6 * r_ua, sigma=0.12)
        hand_axes = _frame(d, (0, 0, 1))
        sk.ellipsoid(hd, wrist + d * arm * 0.07, (0.9 * r_ua, 0.55 * r_ua, arm * 0.09), hand_axes)
        if hand_end:
            sk.add(f"{prefix}_hand_end", hd, wrist + d * arm * 0.15, 0.45 * r_ua, sigma=0.0)
    # legs
    r_th = U(0.045, 0.07) * t
    foot_len = U(0.08, 0.14)
    toe_end = rng.random() < 0.5
    knee_bend = U(0.0, 0.25)
    for side, prefix in ((1, "l"), (-1, "r")):
        x = side * hip_w
        ul = sk.add(f"{prefix}_upper_leg", hips, (x, hips_y - 0.03, 0), r_th, r_start=0.9 * r_th, sigma=0.06)
        ll = sk.add(f"{prefix}_lower_leg", ul, (x * U(0.85, 1.0), hips_y - 0.03 - thigh, 0.01), 0.7 * r_th,
                    sigma=0.04, bend=(knee_bend, 0, 0))
        ft = sk.add(f"{prefix}_foot", ll, (x * 0.9, ankle_h, -0.01), 0.45 * r_th, sigma=0.06, bend=(-knee_bend * 0.5, 0, 0))
        toe = sk.add(f"{prefix}_toe", ft, (x * 0.9, ankle_h * 0.6, foot_len * 0.65), 0.38 * r_th, sigma=0.04)
        if toe_end:
            sk.add(f"{prefix}_toe_end", toe, (x * 0.9, ankle_h * 0.55, foot_len), 0.32 * r_th, sigma=0.0)
    if rng.random() < 0.2:
        _tail(sk, rng, hips, (0, hips_y - 0.02, -0.6 * pelvis_r), _dir(180, U(-60, 0)), U(0.15, 0.5),
              int(rng.integers(2, 7)), 0.5 * pelvis_r, 0.15 * pelvis_r, U(-10, 20))
    return sk


def _quadruped(rng) -> _Skeleton:
    sk = _Skeleton()
    U = rng.uniform
    t = U(0.75, 1.3)
    sprawl = rng.random() < 0.2
    leg_h = U(0.12, 0.3) if sprawl else U(0.3, 0.75)
    body_len = U(0.6, 1.2)
    body_r = U(0.1, 0.17) * t
    body_w = body_r * U(0.8, 1.25)
    hips_y = leg_h + 0.3 * body_r
    hips = sk.add("hips", -1, (0, hips_y, -body_len / 2), 0.6 * body_r, sigma=0.0)
    n_sp = int(rng.integers(2, 5))
    arch = U(0.0, 0.06)
    front_y = leg_h * U(0.95, 1.15) + 0.3 * body_r
    pts = []
    for i in range(n_sp + 2):
        s = i / (n_sp + 1)
        pts.append(np.array([0, hips_y + (front_y - hips_y) * s + arch * math.sin(math.pi * s), -body_len / 2 + body_len * s]))
    ids = [hips]
    for i in range(1, n_sp + 1):
        ids.append(sk.add(f"spine_{i}", ids[-1], pts[i], 0.6 * body_r, sigma=0.04))
    chest_gain = U(-0.1, 0.25)
    for i in range(n_sp + 1):
        g = 1 + chest_gain * i / n_sp
        sk.segment_ellipsoid(ids[i], pts[i], pts[i + 1], body_w * g, body_r * g, extra=0.5 * body_r)
    if rng.random() < 0.4:
        mid = n_sp // 2 + 1
        sk.ellipsoid(ids[mid - 1], pts[mid] - [0, 0.35 * body_r, 0], (body_w * 1.05, body_r * U(1.0, 1.3), body_len * 0.3))
    chest = ids[-1]
    top = pts[-1]
    # neck and head
    long_neck = rng.random() < 0.15
    if long_neck:
        n_neck, neck_len, angle = int(rng.integers(3, 6)), U(0.6, 1.1), U(55, 80)
    else:
        n_neck, neck_len, angle = int(rng.integers(1, 4)), U(0.15, 0.4), U(15, 60)
    neck_r = body_r * U(0.45, 0.7)
    neck_pts = _curve(top, [_dir(0, angle - 8 * i) for i in range(n_neck)], [neck_len / n_neck] * n_neck)
    names = [f"neck_{i + 1}" for i in range(n_neck)] + ["head"]
    radii = np.linspace(neck_r * 1.1, neck_r * 0.75, n_neck + 1)
    chain = sk.chain(names, chest, np.concatenate([[top], neck_pts]), radii, sigma=0.07)
    head = chain[-1]
    hpos = neck_pts[-1]
    hr = U(0.05, 0.09) * (0.7 + 0.5 * t)
    snout = U(1.2, 2.4) * hr
    fwd = _dir(0, U(-45, -5))
    centre = hpos + fwd * 0.5 * snout
    sk.ellipsoid(head, centre, (hr * U(0.75, 1.0), hr * U(0.7, 0.95), 0.5 * snout + 0.6 * hr), _frame(fwd))
    sk.add("head_end", head, hpos + fwd * (snout + 0.2 * hr), 0.45 * hr, r_start=0.7 * hr, sigma=0.0)
    _head_extras(sk, rng, head, centre - fwd * 0.3 * snout, hr, fwd, p_ears=0.5, p_horns=0.25, p_jaw=0.3)
    # legs
    r_up = body_r * U(0.3, 0.5)
    paw = U(0.04, 0.1)
    out = leg_h * U(0.5, 0.9) if sprawl else 0.0
    zf, zr = body_len / 2 - 0.02, -body_len / 2 + 0.02
    for side, prefix in ((1, "l"), (-1, "r")):
        x0 = side * body_w * 0.7
        xk = side * (body_w * 0.75 + out)
        xf = side * (body_w * 0.75 + out * 1.2)
        sh = sk.add(f"{prefix}_shoulder", chest, (side * body_w * 0.35, front_y - 0.1 * body_r, zf), 0.9 * r_up, sigma=0.03)
        ua = sk.add(f"{prefix}_upper_arm", sh, (x0, front_y - 0.6 * body_r, zf + 0.02), r_up, sigma=0.05)
        fa = sk.add(f"{prefix}_forearm", ua, (xk, leg_h * (0.75 if sprawl else 0.5), zf - 0.03), 0.75 * r_up, sigma=0.05,
                    bend=(U(-0.15, 0.0), 0, 0))
        ff = sk.add(f"{prefix}_front_foot", fa, (xf, 0.5 * r_up + 0.01, zf), 0.5 * r_up, sigma=0.05)
        sk.add(f"{prefix}_front_toe", ff, (xf, 0.42 * r_up, zf + paw), 0.4 * r_up, sigma=0.0)
        th = sk.add(f"{prefix}_thigh", hips, (x0, hips_y - 0.4 * body_r, zr), r_up * 1.15, r_start=r_up, sigma=0.04)
        sn = sk.add(f"{prefix}_shin", th, (xk, leg_h * (0.75 if sprawl else 0.55), zr + 0.1 * leg_h), 0.8 * r_up, sigma=0.05)
        hk = sk.add(f"{prefix}_hock", sn, (xf, leg_h * 0.3, zr - 0.12 * leg_h), 0.55 * r_up, sigma=0.05)
        rf = sk.add(f"{prefix}_rear_foot", hk, (xf, 0.5 * r_up + 0.01, zr - 0.06 * leg_h), 0.5 * r_up, sigma=0.04)
        sk.add(f"{prefix}_rear_toe", rf, (xf, 0.42 * r_up, zr - 0.06 * leg_h + paw), 0.4 * r_up, sigma=0.0)
    if rng.random() < 0.85:
        _tail(sk, rng, hips, pts[0] + [0, 0.1 * body_r, -0.5 * body_r], _dir(180, U(-50, 30)),
              body_len * U(0.2, 1.0) * (1.4 if sprawl else 1.0), int(rng.integers(2, 9)),
              body_r * U(0.2, 0.45) * (1.5 if sprawl else 1.0), body_r * U(0.06, 0.15), U(-12, 12), sigma=0.12)
    return sk


def _bird(rng) -> _Skeleton:
    sk = _Skeleton()
    U = rng.uniform
    t = U(0.8, 1.25)
    body_len = U(0.3, 0.55)
    body_r = U(0.12, 0.19) * t
    wader = rng.random() < 0.25
    leg_h = U(0.5, 0.9) if wader else U(0.15, 0.35)
    tilt = U(10, 45)
    body_dir = _dir(0, tilt)
    hips_pos = np.array([0, leg_h + 0.6 * body_r, -0.2 * body_len])
    hips = sk.add("hips", -1, hips_pos, 0.5 * body_r, sigma=0.0)
    n_sp = int(rng.integers(1, 3))
    pts = [hips_pos + body_dir * body_len * i / (n_sp + 1) for i in range(n_sp + 2)]
    ids = [hips]
    for i in range(1, n_sp + 1):
        ids.append(sk.add(f"spine_{i}", ids[-1], pts[i], 0.55 * body_r, sigma=0.03))
    sk.ellipsoid(hips, hips_pos + body_dir * 0.45 * body_len,
                 (body_r * U(0.8, 1.0), body_r, 0.5 * body_len + 0.65 * body_r), _frame(body_dir))
    chest = ids[-1]
    top = pts[-1]
    # neck: up, then forward (S-curve for long necks)
    long_neck = rng.random() < 0.3
    n_neck = int(rng.integers(3, 6)) if long_neck else int(rng.integers(2, 4))
    neck_len = U(0.4, 0.8) if long_neck else U(0.12, 0.3)
    neck_r = body_r * U(0.3, 0.5)
    pitches = np.linspace(U(60, 95), U(-10, 40), n_neck)
    neck_pts = _curve(top, [_dir(0, p) for p in pitches], [neck_len / n_neck] * n_neck)
    names = [f"neck_{i + 1}" for i in range(n_neck)] + ["head"]
    chain = sk.chain(names, chest, np.concatenate([[top], neck_pts]), np.linspace(neck_r * 1.2, neck_r * 0.8, n_neck + 1), sigma=0.08)
    head = chain[-1]
    hpos = neck_pts[-1]
    hr = max(U(0.045, 0.08), neck_r * 0.9)
    fwd = _dir(0, U(-35, 5))
    centre = hpos + fwd * 0.4 * hr + [0, 0.2 * hr, 0]
    sk.ellipsoid(head, centre, (hr * 0.85, hr * 0.9, hr * 1.15), _frame(fwd))
    beak = U(0.8, 3.0) * hr
    sk.add("head_end", head, centre + fwd * (0.9 * hr + beak), 0.08 * hr, r_start=0.45 * hr, sigma=0.0)
    # wings
    folded = rng.random() < 0.5
    span = U(0.25, 0.5) * (1.0 if folded else U(1.0, 2.0))
    r_w = body_r * U(0.15, 0.25)
    thick = U(0.012, 0.022)
    chord = U(0.08, 0.16) * (0.7 if folded else 1.0)
    lift = U(-30, 40)
    sweep = U(-15, 25)
    for side, prefix in ((1, "l"), (-1, "r")):
        sh = top + [side * body_r * 0.55, -0.1 * body_r, -0.1 * body_r]
        if folded:
            p1 = sh + np.array([side * 0.25 * body_r, -0.3 * body_r, -0.35 * span])
            p2 = p1 + np.array([side * 0.08 * body_r, 0.05 * body_r, 0.25 * span])
            p3 = p2 + np.array([side * 0.1 * body_r, -0.05 * body_r, -0.75 * span])
            normal, hint = np.array([side, 0.0, 0.0]), np.array([0.0, -0.4, -1.0])
        else:
            d = _dir(side * (90 + sweep), lift)
            p1 = sh + d * 0.3 * span
            p2 = p1 + _dir(side * (90 + sweep * 0.5), lift * 0.5) * 0.3 * span
            p3 = p2 + _dir(side * (95 + sweep), lift * 0.3) * 0.4 * span
            normal, hint = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0])
        w = sk.chain([f"{prefix}_wing_1", f"{prefix}_wing_2", f"{prefix}_wing_3", f"{prefix}_wing_end"], chest,
                     [sh, p1, p2, p3], [r_w, 0.8 * r_w, 0.6 * r_w, 0.3 * r_w], sigma=0.06)
        for j, a, b in ((w[1], p1, p2), (w[2], p2, p3)):
            d = (b - a) / np.linalg.norm(b - a)
            c = hint - (hint @ d) * d - (hint @ normal) * normal
            c = c / max(np.linalg.norm(c), 1e-9)
            length = float(np.linalg.norm(b - a))
            sk.ellipsoid(j, 0.5 * (a + b) + c * 0.35 * chord, (0.6 * length + 0.5 * chord, 0.55 * chord, thick),
                         np.stack([d, c, np.cross(d, c)]))
    # legs
    r_l = body_r * U(0.12, 0.2)
    toe = U(0.04, 0.09)
    z0 = hips_pos[2]
    for side, prefix in ((1, "l"), (-1, "r")):
        x = side * body_r * 0.4
        th = sk.add(f"{prefix}_thigh", hips, hips_pos + [x, -0.3 * body_r, 0.05 * body_r], 1.6 * r_l, r_start=1.4 * r_l, sigma=0.03)
        sn = sk.add(f"{prefix}_shin", th, (x * 1.1, hips_pos[1] - 0.7 * body_r, z0 + 0.25 * body_r), 1.3 * r_l, sigma=0.04)
        ta = sk.add(f"{prefix}_tarsus", sn, (x * 1.1, leg_h * 0.45, z0 - 0.1 * leg_h), 0.9 * r_l, sigma=0.04)
        ft = sk.add(f"{prefix}_foot", ta, (x * 1.1, 0.8 * r_l + 0.005, z0), 0.8 * r_l, sigma=0.04)
        sk.add(f"{prefix}_toe", ft, (x * 1.1, 0.6 * r_l + 0.004, z0 + toe), 0.5 * r_l, sigma=0.0)
    # tail fan
    n_tail = int(rng.integers(1, 3))
    tdir = _dir(180, -tilt + U(-15, 20))
    tpts = [hips_pos - body_dir * (0.3 * body_r) + tdir * 0.5 * body_r * i for i in range(n_tail)]
    tails = sk.chain([f"tail_{i + 1}" for i in range(n_tail)], hips, tpts, [0.35 * body_r] * n_tail, sigma=0.06)
    tl = U(0.08, 0.25)
    sk.ellipsoid(tails[-1], tpts[-1] + tdir * 0.5 * tl, (U(0.05, 0.12), thick, 0.5 * tl + 0.02), _frame(tdir, (1, 0, 0)))
    return sk


def _multileg(rng) -> _Skeleton:
    sk = _Skeleton()
    U = rng.uniform
    spider = rng.random() < 0.5
    pairs = 4 if spider else 3
    h0 = U(0.12, 0.3) if spider else U(0.1, 0.22)
    if spider:
        tw, th, tl = U(0.07, 0.12), U(0.05, 0.09), U(0.08, 0.14)
    else:  # insects: a narrower, longer thorax
        tw, th, tl = U(0.045, 0.08), U(0.04, 0.07), U(0.1, 0.17)
    thorax = sk.add("thorax", -1, (0, h0, 0), 0.6 * th, sigma=0.0)
    sk.ellipsoid(thorax, (0, h0, 0), (tw, th, tl))
    # head
    hr = U(0.45, 0.8) * tw * (0.8 if spider else 1.0)
    hpos = np.array([0, h0 + 0.1 * th, tl * 0.85])
    head = sk.add("head", thorax, hpos, 0.5 * hr, sigma=0.06)
    sk.ellipsoid(head, hpos + [0, 0, 0.6 * hr], (hr, hr * U(0.7, 1.0), hr * U(0.8, 1.1)))
    sk.add("head_end", head, hpos + [0, -0.1 * hr, 1.3 * hr], 0.35 * hr, sigma=0.0)
    if rng.random() < (0.6 if spider else 0.85):
        name = "palp" if spider else "antenna"
        length = U(0.6, 1.4) * tl if spider else U(1.0, 3.0) * tl
        pitch = U(-30, 0) if spider else U(10, 50)
        for side, prefix in ((1, "l"), (-1, "r")):
            base = hpos + [side * 0.4 * hr, (0.0 if spider else 0.5) * hr, 1.2 * hr]
            a = sk.add(f"{prefix}_{name}", head, base, 0.25 * hr, sigma=0.1)
            sk.add(f"{prefix}_{name}_end", a, base + length * _dir(side * U(10, 35), pitch), 0.12 * hr, sigma=0.0)
    # abdomen
    n_ab = int(rng.integers(1, 4))
    ab_r = U(1.0, 1.8) * tw if spider else U(0.8, 1.4) * tw
    ab_len = U(1.5, 3.0) * tl if spider else U(1.8, 3.5) * tl
    ab_dir = _dir(180, U(5, 30) if spider else U(-10, 10))
    start = np.array([0, h0, -0.85 * tl])
    ab_pts = [start + ab_dir * ab_len * i / n_ab for i in range(n_ab)]
    ab = sk.chain([f"abdomen_{i + 1}" for i in range(n_ab)], thorax, ab_pts, [0.6 * ab_r] * n_ab, sigma=0.05)
    for i, j in enumerate(ab):
        seg = ab_len / n_ab
        c = start + ab_dir * (seg * (i + 0.5))
        taper = 1.0 - 0.35 * (i / max(n_ab - 1, 1)) * (n_ab > 1)
        sk.ellipsoid(j, c, (ab_r * taper, ab_r * U(0.75, 0.95) * taper, 0.5 * seg + 0.5 * ab_r * taper), _frame(ab_dir))
    # legs
    reach = U(1.6, 3.2) * tl + tw
    knee_h = U(0.05, 0.25) if spider else U(0.02, 0.12)
    r_leg = U(0.012, 0.025) if spider else U(0.008, 0.018)
    spread = U(90, 150)
    for i in range(pairs):
        yaw0 = 90 - spread / 2 + spread * i / (pairs - 1)  # degrees from +z toward +x: front to back
        for side, prefix in ((1, "l"), (-1, "r")):
            yaw = math.radians(yaw0 * side)
            hd = np.array([math.sin(yaw), 0, math.cos(yaw)])
            base = np.array([0, h0, 0]) + 0.8 * np.array([tw * hd[0], 0, tl * hd[2]])
            knee = base + hd * reach * 0.35 + [0, knee_h, 0]
            ankle = base + hd * reach * 0.8 + [0, -0.55 * h0, 0]
            tip = base + hd * reach + [0, r_leg - h0, 0]
            pre = f"{prefix}_leg{i + 1}"
            sk.chain([f"{pre}_femur", f"{pre}_tibia", f"{pre}_tarsus", f"{pre}_end"], thorax,
                     [base, knee, ankle, tip], [1.3 * r_leg, r_leg, 0.8 * r_leg, 0.6 * r_leg], sigma=0.06)
    return sk


def _serpent(rng) -> _Skeleton:
    sk = _Skeleton()
    U = rng.uniform
    n = int(rng.integers(10, 20))  # joints along the body from tail tip to head
    total = 1.0
    r0 = U(0.025, 0.05)
    raised = rng.random() < 0.3
    amp, freq, phase = U(20, 70), U(0.8, 2.2), U(0, 2 * math.pi)
    rise = U(50, 85)
    u = np.linspace(0, 1, n + 1)  # 0 = tail tip, 1 = head end
    pos = [np.array([0.0, r0, 0.0])]
    for k in range(1, n + 1):
        um = 0.5 * (u[k - 1] + u[k])
        yaw = amp * math.sin(2 * math.pi * freq * um + phase) * (1 - 0.6 * um * raised)
        pitch = 0.0
        if raised and um > 0.7:
            s = (um - 0.7) / 0.3
            pitch = rise * math.sin(math.pi * min(s * 1.3, 1.0))
        pos.append(pos[-1] + total / n * _dir(yaw, pitch))
    pos = np.array(pos)
    radius = r0 * np.clip(0.25 + 3.0 * u, 0.25, 1.0)
    radius[-2:] *= 0.85
    hip_k = int(round(n * U(0.2, 0.35)))
    hips = sk.add("hips", -1, pos[hip_k], radius[hip_k], sigma=0.0)
    # forward: spine joints, neck, head, head_end
    fwd = list(range(hip_k + 1, n + 1))
    names = [f"spine_{i + 1}" for i in range(len(fwd) - 3)] + ["neck", "head", "head_end"]
    ids = sk.chain(names, hips, pos[fwd], radius[fwd], sigma=0.05)
    head, hpos = ids[-2], pos[n - 1]
    hd = pos[n] - pos[n - 1]
    hr = r0 * U(1.1, 1.6)
    sk.ellipsoid(head, hpos + 0.55 * hd, (hr, hr * U(0.6, 0.85), 0.55 * np.linalg.norm(hd) + 0.5 * hr), _frame(hd))
    if rng.random() < 0.3:
        jaw = sk.add("jaw", head, hpos + [0, -0.3 * hr, 0.1 * np.linalg.norm(hd)], 0.4 * hr, sigma=0.05)
        sk.add("jaw_end", jaw, hpos + 0.9 * hd + [0, -0.35 * hr, 0], 0.3 * hr, sigma=0.0)
    # backward: tail
    back = list(range(hip_k - 1, -1, -1))
    sk.chain([f"tail_{i + 1}" for i in range(len(back))], hips, pos[back], radius[back], sigma=0.05)
    return sk


def _theropod(rng) -> _Skeleton:
    sk = _Skeleton()
    U = rng.uniform
    t = U(0.8, 1.3)
    leg_h = U(0.35, 0.6)
    body_r = U(0.08, 0.13) * t
    body_len = U(0.25, 0.45)
    rise = U(0, 25)
    hips_pos = np.array([0, leg_h + 0.2 * body_r, 0])
    hips = sk.add("hips", -1, hips_pos, 0.6 * body_r, sigma=0.0)
    n_sp = int(rng.integers(2, 4))
    bd = _dir(0, rise)
    pts = [hips_pos + bd * body_len * i / (n_sp + 1) for i in range(n_sp + 2)]
    ids = [hips]
    for i in range(1, n_sp + 1):
        ids.append(sk.add(f"spine_{i}", ids[-1], pts[i], 0.6 * body_r, sigma=0.04))
    gain = U(-0.1, 0.3)
    for i in range(n_sp + 1):
        g = 1 + gain * i / n_sp
        sk.segment_ellipsoid(ids[i], pts[i], pts[i + 1], body_r * g * U(0.8, 1.0), body_r * g * 1.1, extra=0.5 * body_r)
    chest = ids[-1]
    top = pts[-1]
    n_neck = int(rng.integers(1, 4))
    neck_len = U(0.1, 0.35)
    neck_r = body_r * U(0.45, 0.7)
    angle = U(25, 70)
    neck_pts = _curve(top, [_dir(0, angle - 10 * i) for i in range(n_neck)], [neck_len / n_neck] * n_neck)
    chain = sk.chain([f"neck_{i + 1}" for i in range(n_neck)] + ["head"], chest, np.concatenate([[top], neck_pts]),
                     np.linspace(1.1 * neck_r, 0.8 * neck_r, n_neck + 1), sigma=0.07)
    head = chain[-1]
    hpos = neck_pts[-1]
    hr = U(0.045, 0.08) * t
    snout = U(1.5, 3.0) * hr
    fwd = _dir(0, U(-30, 0))
    centre = hpos + fwd * 0.5 * snout
    sk.ellipsoid(head, centre, (hr * 0.8, hr * U(0.8, 1.0), 0.5 * snout + 0.6 * hr), _frame(fwd))
    sk.add("head_end", head, hpos + fwd * (snout + 0.2 * hr), 0.4 * hr, r_start=0.7 * hr, sigma=0.0)
    _head_extras(sk, rng, head, centre - fwd * 0.3 * snout, hr, fwd, p_ears=0.0, p_horns=0.2, p_jaw=0.6)
    # short arms
    arm = U(0.08, 0.3)
    r_a = body_r * U(0.18, 0.3)
    hand_end = rng.random() < 0.5
    for side, prefix in ((1, "l"), (-1, "r")):
        sh = top - bd * 0.1 * body_len + [side * 0.7 * body_r, -0.4 * body_r, 0]
        d1, d2 = _dir(side * U(10, 40), U(-80, -40)), _dir(side * U(0, 20), U(-30, 20))
        ua = sk.add(f"{prefix}_upper_arm", chest, sh, r_a, sigma=0.1)
        fa = sk.add(f"{prefix}_forearm", ua, sh + d1 * 0.5 * arm, 0.8 * r_a, sigma=0.1)
        hd = sk.add(f"{prefix}_hand", fa, sh + d1 * 0.5 * arm + d2 * 0.35 * arm, 0.6 * r_a, sigma=0.1)
        if hand_end:
            sk.add(f"{prefix}_hand_end", hd, sh + d1 * 0.5 * arm + d2 * 0.5 * arm, 0.4 * r_a, sigma=0.0)
    # digitigrade legs
    r_th = body_r * U(0.4, 0.6)
    toe = U(0.06, 0.12)
    for side, prefix in ((1, "l"), (-1, "r")):
        x = side * body_r * 0.65
        th = sk.add(f"{prefix}_thigh", hips, hips_pos + [x, -0.3 * body_r, 0], r_th, r_start=0.9 * r_th, sigma=0.04)
        sn = sk.add(f"{prefix}_shin", th, (x * 1.05, leg_h * 0.6, 0.12 * leg_h), 0.7 * r_th, sigma=0.04)
        ta = sk.add(f"{prefix}_tarsus", sn, (x * 1.05, leg_h * 0.25, -0.12 * leg_h), 0.45 * r_th, sigma=0.04)
        ft = sk.add(f"{prefix}_foot", ta, (x * 1.05, 0.4 * r_th + 0.005, -0.04 * leg_h), 0.4 * r_th, sigma=0.04)
        sk.add(f"{prefix}_toe", ft, (x * 1.05, 0.3 * r_th + 0.005, -0.04 * leg_h + toe), 0.3 * r_th, sigma=0.0)
    _tail(sk, rng, hips, hips_pos - bd * 0.5 * body_r, _dir(180, -rise + U(-15, 10)), U(0.4, 1.0),
          int(rng.integers(4, 11)), 0.8 * body_r, 0.12 * body_r, U(-4, 4), sigma=0.08)
    return sk


_BUILDERS = {"biped": _biped, "quadruped": _quadruped, "bird": _bird, "multileg": _multileg,
             "serpent": _serpent, "theropod": _theropod}


# ----------------------------------------------------------------------------- body field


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
    lo, hi = _bounds(cap_a, cap_b, cap_ra, cap_rb, ell_c, ell_ax, ell_r)
    h = float((hi - lo).max()) / resolution
    rmin = min_voxels * h
    cap_ra, cap_rb, ell_r = np.maximum(cap_ra, rmin), np.maximum(cap_rb, rmin), np.maximum(ell_r, rmin)
    blend = rng.uniform(0.4, 0.9)  # smooth-min width relative to each primitive's smallest radius
    prims = _primitives(cap_a, cap_b, cap_ra, cap_rb, ell_c, ell_ax, ell_r, blend)
    kmax = max(p[-1] for p in prims)
    lo, hi = _bounds(cap_a, cap_b, cap_ra, cap_rb, ell_c, ell_ax, ell_r)
    pad = kmax + 3 * h
    origin = lo - pad - h
    shape = np.ceil((hi + pad + h - origin) / h).astype(int) + 1
    field = _grid_field(prims, origin, h, shape, pad)
    at_joints = _point_field(prims, joints)
    if not (at_joints < -min(0.9 * min_voxels, 1.0) * h).all():
        return None
    mesh = _march(field, origin, h)
    if mesh is None:
        return None
    vertices, faces = mesh
    norm = fit_unit_box(vertices)
    vertices, joints = norm.apply(vertices), norm.apply(joints)
    if not _valid(vertices, faces, joints):
        return None
    names = list(sk.names)
    rig = Rig(names, joints, parents, np.ones(len(names), dtype=bool), None, {"kind": kind})
    return Shape(vertices, faces, joints.copy(), kind), rig


def _bounds(a, b, ra, rb, c, axes, radii):
    """Axis-aligned box (lo, hi) of all capsules and ellipsoids."""
    lo = np.minimum(a - ra[:, None], b - rb[:, None]).min(axis=0)
    hi = np.maximum(a + ra[:, None], b + rb[:, None]).max(axis=0)
    if len(c):
        ext = np.sqrt(((axes * radii[:, :, None]) ** 2).sum(axis=1))  # (E, 3) half extents
        lo = np.minimum(lo, (c - ext).min(axis=0))
        hi = np.maximum(hi, (c + ext).max(axis=0))
    return lo, hi


def _primitives(a, b, ra, rb, c, axes, radii, blend):
    """[("ell", centre, axes, radii, lo, hi, k) ...] + [("cap", a, b, ra, rb, lo, hi, k) ...]:
    ellipsoids first (the body), then the bone capsules in joint order."""
    prims = []
    for ci, ax, r in zip(c, axes, radii):
        ext = np.sqrt(((ax * r[:, None]) ** 2).sum(axis=0))
        prims.append(("ell", ci, ax, r, ci - ext, ci + ext, blend * float(r.min())))
    for ai, bi, rai, rbi in zip(a, b, ra, rb):
        lo = np.minimum(ai - rai, bi - rbi)
        hi = np.maximum(ai + rai, bi + rbi)
        prims.append(("cap", ai, bi, float(rai), float(rbi), lo, hi, blend * min(rai, rbi)))
    return prims


def _smin(a, b, k):
    """Polynomial smooth minimum of a and b with blend width k."""
    hh = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - hh * hh * (0.25 * k)


def _prim_distance(prim, x, y, z):
    """Signed distance (approximate for ellipsoids and tapered capsules) on broadcastable
    coordinate arrays x, y, z."""
    if prim[0] == "cap":
        _, a, b, ra, rb = prim[:5]
        ba = b - a
        px, py, pz = x - a[0], y - a[1], z - a[2]
        t = np.clip((px * ba[0] + py * ba[1] + pz * ba[2]) / max(float(ba @ ba), 1e-18), 0.0, 1.0)
        dx, dy, dz = px - t * ba[0], py - t * ba[1], pz - t * ba[2]
        return np.sqrt(dx * dx + dy * dy + dz * dz) - (ra + t * (rb - ra))
    _, c, ax, r = prim[:4]
    px, py, pz = x - c[0], y - c[1], z - c[2]
    k0 = 0.0
    k1 = 0.0
    for i in range(3):
        q = px * ax[i, 0] + py * ax[i, 1] + pz * ax[i, 2]
        k0 = k0 + (q / r[i]) ** 2
        k1 = k1 + (q / (r[i] * r[i])) ** 2
    k0, k1 = np.sqrt(k0), np.sqrt(k1)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = k0 * (k0 - 1.0) / k1
    return np.where(k1 > 1e-12, d, -float(r.min()))


def _grid_field(prims, origin, h, shape, pad):
    """The smooth union on the grid origin + h * index, each primitive evaluated only inside
    its box padded by `pad` (outside it is farther than pad, where the union is positive)."""
    field = np.full(tuple(shape), np.float32(pad + h), dtype=np.float32)
    axes = [origin[i] + h * np.arange(shape[i]) for i in range(3)]
    for prim in prims:
        lo, hi, k = prim[-3], prim[-2], prim[-1]
        i0 = np.maximum(np.floor((lo - pad - origin) / h).astype(int), 0)
        i1 = np.minimum(np.ceil((hi + pad - origin) / h).astype(int) + 1, shape)
        x = axes[0][i0[0]:i1[0], None, None].astype(np.float32)
        y = axes[1][None, i0[1]:i1[1], None].astype(np.float32)
        z = axes[2][None, None, i0[2]:i1[2]].astype(np.float32)
        d = _prim_distance(prim, x, y, z).astype(np.float32)
        block = (slice(i0[0], i1[0]), slice(i0[1], i1[1]), slice(i0[2], i1[2]))
        field[block] = _smin(field[block], d, np.float32(k))
    return field


def _point_field(prims, points):
    """The same smooth union (without the box cut) at points (M, 3), float64."""
    f = np.full(len(points), 1e9)
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    for prim in prims:
        f = _smin(f, _prim_distance(prim, x, y, z), prim[-1])
    return f


def _march(field, origin, h):
    """Marching cubes of the zero level, largest component, outward faces; None on failure."""
    from skimage.measure import marching_cubes

    eps = np.float32(0.02 * h)  # no grid value exactly on the level: no coincident vertices
    small = np.abs(field) < eps
    field[small] = np.where(field[small] < 0, -eps, eps)
    try:
        verts, faces, _, _ = marching_cubes(field, 0.0, spacing=(h, h, h))
    except (ValueError, RuntimeError):
        return None
    verts = verts.astype(np.float64) + origin
    faces = faces.astype(np.int64)
    if len(faces) == 0:
        return None
    # largest connected component (by faces), then drop unused vertices
    n = len(verts)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, comp = connected_components(g, directed=False)
    fcomp = comp[faces[:, 0]]
    keep = fcomp == np.bincount(fcomp).argmax()
    faces = faces[keep]
    used = np.unique(faces)
    remap = np.full(n, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    verts, faces = verts[used], remap[faces]
    if _signed_volume(verts, faces) < 0:
        faces = faces[:, ::-1].copy()
    return verts, faces


def _signed_volume(v, f) -> float:
    return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0)


def is_closed_manifold(faces: np.ndarray) -> bool:
    """True when every directed edge occurs exactly once and its reverse occurs too (closed,
    consistently oriented, every edge shared by exactly two faces)."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = int(f.max()) + 1
    code = e[:, 0] * n + e[:, 1]
    if len(np.unique(code)) != len(code):
        return False
    rev = np.sort(e[:, 1] * n + e[:, 0])
    return bool(np.array_equal(np.sort(code), rev))


def _valid(vertices, faces, joints) -> bool:
    """Closed oriented mesh containing every joint (winding number), joints apart."""
    import igl
    from scipy.spatial import cKDTree

    if not is_closed_manifold(faces):
        return False
    if len(cKDTree(joints).query_pairs(MIN_JOINT_GAP)):
        return False
    w = igl.fast_winding_number(np.ascontiguousarray(vertices), np.ascontiguousarray(faces), np.ascontiguousarray(joints))
    return bool((w > 0.5).all())
