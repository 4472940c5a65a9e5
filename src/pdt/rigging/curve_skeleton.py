"""From a curve skeleton (nodes with radii, edges) to joints and bones, for the classical rig
baselines of `pdt.rigging.baselines`: spanning forest, pruning of short leaf branches, junction and
end placement, joints spaced along branches, parts connected, joints pushed inside, bones oriented
away from the centre. The method is described in the `pdt.rigging.baselines` docstring."""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree, shortest_path
from scipy.spatial import cKDTree

from pdt.geometry.proximity import SurfaceQuery


def spanning_forest(nodes: np.ndarray, edges: np.ndarray) -> list[set]:
    """Adjacency sets of the minimum spanning forest of the node graph (Euclidean lengths)."""
    n = len(nodes)
    adj: list[set] = [set() for _ in range(n)]
    if len(edges) == 0:
        return adj
    w = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1) + 1e-12
    mst = minimum_spanning_tree(coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(n, n))).tocoo()
    for a, b in zip(mst.row, mst.col):
        adj[a].add(int(b))
        adj[b].add(int(a))
    return adj


def prune(adj: list[set], nodes, radius, min_branch, floor: float) -> np.ndarray:
    """Remove (in place) leaf branches (leaf .. first node of degree >= 3) shorter than the
    threshold, shortest first, one per branch node and round, until none is left. Returns the
    (N,) bool mask of the removed nodes."""
    dead = np.zeros(len(adj), dtype=bool)
    while True:
        twigs = []
        for leaf in np.flatnonzero([len(a) == 1 for a in adj]):
            path, prev, cur, length = [int(leaf)], -1, int(leaf), 0.0
            while len(adj[cur]) <= 2:
                nxt = [x for x in adj[cur] if x != prev]
                if not nxt:
                    break  # the whole component is a path: nothing to prune
                prev, cur = cur, nxt[0]
                length += float(np.linalg.norm(nodes[cur] - nodes[prev]))
                path.append(cur)
            if len(adj[cur]) >= 3:
                limit = min_branch if min_branch is not None else max(radius[cur], floor)
                if length < limit:
                    twigs.append((length, path))
        if not twigs:
            break
        twigs.sort(key=lambda t: t[0])
        done = set()
        for _, path in twigs:
            hub = path[-1]
            if hub in done or len(adj[hub]) < 3:
                continue
            for a, b in zip(path[:-1], path[1:]):
                adj[a].discard(b)
                adj[b].discard(a)
            dead[path[:-1]] = True
            done.add(hub)
    return dead


def _branches(adj: list[set], dead: np.ndarray) -> tuple[list[int], list[list[int]]]:
    """Key nodes (the live nodes of degree != 2: end points, branch points, isolated nodes) and
    the branches: node paths between two key nodes."""
    deg = np.array([len(a) for a in adj])
    key = [int(i) for i in np.flatnonzero((deg != 2) & ~dead)]
    seen_edges = set()
    branches = []
    for k in key:
        for nb in adj[k]:
            if (k, nb) in seen_edges:
                continue
            path, prev, cur = [k, nb], k, nb
            while deg[cur] == 2:
                nxt = next(x for x in adj[cur] if x != prev)
                prev, cur = cur, nxt
                path.append(cur)
            for a, b in zip(path[:-1], path[1:]):
                seen_edges.add((a, b))
                seen_edges.add((b, a))
            branches.append(path)
    return key, branches


