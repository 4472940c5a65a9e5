"""Two few-joint character kinds, for rigs of 3 to 17 joints (fish, rays, slimes, crabs and the
small game enemies of real character packs), which the six main kinds (11 to 50 joints) never show.
They are drawn only on request (`characters(kinds=FEW_JOINT_KINDS)`, or `data.source=critters`), so
the default mix of kinds and every seeded set drawn from it stay as they were.

  "swimmer"  a fat body along z (a fish) or a wide flat one (a ray): a 3-6 joint spine, a tail
             fin joint, and a pair of side fins (with or without end joints) on most;
  "blob"     a round body (a slime or an enemy): a root, 0-2 spine joints, a head, sometimes a
             head end, and 0-2 pairs of stubby legs and 0-1 pair of arms of two joints each.
"""
from __future__ import annotations

import numpy as np

from pdt.data.characters.skeleton import Skeleton, frame

FEW_JOINT_KINDS = ("swimmer", "blob")


def _swimmer(rng) -> Skeleton:
    sk = Skeleton()
    U = rng.uniform
    ray = rng.random() < 0.25
    n = int(rng.integers(2, 6))  # spine joints: n + 1 from head to tail root
    length = U(0.55, 0.8)
    height = U(0.05, 0.09) if ray else U(0.12, 0.25)
    width = U(0.3, 0.5) if ray else height * U(0.5, 0.9)
    y = height + 0.02
    z = np.linspace(0.5 * length, -0.5 * length, n + 1)
    k = int(rng.integers(0, n))  # the root joint along the spine
    root = sk.add("hips", -1, (0, y, z[k]), 0.4 * height, sigma=0.0)
    sk.ellipsoid(root, (0, y, 0), (width, height, 0.55 * length), frame((0, 0, 1)))
    fwd = sk.chain([f"spine_{i + 1}" for i in range(k)], root, [(0, y, zz) for zz in z[:k][::-1]],
                   [0.3 * height] * k, sigma=0.05)
    back = sk.chain([f"tail_{i + 1}" for i in range(n - k)], root, [(0, y, zz) for zz in z[k + 1:]],
                    np.linspace(0.3 * height, 0.15 * height, n - k), sigma=0.12)
    last = back[-1] if back else root
    fin_z = z[-1] - U(0.08, 0.16)
    fin = sk.add("tail_fin", last, (0, y, fin_z), 0.1 * height, sigma=0.1)
    sk.ellipsoid(fin, (0, y, fin_z - 0.03), (0.012, U(0.6, 1.2) * height + 0.04, U(0.05, 0.09)))
    if fwd and rng.random() < 0.5:
        sk.add("head_end", fwd[-1], (0, y, 0.5 * length + U(0.03, 0.08)), 0.2 * height, sigma=0.0)
    if rng.random() < 0.75:
        with_ends = rng.random() < 0.5
        span = (0.8 if ray else 0.6) * width + U(0.04, 0.1)
        zf = z[k] + U(-0.05, 0.1)
        for side, sx in (("l", 1.0), ("r", -1.0)):
            a = sk.add(f"{side}_fin", root, (sx * 0.5 * width, y - 0.3 * height, zf), 0.15 * height, sigma=0.1)
            tip = np.array([sx * span, y - 0.45 * height, zf - U(0.03, 0.1)])
            sk.ellipsoid(a, 0.5 * (tip + sk.pos[a]), (0.5 * (span - 0.5 * width) + 0.03, 0.012, U(0.04, 0.07)))
            if with_ends:
                sk.add(f"{side}_fin_end", a, tip, 0.1 * height, sigma=0.0)
    return sk


def _blob(rng) -> Skeleton:
    sk = Skeleton()
    U = rng.uniform
    r = U(0.18, 0.3)
    legs = int(rng.choice([0, 1, 2], p=[0.4, 0.35, 0.25]))
    leg_len = U(0.08, 0.16) if legs else 0.0
    y0 = leg_len + r * U(0.85, 1.0)
    root = sk.add("hips", -1, (0, y0, 0), 0.4 * r, sigma=0.0)
    sk.ellipsoid(root, (0, y0, 0), (r * U(0.9, 1.3), r * U(0.7, 1.0), r * U(0.9, 1.2)))
    n_sp = int(rng.integers(0, 3))
    top = y0 + r * U(0.5, 0.9)
    ids = sk.chain([f"spine_{i + 1}" for i in range(n_sp)], root,
                   [(0, y0 + (top - y0) * (i + 1) / (n_sp + 1), 0) for i in range(n_sp)], [0.35 * r] * n_sp,
                   sigma=0.05)
    head = sk.add("head", ids[-1] if ids else root, (0, top, 0.05 * r), 0.35 * r, sigma=0.06)
    hr = r * U(0.4, 0.8)
    sk.ellipsoid(head, (0, top + 0.4 * hr, 0.1 * r), (hr, hr * U(0.8, 1.1), hr))
    if rng.random() < 0.5:
        sk.add("head_end", head, (0, top + 1.2 * hr, 0.1 * r), 0.25 * hr, sigma=0.0)
    limb_r = r * U(0.12, 0.2)
    for i in range(legs):
        z = 0.0 if legs == 1 else (0.45 * r if i == 0 else -0.45 * r)
        for side, sx in (("l", 1.0), ("r", -1.0)):
            a = sk.add(f"{side}_leg_{i + 1}", root, (sx * 0.5 * r, y0 - 0.6 * r, z), limb_r, sigma=0.06)
            sk.add(f"{side}_foot_{i + 1}", a, (sx * 0.6 * r, max(y0 - 0.6 * r - leg_len, limb_r), z + 0.05 * r),
                   limb_r, sigma=0.0)
    if rng.random() < 0.4:
        arm = U(0.12, 0.22)
        for side, sx in (("l", 1.0), ("r", -1.0)):
            a = sk.add(f"{side}_arm", root, (sx * 0.85 * r, y0 + 0.1 * r, 0), limb_r, sigma=0.08)
            sk.add(f"{side}_hand", a, (sx * (0.85 * r + arm), y0 - 0.1 * r, 0.05), 0.8 * limb_r, sigma=0.0)
    return sk


FEW_JOINT_BUILDERS = {"swimmer": _swimmer, "blob": _blob}
