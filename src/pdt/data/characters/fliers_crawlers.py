"""Three of the six character kinds, the fliers and the crawlers: "bird", "multileg" (insects and
spiders) and "serpent". Each builder draws random proportions and returns a Skeleton in its rest
pose (y up, facing +z, the character's left at +x); `pdt.data.characters.kinds.BUILDERS` lists all
six. See the package docstring for what each kind contains."""
from __future__ import annotations

import math

import numpy as np

from pdt.data.characters.skeleton import Skeleton, curve, frame, heading

__all__ = ["bird", "multileg", "serpent"]


def bird(rng) -> Skeleton:
    sk = Skeleton()
    U = rng.uniform
    t = U(0.8, 1.25)
    body_len = U(0.3, 0.55)
    body_r = U(0.12, 0.19) * t
    wader = rng.random() < 0.25
    leg_h = U(0.5, 0.9) if wader else U(0.15, 0.35)
    tilt = U(10, 45)
    body_dir = heading(0, tilt)
    hips_pos = np.array([0, leg_h + 0.6 * body_r, -0.2 * body_len])
    hips = sk.add("hips", -1, hips_pos, 0.5 * body_r, sigma=0.0)
    n_sp = int(rng.integers(1, 3))
    pts = [hips_pos + body_dir * body_len * i / (n_sp + 1) for i in range(n_sp + 2)]
    ids = [hips]
    for i in range(1, n_sp + 1):
        ids.append(sk.add(f"spine_{i}", ids[-1], pts[i], 0.55 * body_r, sigma=0.03))
    sk.ellipsoid(hips, hips_pos + body_dir * 0.45 * body_len,
                 (body_r * U(0.8, 1.0), body_r, 0.5 * body_len + 0.65 * body_r), frame(body_dir))
    chest = ids[-1]
    top = pts[-1]
    # neck: up, then forward (S-curve for long necks)
    long_neck = rng.random() < 0.3
    n_neck = int(rng.integers(3, 6)) if long_neck else int(rng.integers(2, 4))
    neck_len = U(0.4, 0.8) if long_neck else U(0.12, 0.3)
    neck_r = body_r * U(0.3, 0.5)
    pitches = np.linspace(U(60, 95), U(-10, 40), n_neck)
    neck_pts = curve(top, [heading(0, p) for p in pitches], [neck_len / n_neck] * n_neck)
    names = [f"neck_{i + 1}" for i in range(n_neck)] + ["head"]
    chain = sk.chain(names, chest, np.concatenate([[top], neck_pts]), np.linspace(neck_r * 1.2, neck_r * 0.8, n_neck + 1), sigma=0.08)
    head = chain[-1]
    hpos = neck_pts[-1]
    hr = max(U(0.045, 0.08), neck_r * 0.9)
    fwd = heading(0, U(-35, 5))
    centre = hpos + fwd * 0.4 * hr + [0, 0.2 * hr, 0]
    sk.ellipsoid(head, centre, (hr * 0.85, hr * 0.9, hr * 1.15), frame(fwd))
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
            d = heading(side * (90 + sweep), lift)
            p1 = sh + d * 0.3 * span
            p2 = p1 + heading(side * (90 + sweep * 0.5), lift * 0.5) * 0.3 * span
            p3 = p2 + heading(side * (95 + sweep), lift * 0.3) * 0.4 * span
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
    tdir = heading(180, -tilt + U(-15, 20))
    tpts = [hips_pos - body_dir * (0.3 * body_r) + tdir * 0.5 * body_r * i for i in range(n_tail)]
    tails = sk.chain([f"tail_{i + 1}" for i in range(n_tail)], hips, tpts, [0.35 * body_r] * n_tail, sigma=0.06)
    tl = U(0.08, 0.25)
    sk.ellipsoid(tails[-1], tpts[-1] + tdir * 0.5 * tl, (U(0.05, 0.12), thick, 0.5 * tl + 0.02), frame(tdir, (1, 0, 0)))
    return sk


def multileg(rng) -> Skeleton:
    sk = Skeleton()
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
            sk.add(f"{prefix}_{name}_end", a, base + length * heading(side * U(10, 35), pitch), 0.12 * hr, sigma=0.0)
    # abdomen
    n_ab = int(rng.integers(1, 4))
    ab_r = U(1.0, 1.8) * tw if spider else U(0.8, 1.4) * tw
    ab_len = U(1.5, 3.0) * tl if spider else U(1.8, 3.5) * tl
    ab_dir = heading(180, U(5, 30) if spider else U(-10, 10))
    start = np.array([0, h0, -0.85 * tl])
    ab_pts = [start + ab_dir * ab_len * i / n_ab for i in range(n_ab)]
    ab = sk.chain([f"abdomen_{i + 1}" for i in range(n_ab)], thorax, ab_pts, [0.6 * ab_r] * n_ab, sigma=0.05)
    for i, j in enumerate(ab):
        seg = ab_len / n_ab
        c = start + ab_dir * (seg * (i + 0.5))
        taper = 1.0 - 0.35 * (i / max(n_ab - 1, 1)) * (n_ab > 1)
        sk.ellipsoid(j, c, (ab_r * taper, ab_r * U(0.75, 0.95) * taper, 0.5 * seg + 0.5 * ab_r * taper), frame(ab_dir))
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


def serpent(rng) -> Skeleton:
    sk = Skeleton()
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
        pos.append(pos[-1] + total / n * heading(yaw, pitch))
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
    sk.ellipsoid(head, hpos + 0.55 * hd, (hr, hr * U(0.6, 0.85), 0.55 * np.linalg.norm(hd) + 0.5 * hr), frame(hd))
    if rng.random() < 0.3:
        jaw = sk.add("jaw", head, hpos + [0, -0.3 * hr, 0.1 * np.linalg.norm(hd)], 0.4 * hr, sigma=0.05)
        sk.add("jaw_end", jaw, hpos + 0.9 * hd + [0, -0.35 * hr, 0], 0.3 * hr, sigma=0.0)
    # backward: tail
    back = list(range(hip_k - 1, -1, -1))
    sk.chain([f"tail_{i + 1}" for i in range(len(back))], hips, pos[back], radius[back], sigma=0.05)
    return sk