def place_joints(nodes: np.ndarray, adj: list[set], dead: np.ndarray, radius: np.ndarray, floor: float,
                  spacing, target: int) -> tuple[np.ndarray, np.ndarray]:
    """Joints: the key nodes (branch points joined by a branch shorter than the threshold of
    `prune` become one, placed by `_hub_position`), then round(length / spacing) - 1 joints equally
    spaced along each branch's polyline; bones chain them."""
    key, branches = _branches(adj, dead)
    if not key:
        return np.zeros((0, 3)), np.zeros((0, 2), np.int64)
    deg = np.array([len(a) for a in adj])
    arc = [_arc_length(nodes[p]) for p in branches]
    group = {k: k for k in key}  # union-find over key nodes

    def find(k):
        while group[k] != k:
            group[k] = group[group[k]]
            k = group[k]
        return k

    kept = []
    for path, cum in zip(branches, arc):
        a, b = path[0], path[-1]
        if deg[a] >= 3 and deg[b] >= 3 and cum[-1] < max(1.5 * max(radius[a], radius[b]), floor):
            group[find(a)] = find(b)  # a short link between two branch points: one junction
        else:
            kept.append(path)
    members: dict[int, list[int]] = {}
    for k in key:
        members.setdefault(find(k), []).append(k)
    position = {g: nodes[m[0]] for g, m in members.items()}
    clear = dict.fromkeys(members, 0.0)  # drop the branch nodes this close to a moved junction
    for g, m in members.items():
        if deg[m[0]] >= 3:
            position[g] = _hub_position(nodes, radius, m, kept, find, g)
            clear[g] = max(radius[k] for k in m)
    cap: set = set()  # cap rings at the tips, dropped too
    for path in kept:
        for seq in (path, path[::-1]):
            if deg[seq[0]] == 1:
                position[find(seq[0])], ring = _end_position(nodes, radius, seq)
                cap |= ring
    # polylines from key joint to key joint, without the smeared rings next to a moved one
    lines = []
    for path in kept:
        ga, gb = find(path[0]), find(path[-1])
        inner = np.asarray([k for k in path[1:-1] if k not in cap], dtype=np.int64)
        for g in (ga, gb):
            if len(inner):
                inner = inner[np.linalg.norm(nodes[inner] - position[g], axis=1) >= clear[g]]
        lines.append((ga, gb, np.vstack([position[ga], nodes[inner].reshape(-1, 3), position[gb]])))
    total = np.array([_arc_length(pl)[-1] for _, _, pl in lines])
    n_key = len(members)

    def count(s: float) -> int:
        return n_key + int(np.sum(np.maximum(1, np.round(total / s)) - 1))

    if spacing is None:
        lo, hi = 1e-6 * max(total.sum(), 1e-12), max(total.sum(), 1e-12)
        if count(hi) >= target:
            spacing = hi
        else:  # the largest spacing that still gives >= target joints
            for _ in range(60):
                mid = np.sqrt(lo * hi)
                lo, hi = (mid, hi) if count(mid) >= target else (lo, mid)
            spacing = lo
    index = {g: i for i, g in enumerate(members)}
    joints = [position[g] for g in members]
    bones = []
    for (ga, gb, pl), length in zip(lines, total):
        n = max(1, int(np.round(length / spacing)))
        cum = _arc_length(pl)
        t = length * np.arange(1, n) / n
        inner = np.stack([np.interp(t, cum, pl[:, k]) for k in range(3)], 1) if n > 1 else np.zeros((0, 3))
        chain = [index[ga]] + list(range(len(joints), len(joints) + len(inner))) + [index[gb]]
        joints.extend(inner)
        bones.extend(zip(chain[:-1], chain[1:]))
    return np.asarray(joints, dtype=np.float64), np.asarray(bones, dtype=np.int64).reshape(-1, 2)


def _arc_length(polyline: np.ndarray) -> np.ndarray:
    return np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(polyline, axis=0), axis=1))]


def _end_position(nodes, radius, path) -> tuple[np.ndarray, set]:
    """An end joint: the leaf ring's centroid projected onto the axis of its branch.

    path: the branch's nodes from the leaf. A wave front that meets a tip obliquely (and the
    seed's first rings, caps around a vertex that need not be the pole) leaves a run of cap rings
    there, smaller than the branch's cross-sections and off its axis. The first ring with at least
    0.8 x the branch's largest radius nearby ends the cap; the principal axis of the next rings (up
    to 4 radii on) is the branch's axis. Kept only if it moves the joint less than 2 radii.
    Returns (position, the cap's nodes, to be left out of the branch's polyline)."""
    leaf = nodes[path[0]]
    body = np.asarray(path[1:-1], dtype=np.int64)  # without the leaf and the key node at the far end
    if len(body) < 3:
        return leaf, set()
    big = float(radius[body[:12]].max())
    first = int(np.argmax(radius[body] >= 0.8 * big))
    s = np.linalg.norm(nodes[body[first:]] - nodes[body[first]], axis=1)
    sel = nodes[body[first:]][s <= 4 * big]
    if len(sel) < 2:
        return leaf, set()
    c = sel.mean(axis=0)
    direction = np.linalg.svd(sel - c, full_matrices=False)[2][0]
    x = c + np.dot(leaf - c, direction) * direction
    if np.linalg.norm(x - leaf) >= 2 * big:
        return leaf, set()
    return x, {int(k) for k in body[:first]}


def _hub_position(nodes, radius, hub_nodes, paths, find, g) -> np.ndarray:
    """A junction's position: the least-squares meeting point of lines fitted to its branches.

    The ring at which a wave front splits sits up to a radius or two before the junction; each
    branch leaving the junction is straight enough between 1 and 4 radii from it to fit a line
    (principal axis of its nodes there), and the point nearest to all those lines (with a weak pull
    to the rings' mean) is the junction. Kept only if it moves less than 2 radii."""
    start = np.mean(nodes[hub_nodes], axis=0)
    r = max(float(max(radius[m] for m in hub_nodes)), 1e-12)
    a, b = np.zeros((3, 3)), np.zeros(3)
    lines = 0
    for path in paths:
        for end, seq in ((path[0], path), (path[-1], path[::-1])):
            if find(end) != g:
                continue
            pts = nodes[seq[1:]]
            s = np.linalg.norm(pts - start, axis=1)
            sel = pts[(s >= r) & (s <= 4 * r)]
            if len(sel) < 2:
                sel = pts[: max(2, len(pts))]
            if len(sel) < 2:
                continue
            c = sel.mean(axis=0)
            direction = np.linalg.svd(sel - c, full_matrices=False)[2][0]
            proj = np.eye(3) - np.outer(direction, direction)
            a += proj
            b += proj @ c
            lines += 1
    if lines < 2:
        return start
    lam = 0.05 * lines
    x = np.linalg.solve(a + lam * np.eye(3), b + lam * start)
    return x if np.linalg.norm(x - start) < 2 * r else start


