"""The body of a procedural character: a smooth union of tapered capsules and ellipsoids
evaluated on a grid, meshed by marching cubes, and the checks a draw must pass."""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

MIN_JOINT_GAP = 0.004  # unit box; the evaluation merges joints closer than 0.0025


def bounds(a, b, ra, rb, c, axes, radii):
    """Axis-aligned box (lo, hi) of all capsules and ellipsoids."""
    lo = np.minimum(a - ra[:, None], b - rb[:, None]).min(axis=0)
    hi = np.maximum(a + ra[:, None], b + rb[:, None]).max(axis=0)
    if len(c):
        ext = np.sqrt(((axes * radii[:, :, None]) ** 2).sum(axis=1))  # (E, 3) half extents
        lo = np.minimum(lo, (c - ext).min(axis=0))
        hi = np.maximum(hi, (c + ext).max(axis=0))
    return lo, hi


def primitives(a, b, ra, rb, c, axes, radii, blend):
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


def grid_field(prims, origin, h, shape, pad):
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


def point_field(prims, points):
    """The same smooth union (without the box cut) at points (M, 3), float64."""
    f = np.full(len(points), 1e9)
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    for prim in prims:
        f = _smin(f, _prim_distance(prim, x, y, z), prim[-1])
    return f


def march(field, origin, h):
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


def valid(vertices, faces, joints) -> bool:
    """Closed oriented mesh containing every joint (winding number), joints apart."""
    import igl
    from scipy.spatial import cKDTree

    if not is_closed_manifold(faces):
        return False
    if len(cKDTree(joints).query_pairs(MIN_JOINT_GAP)):
        return False
    w = igl.fast_winding_number(np.ascontiguousarray(vertices), np.ascontiguousarray(faces), np.ascontiguousarray(joints))
    return bool((w > 0.5).all())
