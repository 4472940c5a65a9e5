"""The skeleton of a procedural character: joints in a rest layout with capsule radii and pose
noise, ellipsoids attached to joints, forward kinematics, and the small vector helpers the kinds
use (rotation vectors, frames, headings, curves, heads and tails)."""
from __future__ import annotations

import math

import numpy as np


class Skeleton:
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
        axes = frame(b - a, side_hint)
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
            q = rotation(self.bend[j] + rng.normal(size=3) * self.sigma[j])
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


def rotation(v: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of the rotation vector v (Rodrigues)."""
    theta = float(np.linalg.norm(v))
    if theta < 1e-12:
        return np.eye(3)
    k = v / theta
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(theta) * kx + (1 - math.cos(theta)) * (kx @ kx)


def frame(direction, side_hint=(1.0, 0.0, 0.0)) -> np.ndarray:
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


def heading(yaw_deg, pitch_deg):
    """Unit vector: yaw about +y from +z toward +x, pitch up from the horizontal (degrees)."""
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    return np.array([math.cos(pitch) * math.sin(yaw), math.sin(pitch), math.cos(pitch) * math.cos(yaw)])


def curve(start, directions, lengths):
    """Points start + cumulative sum of unit directions * lengths: (len(lengths), 3)."""
    steps = np.asarray(directions, float) * np.asarray(lengths, float)[:, None]
    return np.asarray(start, float) + np.cumsum(steps, axis=0)


def head_extras(sk, rng, head, centre, hr, forward, p_ears=0.35, p_horns=0.15, p_jaw=0.25):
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


def tail(sk, rng, parent, start, direction, length, count, r0, r1, curl, sigma=0.15, names=None):
    """A tail chain of `count` joints from `start` (the first joint) along `direction`,
    curling by `curl` degrees per segment in the vertical plane."""
    d0 = np.asarray(direction, float)
    d0 = d0 / np.linalg.norm(d0)
    yaw = math.degrees(math.atan2(d0[0], d0[2]))
    pitch = math.degrees(math.asin(np.clip(d0[1], -1, 1)))
    seg = length / max(count - 1, 1)
    pts = [np.asarray(start, float)]
    for i in range(1, count):
        pts.append(pts[-1] + seg * heading(yaw, pitch + curl * i))
    radii = np.linspace(r0, r1, count)
    names = names or [f"tail_{i + 1}" for i in range(count)]
    return sk.chain(names, parent, pts, radii, sigma=sigma)