def connect_parts(joints: np.ndarray, bones: np.ndarray) -> np.ndarray:
    """Join the trees of separate parts by their shortest joint-to-joint links (an MST over parts)."""
    k = len(joints)
    g = coo_matrix((np.ones(len(bones)), (bones[:, 0], bones[:, 1])), shape=(k, k))
    n, label = connected_components(g, directed=False)
    if n == 1:
        return bones
    members = [np.flatnonzero(label == c) for c in range(n)]
    trees = [cKDTree(joints[m]) for m in members]
    dist = np.full((n, n), np.inf)
    link = {}
    for a in range(n):
        for b in range(a + 1, n):
            d, i = trees[a].query(joints[members[b]])
            j = int(np.argmin(d))
            dist[a, b] = d[j] + 1e-12
            link[(a, b)] = (int(members[a][i[j]]), int(members[b][j]))
    mst = minimum_spanning_tree(np.where(np.isfinite(dist), dist, 0)).tocoo()
    extra = [link[(min(a, b), max(a, b))] for a, b in zip(mst.row, mst.col)]
    return np.vstack([bones, np.asarray(extra, dtype=np.int64).reshape(-1, 2)])


def push_joints_inside(joints: np.ndarray, v: np.ndarray, f: np.ndarray, diag: float, samples: int = 48) -> np.ndarray:
    """Move each joint outside the mesh to the point of largest clearance on the first inside run
    of the ray from its closest surface point along the inward normal (the outward one where that
    finds nothing: an open or badly oriented patch). Inward-facing meshes are flipped first."""
    tri = v[f]
    if np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() < 0:
        f = f[:, ::-1]  # inward-facing triangles: the winding number would be -1 inside
    query = SurfaceQuery(v, f)
    out = ~query.inside(joints)
    if not out.any():
        return joints
    joints = joints.copy()
    c, n = query.closest_with_normals(joints[out])
    t = np.linspace(0, 0.25 * diag, samples + 1)[1:]
    best_pos, best_clear = c.copy(), np.zeros(len(c))
    for sign in (-1.0, 1.0):
        cand = c[:, None, :] + sign * t[None, :, None] * n[:, None, :]  # (M, S, 3)
        flat = cand.reshape(-1, 3)
        inside = query.inside(flat).reshape(len(c), samples)
        clear = np.sqrt(query.closest(flat)[1]).reshape(len(c), samples)
        # the first run of inside samples: inside, and no outside sample before it after an inside one
        started = np.cumsum(inside, axis=1) > 0
        left = np.cumsum(started & ~inside, axis=1) > 0
        run = inside & ~left
        score = np.where(run, clear, -1.0)
        j = np.argmax(score, axis=1)
        s = score[np.arange(len(c)), j]
        better = (s > best_clear) if sign < 0 else (best_clear <= 0) & (s > 0)  # outward only as a fallback
        best_pos[better] = cand[np.arange(len(c)), j][better]
        best_clear[better] = s[better]
    found = best_clear > 0
    joints[np.flatnonzero(out)[found]] = best_pos[found]  # a joint with no inside sample stays put
    return joints


def orient_from_centre(joints: np.ndarray, bones: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Root = the joint whose largest tree distance is least; reorder parents-first (BFS)."""
    k = len(joints)
    if k == 1:
        return joints, np.zeros((0, 2), np.int64)
    w = np.linalg.norm(joints[bones[:, 0]] - joints[bones[:, 1]], axis=1) + 1e-12
    g = coo_matrix((w, (bones[:, 0], bones[:, 1])), shape=(k, k)).tocsr()
    root = int(np.argmin(shortest_path(g, directed=False).max(axis=1)))
    adj: list[list[int]] = [[] for _ in range(k)]
    for a, b in bones:
        adj[a].append(int(b))
        adj[b].append(int(a))
    order, parent, queue = [root], {root: -1}, [root]
    while queue:
        nxt = []
        for u in queue:
            for x in sorted(adj[u]):
                if x not in parent:
                    parent[x] = u
                    order.append(x)
                    nxt.append(x)
        queue = nxt
    new = np.empty(k, dtype=np.int64)
    new[order] = np.arange(k)
    out_bones = np.array([[new[parent[u]], new[u]] for u in order[1:]], dtype=np.int64).reshape(-1, 2)
    return joints[order], out_bones
