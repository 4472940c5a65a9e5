"""The six character kinds: each builder draws random proportions and returns a Skeleton in its
rest pose (y up, facing +z, the character's left at +x). The walkers ("biped", "quadruped",
"theropod") are here, the fliers and crawlers ("bird", "multileg", "serpent") in
`pdt.data.characters.fliers_crawlers`; `BUILDERS` lists all six. See the package docstring for
what each kind contains."""
from __future__ import annotations

import math

import numpy as np

from pdt.data.characters.fliers_crawlers import bird as _bird
from pdt.data.characters.fliers_crawlers import multileg as _multileg
from pdt.data.characters.fliers_crawlers import serpent as _serpent
from pdt.data.characters.skeleton import Skeleton, curve, frame, head_extras, heading, tail


def _biped(rng) -> Skeleton:
    sk = Skeleton()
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
    neck_pts = curve(top, [heading(0, 90 - tilt)] * n_neck, [neck_len / n_neck] * n_neck)
    names = [f"neck_{i + 1}" for i in range(n_neck)] + ["head"]
    chain = sk.chain(names, chest, np.concatenate([[top], neck_pts]), [neck_r * 1.1] + [neck_r] * n_neck, sigma=0.08)
    head = chain[-1]
    hr = U(0.065, 0.1)
    hpos = neck_pts[-1]
    centre = hpos + hr * np.array([0, 0.85, 0.15])
    sk.ellipsoid(head, centre, (hr * U(0.8, 1.0), hr * U(1.0, 1.2), hr * U(0.9, 1.15)))
    sk.add("head_end", head, hpos + hr * np.array([0, 1.65, 0.15]), 0.4 * hr, r_start=0.5 * hr, sigma=0.0)
    head_extras(sk, rng, head, centre, hr, (0, 0, 1))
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
        hand_axes = frame(d, (0, 0, 1))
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
        tail(sk, rng, hips, (0, hips_y - 0.02, -0.6 * pelvis_r), heading(180, U(-60, 0)), U(0.15, 0.5),
              int(rng.integers(2, 7)), 0.5 * pelvis_r, 0.15 * pelvis_r, U(-10, 20))
    return sk


def _quadruped(rng) -> Skeleton:
    sk = Skeleton()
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
    neck_pts = curve(top, [heading(0, angle - 8 * i) for i in range(n_neck)], [neck_len / n_neck] * n_neck)
    names = [f"neck_{i + 1}" for i in range(n_neck)] + ["head"]
    radii = np.linspace(neck_r * 1.1, neck_r * 0.75, n_neck + 1)
    chain = sk.chain(names, chest, np.concatenate([[top], neck_pts]), radii, sigma=0.07)
    head = chain[-1]
    hpos = neck_pts[-1]
    hr = U(0.05, 0.09) * (0.7 + 0.5 * t)
    snout = U(1.2, 2.4) * hr
    fwd = heading(0, U(-45, -5))
    centre = hpos + fwd * 0.5 * snout
    sk.ellipsoid(head, centre, (hr * U(0.75, 1.0), hr * U(0.7, 0.95), 0.5 * snout + 0.6 * hr), frame(fwd))
    sk.add("head_end", head, hpos + fwd * (snout + 0.2 * hr), 0.45 * hr, r_start=0.7 * hr, sigma=0.0)
    head_extras(sk, rng, head, centre - fwd * 0.3 * snout, hr, fwd, p_ears=0.5, p_horns=0.25, p_jaw=0.3)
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
        tail(sk, rng, hips, pts[0] + [0, 0.1 * body_r, -0.5 * body_r], heading(180, U(-50, 30)),
              body_len * U(0.2, 1.0) * (1.4 if sprawl else 1.0), int(rng.integers(2, 9)),
              body_r * U(0.2, 0.45) * (1.5 if sprawl else 1.0), body_r * U(0.06, 0.15), U(-12, 12), sigma=0.12)
    return sk


def _theropod(rng) -> Skeleton:
    sk = Skeleton()
    U = rng.uniform
    t = U(0.8, 1.3)
    leg_h = U(0.35, 0.6)
    body_r = U(0.08, 0.13) * t
    body_len = U(0.25, 0.45)
    rise = U(0, 25)
    hips_pos = np.array([0, leg_h + 0.2 * body_r, 0])
    hips = sk.add("hips", -1, hips_pos, 0.6 * body_r, sigma=0.0)
    n_sp = int(rng.integers(2, 4))
    bd = heading(0, rise)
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
    neck_pts = curve(top, [heading(0, angle - 10 * i) for i in range(n_neck)], [neck_len / n_neck] * n_neck)
    chain = sk.chain([f"neck_{i + 1}" for i in range(n_neck)] + ["head"], chest, np.concatenate([[top], neck_pts]),
                     np.linspace(1.1 * neck_r, 0.8 * neck_r, n_neck + 1), sigma=0.07)
    head = chain[-1]
    hpos = neck_pts[-1]
    hr = U(0.045, 0.08) * t
    snout = U(1.5, 3.0) * hr
    fwd = heading(0, U(-30, 0))
    centre = hpos + fwd * 0.5 * snout
    sk.ellipsoid(head, centre, (hr * 0.8, hr * U(0.8, 1.0), 0.5 * snout + 0.6 * hr), frame(fwd))
    sk.add("head_end", head, hpos + fwd * (snout + 0.2 * hr), 0.4 * hr, r_start=0.7 * hr, sigma=0.0)
    head_extras(sk, rng, head, centre - fwd * 0.3 * snout, hr, fwd, p_ears=0.0, p_horns=0.2, p_jaw=0.6)
    # short arms
    arm = U(0.08, 0.3)
    r_a = body_r * U(0.18, 0.3)
    hand_end = rng.random() < 0.5
    for side, prefix in ((1, "l"), (-1, "r")):
        sh = top - bd * 0.1 * body_len + [side * 0.7 * body_r, -0.4 * body_r, 0]
        d1, d2 = heading(side * U(10, 40), U(-80, -40)), heading(side * U(0, 20), U(-30, 20))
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
    tail(sk, rng, hips, hips_pos - bd * 0.5 * body_r, heading(180, -rise + U(-15, 10)), U(0.4, 1.0),
          int(rng.integers(4, 11)), 0.8 * body_r, 0.12 * body_r, U(-4, 4), sigma=0.08)
    return sk


BUILDERS = {"biped": _biped, "quadruped": _quadruped, "bird": _bird, "multileg": _multileg,
             "serpent": _serpent, "theropod": _theropod}
