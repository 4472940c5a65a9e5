"""From predicted joints to an animatable skeleton: the bone tree (skinning is in `pdt.rigging.skinning`).

PDT predicts joints as an unordered point set inside a character mesh (paper 5.2). This module

* `connect_joints` links them into a bone tree: the minimum spanning tree of the complete graph on
  the joints, each edge costing its length times (1 + outside_penalty * the fraction of the segment
  that lies outside the body), "outside" meaning |generalised winding number| < 0.5 at points
  sampled along the segment (so open, multi-part and even inside-out meshes work). The root is the
  centre of the tree (see `connect_joints`), and joints are renumbered in breadth-first order.
* `pdt.rigging.skinning.skin_weights` computes (V, J) skin weights with Pinocchio's bone heat (Baran & Popovic 2007) or a
  plain inverse-distance rule, with visibility tested by winding numbers.
* `pdt.rigging.skinning.linear_blend_skinning` poses the mesh from per-joint rotations (used to check a rig deforms
  sensibly).

Weight convention: the bone from parent joint p to child joint c is driven by p. Each bone's heat
weight goes to its parent joint, so rotating joint p in a glTF / linear-blend-skinning viewer turns
the segment p -> c (and, through the hierarchy, everything below c). Leaf joints drive no bone and
get zero weight; a single-joint rig gives every vertex weight 1 on its root.
"""

from __future__ import annotations

import numpy as np

from pdt.errors import PdtError
from pdt.rigging.rig import Rig

ROOT_RULE = ("pelvis: the branch joint from which two legs leave (neighbour subtrees of at most a quarter of "
             "the joints that reach within 15% of the height of the floor (the 5th percentile of vertex heights, y up)); of several such joints those "
             "whose two longest legs drop within 85% of the longest pair, then the one farthest from the highest "
             "joint (the head end of a quadruped); without one, the tree centre "
             "(smallest eccentricity, ties within 5% of the diameter to the joint closest to the surface centroid)")
LEG_REACH = 0.15  # a leg's lowest joint lies within this share of the height above the mesh's lowest point
LEG_SHARE = 0.25  # a leg is a subtree of at most this share of the joints


# ----------------------------------------------------------------------------- input checks


def _check_joints(joints) -> np.ndarray:
    try:
        j = np.asarray(joints, dtype=np.float64)
    except (TypeError, ValueError):
        raise PdtError("joints must be a (J, 3) array of numbers") from None
    if j.size == 0:
        return np.zeros((0, 3))
    if j.ndim != 2 or j.shape[1] != 3:
        raise PdtError(f"joints must have shape (J, 3), got {j.shape}")
    if not np.isfinite(j).all():
        raise PdtError("joints contain NaN or infinite coordinates")
    return np.ascontiguousarray(j)


def check_number(x, what: str) -> float:
    try:
        val = float(x)
    except (TypeError, ValueError):
        raise PdtError(f"{what} must be a number, got {x!r}") from None
    if not np.isfinite(val):
        raise PdtError(f"{what} must be finite, got {x!r}")
    return val


