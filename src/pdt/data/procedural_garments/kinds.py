"""The garment kinds (skirt, top, dress, trousers, sleeve): each draws its dimensions and builds
its panels, seams and openings on a Builder, returning the variant's name."""
from __future__ import annotations

import numpy as np

from pdt.data.procedural_garments.builder import (
    Builder, even, extend_tube, neck_profile, panel_pair, panel_positions, ring,
)


# ---------------------------------------------------------------------------------------------
# kinds


def _skirt(b: Builder, rng: np.random.Generator) -> str:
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
    ncols = even(half / b.edge, 8) + 1
    y = np.repeat(ys[:, None], ncols, axis=1)
    front, back = panel_positions(W, D, np.zeros(R + 1), (y, y), ncols)
    F, B = panel_pair(b, front, back, R + 1, None)
    H = ncols - 1
    b.seam(F[:, 0])
    b.seam(F[:, H])
    for P in (F, B):
        for j in _gore_columns(rng, H):
            b.seam(P[:, j])
    wb = int(rng.integers(1, 3))
    if R - wb > 1:
        b.seam(ring(F, B, R - wb), closed=True)
    i_hip = int(round(R * (y_w - 18 - y_hem) / length))
    if rng.random() < 0.35 and 1 <= i_hip < R - wb - 1:
        b.seam(ring(F, B, i_hip), closed=True)
    b.opening(ring(F, B, R))
    b.opening(ring(F, B, 0))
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


def _torso(b: Builder, rng: np.random.Generator, length: float, hem_flare: float, sleeve: str, waist_seam: bool):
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
    ncols = even(half / e, 10) + 1
    H = ncols - 1
    neck_w = rng.uniform(7, 11)
    jn = int(np.floor(H * np.arccos(min(0.95, neck_w / w_sh)) / np.pi))
    jn = int(np.clip(jn, 1, H // 2 - 2))
    prof = neck_profile(ncols, jn)
    drop_f, drop_b = rng.uniform(4, 15), rng.uniform(0.5, 4)
    y_f = y_hem + (y_sh - drop_f * prof[None, :] - y_hem) * t[:, None]
    y_b = y_hem + (y_sh - drop_b * prof[None, :] - y_hem) * t[:, None]
    neck = (jn, u**2, rng.uniform(1, 5), rng.uniform(0.5, 3))
    front, back = panel_positions(W, D, A, (y_f, y_b), ncols, neck)
    F, B = panel_pair(b, front, back, i_arm + 1, jn)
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
        b.seam(ring(F, B, int(rng.integers(1, 3))), closed=True)  # hem band
    if waist_seam:
        i_w = int(round(R * (y_waist - y_hem) / length))
        b.seam(ring(F, B, int(np.clip(i_w, 3, i_arm - 1))), closed=True)
    if rng.random() < 0.3 and R - i_arm >= 4:
        b.seam(B[int(rng.integers(i_arm + 1, R - 1)), :])  # back yoke, armhole to armhole
    b.opening(ring(F, B, 0))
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
        grid = extend_tube(b, loop, (side * np.cos(alpha), -np.sin(alpha), 0.0), length_s, end, (0.0, 0.0, 1.0))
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


def _top(b: Builder, rng: np.random.Generator) -> str:
    sleeve = str(rng.choice(["none", "short", "three-quarter", "long"], p=[0.2, 0.35, 0.15, 0.3]))
    _torso(b, rng, rng.uniform(48, 75), rng.uniform(-1, 4), sleeve, waist_seam=False)
    return {"none": "sleeveless"}.get(sleeve, f"{sleeve}-sleeves")


def _dress(b: Builder, rng: np.random.Generator) -> str:
    sleeve = str(rng.choice(["none", "short", "three-quarter", "long"], p=[0.45, 0.3, 0.1, 0.15]))
    _torso(b, rng, rng.uniform(85, 125), rng.uniform(0, 25), sleeve, waist_seam=rng.random() < 0.7)
    return {"none": "sleeveless"}.get(sleeve, f"{sleeve}-sleeves")


def _trousers(b: Builder, rng: np.random.Generator) -> str:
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
    ncols = even(half / e, 8) + 1
    H = ncols - 1
    y = np.repeat((y_c + rise * t)[:, None], ncols, axis=1)
    front, back = panel_positions(W, D, np.zeros(R + 1), (y, y), ncols)
    F, B = panel_pair(b, front, back, R + 1, None)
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
        grid = extend_tube(b, loop, (side * np.sin(beta), -np.cos(beta), 0.0), length, end, (0.0, 0.0, 1.0), side_gap=1.0)
        n = len(grid) - 1
        outer = int(np.flatnonzero(loop == (F[0, 0] if side < 0 else F[0, H]))[0])
        inner = int(np.flatnonzero(loop == bridge[k // 2])[0])
        b.seam(np.concatenate([F[R:0:-1, 0 if side < 0 else H], grid[:, outer]]))  # side seam
        b.seam(grid[:, inner])  # inseam
        if turn_up and n >= 4:
            b.seam(grid[n - 1], closed=True)
        b.opening(grid[n])
    wb = int(rng.integers(1, 3))
    b.seam(ring(F, B, R - wb), closed=True)  # waistband
    if rng.random() < 0.4 and R - wb >= 4:
        b.seam(B[int(rng.integers(2, R - wb - 1)), :])  # back yoke, side to side
    b.opening(ring(F, B, R))
    return style


def _sleeve(b: Builder, rng: np.random.Generator) -> str:
    e = b.edge
    r = rng.uniform(6, 10)
    L = even(2 * np.pi * r / e, 8)
    phi = 2 * np.pi * np.arange(L) / L
    squash = rng.uniform(0.7, 1.0)
    loop = b.add(np.stack([np.zeros(L), -r * np.cos(phi), squash * r * np.sin(phi)], axis=1))  # armpit first
    style = str(rng.choice(["short", "three-quarter", "long"]))
    length = {"short": rng.uniform(12, 25), "three-quarter": rng.uniform(35, 45), "long": rng.uniform(52, 62)}[style]
    end = {"short": rng.uniform(0.8, 1.05), "three-quarter": rng.uniform(0.6, 0.9), "long": rng.uniform(0.45, 0.8)}[style]
    alpha = np.deg2rad(rng.uniform(0, 50))
    grid = extend_tube(b, loop, (-np.cos(alpha), -np.sin(alpha), 0.0), length, end, (0.0, 0.0, 1.0))
    _sleeve_lines(b, rng, grid, loop_is_seam=False, two_piece=rng.random() < 0.3, cuff=rng.random() < 0.4, tip=L // 2)
    return style


BUILDERS = {"skirt": _skirt, "top": _top, "dress": _dress, "trousers": _trousers, "sleeve": _sleeve}
