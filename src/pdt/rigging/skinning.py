"""Skin weights for a rig (bone heat or inverse distance, visibility by winding numbers) and
linear blend skinning; the weight convention is described in `pdt.rigging.bones`."""

from __future__ import annotations

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.proxy import decimated_proxy as _proxy
from pdt.rigging.rig import Rig
from pdt.rigging.bones import check_number, check_rig_mesh, inside_mesh


def _closest_on_segments(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """points (N, 3), segments a, b (N, 3) paired row by row -> closest points (N, 3), distances (N,)."""
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    t = np.einsum("ij,ij->i", points - a, ab) / np.where(den > 0, den, 1.0)
    t = np.clip(np.where(den > 0, t, 0.0), 0.0, 1.0)
    c = a + t[:, None] * ab
    return c, np.linalg.norm(points - c, axis=1)


def _nearest_bones(points: np.ndarray, a: np.ndarray, b: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k nearest of B segments to each of N points: indices (N, k) and distances (N, k), nearest first."""
    n, nb = len(points), len(a)
    k = min(k, nb)
    idx = np.empty((n, k), dtype=np.int64)
    dist = np.empty((n, k))
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    safe = np.where(den > 0, den, 1.0)
    step = max(1, 2_000_000 // max(nb, 1))
    for s in range(0, n, step):
        p = points[s:s + step]
        ap = p[:, None, :] - a[None]  # (n, B, 3)
        t = np.clip(np.where(den > 0, np.einsum("nbi,bi->nb", ap, ab) / safe, 0.0), 0.0, 1.0)
        d = np.linalg.norm(ap - t[..., None] * ab[None], axis=2)
        if k < nb:
            part = np.argpartition(d, k - 1, axis=1)[:, :k]
        else:
            part = np.broadcast_to(np.arange(nb), d.shape)
        dp = np.take_along_axis(d, part, axis=1)
        order = np.argsort(dp, axis=1, kind="stable")
        idx[s:s + step] = np.take_along_axis(part, order, axis=1)
        dist[s:s + step] = np.take_along_axis(dp, order, axis=1)
    return idx, dist


def _visible(vertices, faces, points, targets, samples: int) -> np.ndarray:
    """(N,) bool: the segment points[i] -> targets[i] stays inside the body at `samples` interior
    points (t = 1/(samples+1) .. samples/(samples+1); the end points sit on the surface / on the bone
    and are not tested)."""
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=bool)
    t = np.arange(1, samples + 1) / (samples + 1)
    q = points[:, None, :] + t[None, :, None] * (targets - points)[:, None, :]
    ok = inside_mesh(vertices, faces, q.reshape(-1, 3)).reshape(n, samples)
    return ok.all(axis=1)


# ----------------------------------------------------------------------------- skin weights


def _laplacian_and_mass(v: np.ndarray, f: np.ndarray):
    """(-L, m): the cotangent stiffness matrix (symmetric positive semi-definite) and barycentric
    lumped masses (area / 3 per incident triangle).

    Degenerate triangles (2 * area <= 1e-8 * sum of squared edge lengths: zero-area caps, needles,
    collinear or repeated vertices) are left out of the stiffness matrix instead of producing
    infinite cotangents; every other triangle keeps its exact cotangents (negative ones included,
    so slivers keep the right Dirichlet energy), and each triangle's contribution is positive
    semi-definite. Works face by face, so non-manifold and multi-component meshes are fine."""
    from scipy.sparse import coo_matrix

    nv = len(v)
    tri = v[f]
    twice_area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    sq = sum(np.einsum("ij,ij->i", tri[:, (k + 1) % 3] - tri[:, k], tri[:, (k + 1) % 3] - tri[:, k]) for k in range(3))
    good = twice_area > 1e-8 * sq
    fg, tg, ag = f[good], tri[good], twice_area[good]
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j, l = k, (k + 1) % 3, (k + 2) % 3
        w = 0.5 * np.einsum("ij,ij->i", tg[:, j] - tg[:, i], tg[:, l] - tg[:, i]) / ag  # cot(angle at i) / 2
        a, b = fg[:, j], fg[:, l]
        rows += [a, b, a, b]
        cols += [b, a, a, b]
        vals += [-w, -w, w, w]
    K = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(nv, nv)).tocsc()
    m = np.bincount(f.ravel(), weights=np.repeat(twice_area / 6.0, 3), minlength=nv)
    pos = m[m > 0]
    m = np.maximum(m, 1e-8 * (pos.mean() if len(pos) else 1.0))
    return K, m


def _bone_weights_direct(v, f, a, b, method, heat_constant, vis_samples, n_candidates):
    """(N, B) per-bone weights for the vertices of a mesh whose vertices all lie on faces."""
    from scipy.sparse.linalg import splu
    from scipy.sparse import diags

    n, nb = len(v), len(a)
    diag = float(np.linalg.norm(np.ptp(np.vstack([v, a, b]), axis=0)))
    eps = 1e-6 * max(diag, 1e-12)
    cand, cdist = _nearest_bones(v, a, b, n_candidates)
    k = cand.shape[1]
    vis = np.zeros((n, k), dtype=bool)
    if method == "distance":
        for r in range(k):
            c, _ = _closest_on_segments(v, a[cand[:, r]], b[cand[:, r]])
            vis[:, r] = _visible(v, f, v, c, vis_samples)
    else:  # heat: only as far down the candidate list as the nearest visible bone (plus exact ties)
        found = np.full(n, np.inf)
        for r in range(k):
            test = np.flatnonzero(~np.isfinite(found) | (cdist[:, r] <= found * (1 + 1e-4) + 1e-12 * diag))
            if len(test) == 0:
                break
            c, _ = _closest_on_segments(v[test], a[cand[test, r]], b[cand[test, r]])
            ok = _visible(v, f, v[test], c, vis_samples)
            vis[test, r] = ok
            newly = test[ok & ~np.isfinite(found[test])]
            found[newly] = cdist[newly, r]
    none = ~vis.any(axis=1)
    vis[none, 0] = True  # fallback: the nearest bone, visible or not
    if method == "heat":
        # nearest visible bone (ties within 1e-4 relative share the heat source equally)
        dstar = np.where(vis, cdist, np.inf).min(axis=1)
        sel = vis & (cdist <= dstar[:, None] * (1 + 1e-4) + 1e-12 * diag)
    else:
        sel = vis
    rows = np.repeat(np.arange(n), k)[sel.ravel()]
    bones = cand.ravel()[sel.ravel()]
    if method == "distance":
        inv = 1.0 / np.maximum(cdist, eps) ** 2
        val = inv.ravel()[sel.ravel()]
        out = np.zeros((n, nb))
        np.add.at(out, (rows, bones), val)
        return out / out.sum(axis=1, keepdims=True)

    share = 1.0 / sel.sum(axis=1)
    P = np.zeros((n, nb))
    np.add.at(P, (rows, bones), share[rows])
    h = heat_constant / np.maximum(dstar, eps) ** 2
    K, m = _laplacian_and_mass(v, f)
    mh = m * h
    A = (K + diags(mh)).tocsc()
    lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    W = lu.solve(mh[:, None] * P)
    W = np.clip(np.nan_to_num(W), 0.0, None)
    s = W.sum(axis=1, keepdims=True)
    bad = s[:, 0] <= 0
    W[bad] = P[bad]
    s[bad] = 1.0
    return W / s


def _bone_weights(v, f, a, b, method, heat_constant, vis_samples, n_candidates, max_vertices):
    """Per-bone weights; meshes above max_vertices go through a decimated proxy and barycentric transfer."""
    if len(v) <= max_vertices:
        return _bone_weights_direct(v, f, a, b, method, heat_constant, vis_samples, n_candidates)
    import igl

    from pdt.geometry.proximity import SurfaceQuery

    pv, pf = _proxy(v, f, max_vertices)
    if len(pf) == 0:
        return _bone_weights_direct(v, f, a, b, method, heat_constant, vis_samples, n_candidates)
    pv_used = np.zeros(len(pv), dtype=bool)
    pv_used[pf.ravel()] = True
    Wp = np.zeros((len(pv), len(a)))
    keep = np.flatnonzero(pv_used)
    remap = np.full(len(pv), -1, dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    Wp[keep] = _bone_weights_direct(pv[keep], remap[pf], a, b, method, heat_constant, vis_samples, n_candidates)
    proxy = SurfaceQuery(pv, pf)
    out = np.empty((len(v), len(a)))
    step = 200_000
    for s in range(0, len(v), step):
        q = v[s:s + step]
        cp, _, fi = proxy.closest(q)
        tri = pf[fi]
        bc = np.asarray(igl.barycentric_coordinates(np.ascontiguousarray(cp), np.ascontiguousarray(pv[tri[:, 0]]),
                                                    np.ascontiguousarray(pv[tri[:, 1]]),
                                                    np.ascontiguousarray(pv[tri[:, 2]])))
        bc = np.clip(np.nan_to_num(bc, nan=1.0 / 3.0), 0.0, None)
        bc /= np.maximum(bc.sum(axis=1, keepdims=True), 1e-300)
        out[s:s + step] = np.einsum("nk,nkb->nb", bc, Wp[tri])
    return out


def _keep_local(Wb: np.ndarray, bones: np.ndarray) -> np.ndarray:
    """Per-bone weights (N, B) restricted to each vertex's dominant bone and the bones that share a
    joint with it, rows renormalised. Heat diffuses over the whole surface, so without this a
    shoulder bone keeps small weights on the torso and the head, and posing the arm moves the head."""
    nb = len(bones)
    if nb <= 1:
        return Wb
    share = np.zeros((nb, nb), dtype=bool)
    for k in range(2):
        for m in range(2):
            share |= bones[:, k][:, None] == bones[:, m][None, :]
    keep = share[np.argmax(Wb, axis=1)]
    out = np.where(keep, Wb, 0.0)
    s = out.sum(axis=1, keepdims=True)
    return np.where(s > 0, out / np.where(s > 0, s, 1.0), Wb)


def skin_weights(vertices, faces, rig: Rig, method: str = "heat", *, max_vertices: int = 50_000,
                 heat_constant: float = 1.0, min_weight: float = 1e-4, visibility_samples: int = 8,
                 candidates: int = 6, local: bool = True) -> np.ndarray:
    """(V, J) float64 skin weights, non-negative, rows summing to 1.

    method "heat" (Pinocchio's bone heat): for every bone b solve (-L + M H) w_b = M H p_b, i.e.
    (-M^-1 L + H) w_b = H p_b, with L the cotangent Laplacian (degenerate triangles left out), M the
    lumped barycentric mass matrix, H_ii = heat_constant / d_i^2, d_i the distance from vertex i to
    its nearest *visible* bone and p_b(i) = 1 where that bone is b (bones tied within 1e-4 share it).
    A bone is visible from a vertex when the segment to its closest point on the bone stays inside
    the body (`visibility_samples` winding-number tests); only the `candidates` nearest bones are
    tried, and a vertex that sees none of them uses its nearest bone (so every vertex carries a heat
    source: disconnected parts and parts with no bone inside still get weights). The matrix is
    factorised once (SuperLU) and solved for all bones.
    method "distance": inverse squared distance to each visible candidate bone, normalised (the
    nearest bone alone when none is visible); a baseline for comparison.

    Bone weights then go to the bone's parent joint (module docstring): leaf joints get 0 and a
    one-joint rig gives all weight to the root. Vertices at exactly the same position are solved as
    one (seams of exported meshes); vertices on no face get their nearest bone outright; faces with
    a repeated index are ignored. Meshes with more than `max_vertices` face vertices are solved on a
    decimated proxy (libigl shortest-edge collapse to ~2 * max_vertices faces, see `_proxy`) and
    transferred by barycentric interpolation at the closest proxy point. With `local` (the default)
    a vertex keeps weight only from its dominant bone and the bones that share a joint with it
    (`_keep_local`), so no bone reaches across the body to the head or the other limbs. Finally
    weights below `min_weight` are zeroed and rows renormalised.
    The rig is not modified (set rig.weights / rig.deforming yourself).
    """
    if method not in ("heat", "distance"):
        raise PdtError(f"skin weight method must be 'heat' or 'distance', got {method!r}")
    if not isinstance(rig, Rig):
        raise PdtError("skin_weights needs a Rig")
    v, f = check_rig_mesh(vertices, faces, need_faces=False)
    nj = len(rig.joints)
    if nj == 0:
        raise PdtError("skin_weights: the rig has no joints")
    rig.validate_tree()
    for name, val, lo in (("max_vertices", max_vertices, 4), ("visibility_samples", visibility_samples, 1),
                          ("candidates", candidates, 1)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < lo:
            raise PdtError(f"skin_weights: {name} must be an integer >= {lo}, got {val!r}")
    heat_constant = check_number(heat_constant, "skin_weights: heat_constant")
    min_weight = check_number(min_weight, "skin_weights: min_weight")
    if not heat_constant > 0:
        raise PdtError(f"skin_weights: heat_constant must be > 0, got {heat_constant!r}")
    if not 0 <= min_weight < 1:
        raise PdtError(f"skin_weights: min_weight must be in [0, 1), got {min_weight!r}")
    nv = len(v)
    if nj == 1:
        return np.ones((nv, 1))

    bones = rig.bones
    a, b = rig.joints[bones[:, 0]], rig.joints[bones[:, 1]]
    # exact duplicates (UV / normal seams of exported meshes) become one vertex, so that heat flows
    # across seams and both copies get the same weights; faces with a repeated index are dropped
    from pdt.geometry.weld import weld

    uv, uf, inv = weld(v, f, tol_rel=0.0)
    nu = len(uv)
    used = np.zeros(nu, dtype=bool)
    used[uf.ravel()] = True
    Wb = np.zeros((nu, len(bones)))
    iso = np.flatnonzero(~used)
    if len(iso):
        near, _ = _nearest_bones(uv[iso], a, b, 1)
        Wb[iso, near[:, 0]] = 1.0
    idx = np.flatnonzero(used)
    if len(idx):
        remap = np.full(nu, -1, dtype=np.int64)
        remap[idx] = np.arange(len(idx))
        Wb[idx] = _bone_weights(uv[idx], remap[uf], a, b, method, float(heat_constant), int(visibility_samples),
                                int(candidates), int(max_vertices))
    if local:
        Wb = _keep_local(Wb, bones)
    Wb = Wb[inv]
    W = np.zeros((nv, nj))
    for k, parent in enumerate(bones[:, 0]):
        W[:, parent] += Wb[:, k]
    W[W < min_weight] = 0.0
    s = W.sum(axis=1, keepdims=True)
    empty = s[:, 0] <= 0
    if empty.any():  # cannot happen for min_weight < 1 / bones; kept as a guard
        W[empty, bones[np.argmax(Wb[empty], axis=1), 0]] = 1.0
        s[empty] = 1.0
    return W / s


# ----------------------------------------------------------------------------- posing


def _world_transforms(rig: Rig, rotations: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint affine maps x -> A x + t: each joint's rotation about its rest position, composed
    after its parent's map (parents first)."""
    nj = len(rig.joints)
    local = np.tile(np.eye(3), (nj, 1, 1))
    for key, R in (rotations or {}).items():
        if isinstance(key, bool) or not isinstance(key, (int, np.integer)) or not 0 <= int(key) < nj:
            raise PdtError(f"rotation key {key!r} is not a joint index in [0, {nj})")
        R = np.asarray(R, dtype=np.float64)
        if R.shape != (3, 3) or not np.isfinite(R).all():
            raise PdtError(f"rotation for joint {key} must be a finite 3x3 matrix, got shape {R.shape}")
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) <= 0:
            raise PdtError(f"rotation for joint {key} is not a proper rotation matrix")
        local[int(key)] = R
    rig.validate_tree()
    depth = np.zeros(nj, dtype=np.int64)
    for j in range(nj):
        k = j
        while rig.parents[k] >= 0:
            depth[j] += 1
            k = rig.parents[k]
    A = np.zeros((nj, 3, 3))
    t = np.zeros((nj, 3))
    for j in np.argsort(depth, kind="stable"):
        pj = rig.joints[j]
        Rl, tl = local[j], pj - local[j] @ pj
        par = rig.parents[j]
        if par < 0:
            A[j], t[j] = Rl, tl
        else:
            A[j], t[j] = A[par] @ Rl, A[par] @ tl + t[par]
    return A, t


def linear_blend_skinning(vertices, rig: Rig, weights=None, rotations: dict | None = None) -> np.ndarray:
    """Pose the rest-pose mesh: (V, 3) sum_j w_ij (A_j x_i + t_j).

    rotations maps a joint index to a 3x3 rotation about that joint's rest position, expressed in
    world (rest) coordinates; a joint's map is its own rotation followed by its parent's map, so
    rotating a joint carries its whole subtree. weights (V, J) defaults to rig.weights.
    """
    v, _ = check_rig_mesh(vertices, None, need_faces=False)
    if not isinstance(rig, Rig):
        raise PdtError("linear_blend_skinning needs a Rig")
    w = rig.weights if weights is None else weights
    if w is None:
        raise PdtError("linear_blend_skinning: no skin weights given and the rig has none")
    w = np.asarray(w, dtype=np.float64)
    if w.shape != (len(v), len(rig.joints)):
        raise PdtError(f"skin weights must have shape {(len(v), len(rig.joints))}, got {w.shape}")
    if not np.isfinite(w).all():
        raise PdtError("skin weights contain NaN or infinite values")
    A, t = _world_transforms(rig, rotations)
    out = np.zeros_like(v)
    for j in np.flatnonzero(np.abs(w).sum(axis=0) > 0):
        out += w[:, j:j + 1] * (v @ A[j].T + t[j])
    return out