def check_rig_mesh(vertices, faces, *, need_faces: bool) -> tuple[np.ndarray, np.ndarray]:
    try:
        v = np.ascontiguousarray(vertices, dtype=np.float64)
    except (TypeError, ValueError):
        raise PdtError("mesh vertices must be a (V, 3) array of numbers") from None
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise PdtError(f"mesh vertices must have shape (V, 3) with V > 0, got {v.shape}")
    if not np.isfinite(v).all():
        raise PdtError("mesh vertices contain NaN or infinite coordinates")
    f = np.asarray(faces if faces is not None else np.zeros((0, 3)))
    if f.size == 0:
        f = np.zeros((0, 3), dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise PdtError(f"mesh faces must have shape (F, 3), got {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or not np.all(f == np.round(f)):
            raise PdtError("mesh faces must hold integer vertex indices")
    f = np.ascontiguousarray(f, dtype=np.int64)
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise PdtError(f"mesh face indices out of range for {len(v)} vertices")
    if need_faces and len(f) == 0:
        raise PdtError("the mesh has no faces: inside/outside tests need a triangle mesh")
    return v, f


# ----------------------------------------------------------------------------- geometry helpers


def inside_mesh(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(M,) bool: |fast generalised winding number| > 0.5 (inside-out meshes count as solid too)."""
    import igl

    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    w = igl.fast_winding_number(vertices, faces, np.ascontiguousarray(points, dtype=np.float64))
    return np.abs(w) > 0.5


def _surface_centroid(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if len(faces) == 0 or area.sum() <= 0:
        return vertices.mean(axis=0)
    return (tri.mean(axis=1) * area[:, None]).sum(axis=0) / area.sum()


# ----------------------------------------------------------------------------- bone tree


def _segment_outside_fraction(vertices, faces, joints, ii, jj, step, min_samples=8, max_samples=64):
    """Fraction of each segment joints[ii] -> joints[jj] outside the body (midpoint samples)."""
    seg = joints[jj] - joints[ii]
    length = np.linalg.norm(seg, axis=1)
    counts = np.clip(np.ceil(length / step), min_samples, max_samples).astype(np.int64)
    owner = np.repeat(np.arange(len(ii)), counts)
    start = np.cumsum(counts) - counts
    k = np.arange(counts.sum()) - start[owner]
    t = (k + 0.5) / counts[owner]
    pts = joints[ii][owner] + t[:, None] * seg[owner]
    out = ~inside_mesh(vertices, faces, pts)
    return np.bincount(owner, weights=out, minlength=len(ii)) / counts


def _prim(cost: np.ndarray) -> np.ndarray:
    """Minimum spanning tree of a dense symmetric cost matrix; returns (J,) tree-parent from joint 0
    (-1 for 0). Ties go to the lower index (argmin), so the result is deterministic."""
    n = len(cost)
    in_tree = np.zeros(n, dtype=bool)
    best = np.full(n, np.inf)
    link = np.full(n, -1, dtype=np.int64)
    best[0] = 0.0
    for _ in range(n):
        cand = np.where(in_tree, np.inf, best)
        u = int(np.argmin(cand))
        in_tree[u] = True
        better = (~in_tree) & (cost[u] < best)
        best[better] = cost[u][better]
        link[better] = u
    return link


def _tree_distances(n: int, edges: list[tuple[int, int, float]]) -> np.ndarray:
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for a, b, w in edges:
        adj[a].append((b, w))
        adj[b].append((a, w))
    dist = np.zeros((n, n))
    for s in range(n):
        seen = np.zeros(n, dtype=bool)
        seen[s] = True
        stack = [s]
        while stack:
            u = stack.pop()
            for v, w in adj[u]:
                if not seen[v]:
                    seen[v] = True
                    dist[s, v] = dist[s, u] + w
                    stack.append(v)
    return dist


def _pelvis(p: np.ndarray, edges: list[tuple[int, int, float]], v: np.ndarray) -> int | None:
    """The joint where two legs meet the body (see ROOT_RULE), or None when no joint qualifies."""
    n = len(p)
    floor, height = float(np.percentile(v[:, 1], 5)), float(np.ptp(v[:, 1]))
    if n < 4 or height <= 0:
        return None
    adj: list[list[int]] = [[] for _ in range(n)]
    for a, b, _ in edges:
        adj[a].append(b)
        adj[b].append(a)

    def subtree(start: int, skip: int) -> list[int]:
        seen, stack = {skip, start}, [start]
        out = []
        while stack:
            u = stack.pop()
            out.append(u)
            for w in adj[u]:
                if w not in seen:
                    seen.add(w)
                    stack.append(w)
        return out

    reach = floor + LEG_REACH * height
    cands, drops = [], []
    for j in range(n):
        if len(adj[j]) < 3:
            continue
        legs = []
        for w in adj[j]:
            sub = subtree(w, j)
            low = float(p[sub, 1].min())
            if len(sub) <= max(2, LEG_SHARE * n) and low <= reach and low < p[j, 1]:  # a leg goes down
                legs.append(float(p[j, 1]) - low)
        if len(legs) >= 2:
            cands.append(j)
            drops.append(sum(sorted(legs)[-2:]))  # the two longest legs
    if not cands:
        return None
    drops = np.asarray(drops)
    tied = [c for c, d in zip(cands, drops) if d >= 0.85 * drops.max()] or cands  # a knee between touching legs loses
    top = p[int(np.argmax(p[:, 1]))]
    far = np.linalg.norm(p[tied] - top, axis=1)
    return int(tied[int(np.argmax(far))])


def connect_joints(joints, vertices, faces, root: int | None = None, outside_penalty: float = 20.0,
                   *, sample_step: float | None = None) -> Rig:
    """Link an unordered (J, 3) joint set inside a mesh into a bone tree.

    The tree is the minimum spanning tree of the complete graph on the joints; the edge i-j costs
    |ji - jj| * (1 + outside_penalty * fraction of the segment outside the body). The fraction is
    measured at 8..64 midpoint samples per segment (one per `sample_step`, default 1/200 of the mesh
    bounding-box diagonal), a sample being outside where |generalised winding number| < 0.5.

    Root rule (when `root` is None; `root` is otherwise an index into the input `joints`): the
    pelvis, found as the branch joint from which two legs leave: two neighbour subtrees of at most
    a quarter of the joints whose lowest joint lies within 15% of the mesh's height above the floor,
    the 5th percentile of the vertex heights (y up, as in glTF; a percentile, so that a tail hanging
    below the paws does not set the floor). Of several (a quadruped's hips and shoulders, a spider's thorax
    joints, a knee where touching legs were joined) those whose two longest legs drop at least 85%
    as far as the best pair are kept, and the one farthest from the highest joint wins, which is the rear of a quadruped whose
    head is up. Where no joint qualifies (fish, snakes, a character lying down) the root is the
    centre of the tree: the joint with the smallest eccentricity (largest distance along the
    tree's bones to any other joint), joints within 5% of the tree diameter of that minimum tied
    and the one closest to the area-weighted surface centroid winning.

    The returned Rig lists the joints in breadth-first order from the root (children of a joint by
    ascending input index), so every parent precedes its children; names are "joint_0" (the root),
    "joint_1", ... in that order. meta["source_index"][k] is the input index of rig joint k,
    meta["outside_fraction"][k] the outside fraction of the bone from joint k's parent to joint k
    (0 for the root), meta["root_rule"] a description of how the root was chosen.
    An empty joint set gives an empty Rig (J = 0, which has no root); J = 1 gives a lone root.
    """
    p = _check_joints(joints)
    v, f = check_rig_mesh(vertices, faces, need_faces=True)
    penalty = check_number(outside_penalty, "outside_penalty")
    if penalty < 0:
        raise PdtError(f"outside_penalty must be >= 0, got {outside_penalty!r}")
    if sample_step is not None and not check_number(sample_step, "sample_step") > 0:
        raise PdtError(f"sample_step must be > 0, got {sample_step!r}")
    n = len(p)
    if root is not None:
        if isinstance(root, bool) or not isinstance(root, (int, np.integer)):
            raise PdtError(f"root must be a joint index, got {root!r}")
        if not 0 <= int(root) < n:
            raise PdtError(f"root {root} is out of range for {n} joints")
        root = int(root)
    meta = {"source_index": np.arange(n, dtype=np.int64), "outside_fraction": np.zeros(n),
            "root_rule": "given" if root is not None else ROOT_RULE}
    if n == 0:
        return Rig(names=[], joints=p, parents=np.zeros(0, dtype=np.int64), meta=meta)
    if n == 1:
        return Rig(names=["joint_0"], joints=p, parents=[-1], meta=meta)

    diag = float(np.linalg.norm(np.ptp(np.vstack([v, p]), axis=0)))
    step = float(sample_step) if sample_step is not None else max(diag, 1e-12) / 200.0
    ii, jj = np.triu_indices(n, k=1)
    frac = _segment_outside_fraction(v, f, p, ii, jj, step)
    length = np.linalg.norm(p[jj] - p[ii], axis=1)
    cost = np.zeros((n, n))
    cost[ii, jj] = cost[jj, ii] = length * (1.0 + penalty * frac)
    fr = np.zeros((n, n))
    fr[ii, jj] = fr[jj, ii] = frac

    link = _prim(cost)
    edges = [(int(c), int(link[c]), float(np.linalg.norm(p[c] - p[link[c]]))) for c in range(n) if link[c] >= 0]
    if root is None:
        root = _pelvis(p, edges, v)
    if root is None:
        dist = _tree_distances(n, edges)
        ecc = dist.max(axis=1)
        diameter = ecc.max()
        tied = np.flatnonzero(ecc <= ecc.min() + 0.05 * diameter + 1e-12 * max(diag, 1.0))
        centre = _surface_centroid(v, f)
        dc = np.linalg.norm(p[tied] - centre, axis=1)
        pick = np.lexsort((tied, ecc[tied], dc))[0]
        root = int(tied[pick])

    adj: list[list[int]] = [[] for _ in range(n)]
    for a, b, _ in edges:
        adj[a].append(b)
        adj[b].append(a)
    order, parent_in = [root], {root: -1}
    head = 0
    while head < len(order):
        u = order[head]
        head += 1
        for w in sorted(adj[u]):
            if w not in parent_in:
                parent_in[w] = u
                order.append(w)
    order = np.asarray(order, dtype=np.int64)
    pos = np.empty(n, dtype=np.int64)
    pos[order] = np.arange(n)
    parents = np.array([-1 if parent_in[int(o)] < 0 else pos[parent_in[int(o)]] for o in order], dtype=np.int64)
    meta["source_index"] = order
    meta["outside_fraction"] = np.array([0.0 if parent_in[int(o)] < 0 else fr[o, parent_in[int(o)]] for o in order])
    rig = Rig(names=[f"joint_{k}" for k in range(n)], joints=p[order], parents=parents, meta=meta)
    rig.validate_tree()
    return rig
