"""Classical skeletonisation baselines: a mesh -> a curve skeleton -> joints and bones.

The rig baseline that needs no learning: take a curve skeleton of the mesh, keep its branch points
and end points as joints and add joints along every curve branch at a spacing.

Curve skeletons (`method`):
- "wavefront" (default; written here, no extra dependency): the geodesic-rings skeleton of
  Verroust & Lazarus (2000). A wave starts at an extremity of each mesh part (the vertex farthest,
  in edge-graph distance, from an arbitrary one); vertices are binned into bands of width
  `ring_step` of that distance; each connected piece of a band is a ring (rings of fewer than
  max(4, median / 8) vertices, cut off by noise, join the neighbour they share most edges with),
  and its area-weighted centroid is a skeleton node. Rings that share a mesh edge are linked (a
  discrete Reeb graph of the distance); its minimum spanning tree (Euclidean lengths) breaks the
  cycles of handles and of noise. The tree splits where the wave front splits.
- "teasar" and "skeletor-wavefront": the curve skeletons of the `skeletor` package (TEASAR of Sato
  et al. 2000, run on the surface with min_length = 2 x inv_dist; and skeletor's own wavefront).
  skeletor is GPL-3 and pulls igraph (GPL-2) and pandas (about 100 MB in all), so it is an optional
  extra, imported only here and only when asked for: install pdt[skeletor]. TEASAR's nodes are
  surface vertices; every vertex is given to its geodesically nearest node and each node moved to
  the centroid of its vertices (a band round the shape: a cross-section's centre).

Then, for every method: a node's radius is the mean distance of its vertices to it; leaf branches
shorter than `min_branch` (default: the radius at their branch point, and at least 1.5 x ring_step
for the wavefront) are pruned, shortest first; branch points joined by a branch shorter than 1.5
radii become one junction. A junction is placed at the least-squares meeting point of lines fitted
to its branches 1-4 radii out (the ring where a wave splits sits up to two radii before the true
junction); an end joint is its leaf ring's centroid projected onto the axis of the branch's last
whole cross-sections (the cap rings at a tip sit off the axis). Branch and end points are joints;
each branch between them gets round(length / spacing) - 1 more, equally spaced along its curve.
`spacing` defaults to the value that gives `target_joints` joints (21: the paper's ModelsResource
test rigs have 20.8 joints on average); never fewer than the branch and end points. Joints that
fall outside the mesh (fast winding number < 0.5) are moved along the inward normal of their
closest surface point to the point of largest clearance there. Mesh parts holding less than
`min_part` of the area are ignored; the skeletons of the others are joined by their shortest
joint-to-joint links, so the result is one tree.

Result: joints (K, 3) float64 in the mesh's coordinates, joints[0] the root (the tree's centre:
the least largest bone-path distance to any joint), ordered so that every parent comes before its
children; bones (K - 1, 2) int64 (parent, child) pairs. `as_rig` wraps them in a `Rig`.
Meshes are welded first (split UV seams would cut the rings), and edges longer than ring_step are
split (the surface is unchanged) so that coarse artist meshes give whole rings.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree, shortest_path
from scipy.spatial import cKDTree

from pdt.errors import PdtError
from pdt.geometry.densify import densify
from pdt.geometry.proximity import SurfaceQuery
from pdt.geometry.sampling import face_areas_normals
from pdt.geometry.weld import weld
from pdt.rigging.rig import Rig

METHODS = ("wavefront", "teasar", "skeletor-wavefront")
DEFAULT_TARGET_JOINTS = 21  # the paper's ModelsResource test rigs: 20.8 joints on average


def skeletonize_joints(
    vertices: np.ndarray,
    faces: np.ndarray,
    method: str = "wavefront",
    *,
    spacing: float | None = None,
    target_joints: int = DEFAULT_TARGET_JOINTS,
    ring_step: float | None = None,
    inv_dist: float | None = None,
    min_branch: float | None = None,
    min_part: float = 0.005,
    push_inside: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Joints (K, 3) float64 and bones (K - 1, 2) int64 (parent, child) of a classical skeleton.

    vertices (V, 3), faces (F, 3) int: a triangle mesh (welded here, so split UV seams are fine).
    spacing: joint spacing along branches, in mesh units; None chooses it so that about
      `target_joints` joints result (never fewer than the branch and end points).
    ring_step: wavefront band width; None = 0.02 x bbox diagonal. Edges longer than it are split
      first (for every method), so coarse artist meshes work.
    inv_dist: TEASAR invalidation distance (branches shorter than twice it are dropped);
      None = 0.06 x bbox diagonal.
    min_branch: shortest leaf branch kept; None = the ring radius at its branch point (and at
      least 1.5 x ring_step for the wavefront).
    min_part: mesh parts with less than this share of the total area are ignored.
    push_inside: move joints that fall outside the (closed) mesh back inside.
    See the module docstring for the method.
    """
    if method not in METHODS:
        raise PdtError(f"skeletonize: unknown method {method!r}; choose one of {', '.join(METHODS)}")
    v, f = _check_mesh(vertices, faces)
    if spacing is not None and not spacing > 0:
        raise PdtError(f"skeletonize: spacing must be > 0, got {spacing}")
    if target_joints < 1:
        raise PdtError(f"skeletonize: target_joints must be >= 1, got {target_joints}")
    if not 0 <= min_part < 1:
        raise PdtError(f"skeletonize: min_part must be in [0, 1), got {min_part}")
    for name, value in (("ring_step", ring_step), ("inv_dist", inv_dist), ("min_branch", min_branch)):
        if value is not None and not value > 0:
            raise PdtError(f"skeletonize: {name} must be > 0, got {value}")
    v, f, _ = weld(v, f)
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    if diag == 0:
        raise PdtError("skeletonize: the mesh has zero extent")
    resolution = ring_step if ring_step is not None else 0.02 * diag
    edges = _unique_edges(f)
    if np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1).max() > resolution:
        # long edges (artist meshes) would break the bands into pieces: split them (surface unchanged)
        extent = float((v.max(axis=0) - v.min(axis=0)).max())
        v, f = densify(v, f, resolution=int(np.ceil(extent / resolution)), method="subdivide")
        edges = _unique_edges(f)
    pv, pf = _large_parts(v, f, min_part)
    step = 0.0
    if method == "wavefront":
        step = resolution
        node_of = _wavefront_rings(pv, _unique_edges(pf), step)
        mv, mf, node_edges, fallback = pv, pf, None, None
    else:
        mv, mf, node_of, node_edges, fallback = _skeletor_skeleton(pv, pf, method, inv_dist or 0.06 * diag)
    nodes, radius, node_edges = _node_geometry(mv, mf, node_of, node_edges, fallback)
    tree = _spanning_forest(nodes, node_edges)
    dead = _prune(tree, nodes, radius, min_branch, 1.5 * step)
    joints, bones = _place_joints(nodes, tree, dead, radius, 1.5 * step, spacing, target_joints)
    if len(joints) == 0:
        raise PdtError("skeletonize: no skeleton found")
    bones = _connect_parts(joints, bones)
    if push_inside:
        joints = _push_inside(joints, v, f, diag)
    return _orient_from_centre(joints, bones)


def as_rig(joints: np.ndarray, bones: np.ndarray, prefix: str = "joint") -> Rig:
    """A `Rig` from skeletonize_joints' output (a tree of (parent, child) bones)."""
    joints = np.asarray(joints, dtype=np.float64).reshape(-1, 3)
    parents = np.full(len(joints), -1, dtype=np.int64)
    for p, c in np.asarray(bones, dtype=np.int64).reshape(-1, 2):
        if parents[c] >= 0:
            raise PdtError(f"as_rig: joint {c} has two parents")
        parents[c] = p
    rig = Rig([f"{prefix}{i}" for i in range(len(joints))], joints, parents, meta={"source": "skeletonize_joints"})
    rig.validate_tree()
    return rig


# ----------------------------------------------------------------------------- mesh helpers


def _check_mesh(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3:
        raise PdtError(f"skeletonize: vertices must have shape (V >= 3, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise PdtError(f"skeletonize: faces must have shape (F >= 1, 3), got {f.shape}")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise PdtError("skeletonize: face indices out of range")
    if not np.isfinite(v).all():
        raise PdtError("skeletonize: vertices are not finite")
    return v, f


def _unique_edges(f: np.ndarray) -> np.ndarray:
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def _vertex_graph(v: np.ndarray, edges: np.ndarray):
    w = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1) + 1e-12  # keep zero-length edges
    return coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(len(v), len(v))).tocsr()


def _large_parts(v: np.ndarray, f: np.ndarray, min_part: float) -> tuple[np.ndarray, np.ndarray]:
    """The mesh without the face-connected parts holding less than min_part of the area (and
    without unused vertices): vertices (V', 3), faces (F', 3)."""
    n, label = connected_components(_vertex_graph(v, _unique_edges(f)), directed=False)
    area = np.bincount(label[f[:, 0]], weights=face_areas_normals(v, f)[0], minlength=n)
    faces = f[area[label[f[:, 0]]] >= min_part * area.sum()]
    used = np.unique(faces)
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return v[used], remap[faces]


def _nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """index into a of the nearest point to each point of b."""
    return cKDTree(a).query(b)[1]


# ----------------------------------------------------------------------------- curve skeletons


def _wavefront_rings(v: np.ndarray, e: np.ndarray, step: float) -> np.ndarray:
    """(V,) ring index of each vertex: connected pieces of the bands floor(d / step) of the
    graph distance d from one extremity of each part (-1 for a vertex d does not reach)."""
    graph = _vertex_graph(v, e)
    _, part = connected_components(graph, directed=False)
    first = np.unique(part, return_index=True)[1]  # one vertex of each part
    d0 = dijkstra(graph, directed=False, indices=first, min_only=True)
    # the farthest vertex of each part from its first vertex: an extremity (a tip)
    order = np.lexsort((d0, part))  # by part, then by distance
    seeds = order[np.r_[np.flatnonzero(np.diff(part[order])), len(order) - 1]]
    d = dijkstra(graph, directed=False, indices=seeds, min_only=True)
    level = np.where(np.isfinite(d), np.floor(d / step), -1).astype(np.int64)
    same = e[(level[e[:, 0]] == level[e[:, 1]]) & (level[e[:, 0]] >= 0)]
    g = coo_matrix((np.ones(len(same)), (same[:, 0], same[:, 1])), shape=(len(v), len(v)))
    _, ring = connected_components(g, directed=False)
    ring = np.where(level >= 0, ring, -1)
    _, ring[level >= 0] = np.unique(ring[level >= 0], return_inverse=True)
    return _merge_small_rings(ring, e)


def _merge_small_rings(ring: np.ndarray, edges: np.ndarray, rounds: int = 4) -> np.ndarray:
    """Give the vertices of rings much smaller than usual (fewer than max(4, median / 8) vertices:
    single vertices cut off by a noisy distance, slivers) to the neighbouring ring they share the
    most edges with; such rings would hang off the skeleton as spurious twigs."""
    for _ in range(rounds):
        live = ring >= 0
        if not live.any():
            break
        counts = np.bincount(ring[live])
        small = counts < max(4.0, np.median(counts[counts > 0]) / 8)
        a, b = ring[edges[:, 0]], ring[edges[:, 1]]
        ok = (a >= 0) & (b >= 0) & (a != b)
        src = np.r_[a[ok], b[ok]]
        dst = np.r_[b[ok], a[ok]]
        pick = small[src]
        if not pick.any():
            break
        src, dst = src[pick], dst[pick]
        pairs, shared = np.unique(np.stack([src, dst], 1), axis=0, return_counts=True)
        score = shared + 1e6 * ~small[pairs[:, 1]]  # prefer a neighbour that is not small itself
        order = np.lexsort((-score, pairs[:, 0]))
        first = order[np.r_[True, np.diff(pairs[order, 0]) != 0]]
        target = np.arange(len(counts))
        target[pairs[first, 0]] = pairs[first, 1]
        # resolve chains (a small ring merged into another small one that moved on)
        for _ in range(8):
            target = target[target]
        ring = np.where(live, target[np.clip(ring, 0, None)], -1)
        _, ring[live] = np.unique(ring[live], return_inverse=True)
    return ring


def _skeletor_skeleton(v: np.ndarray, f: np.ndarray, method: str, inv_dist: float):
    """(the mesh skeletor used: vertices, faces; the node of each vertex (-1 unmapped); node
    edges (E, 2); skeletor's node positions (N, 3))."""
    try:
        import skeletor
        import trimesh
    except ImportError as err:
        raise PdtError(
            f"skeletonize: method {method!r} needs the optional skeletor package (GPL-3): "
            "install pdt[skeletor] (or pip install skeletor); method 'wavefront' needs nothing extra"
        ) from err
    mesh = trimesh.Trimesh(v, f, process=False)
    if method == "teasar":
        # min_length drops the many short paths that wander round a tube's surface
        sk = skeletor.skeletonize.by_teasar(mesh, inv_dist=inv_dist, min_length=2 * inv_dist, progress=False)
    else:
        sk = skeletor.skeletonize.by_wavefront(mesh, waves=1, step_size=1, progress=False)
    ids = sk.swc.node_id.to_numpy()
    row = np.full(ids.max() + 1, -1, dtype=np.int64)
    row[ids] = np.arange(len(ids))
    mv = np.asarray(sk.mesh.vertices, dtype=np.float64)
    positions = np.asarray(sk.vertices, dtype=np.float64)
    edges = row[np.asarray(sk.edges, dtype=np.int64).reshape(-1, 2)]
    if method == "teasar":
        # TEASAR's nodes are surface vertices and its mesh_map leaves vertices unmapped: give each
        # vertex to its geodesically nearest node instead, so that each node's vertices form a
        # band round the shape whose centroid is a cross-section's centre
        source = _nearest(mv, positions)
        graph = _vertex_graph(mv, _unique_edges(np.asarray(sk.mesh.faces, dtype=np.int64)))
        d, _, nearest = dijkstra(graph, directed=False, indices=source, min_only=True, return_predecessors=True)
        node_of_source = np.full(len(mv), -1, dtype=np.int64)
        node_of_source[source] = np.arange(len(source))
        node_of = np.where(np.isfinite(d) & (nearest >= 0), node_of_source[np.clip(nearest, 0, None)], -1)
    else:
        mesh_map = np.asarray(sk.mesh_map, dtype=np.int64)
        node_of = np.where(mesh_map >= 0, row[np.clip(mesh_map, 0, None)], -1)
    return mv, np.asarray(sk.mesh.faces, dtype=np.int64), node_of, edges, positions


def _node_geometry(v, f, node_of, edges, fallback=None):
    """Nodes (N, 3) = area-weighted centroids of their vertices (plain means without faces),
    radius (N,) = the weighted mean distance of those vertices to it, edges (E, 2) between nodes
    (from the mesh edges joining two nodes' vertices when `edges` is None). A node no vertex
    maps to (TEASAR leaves some) keeps its `fallback` position and the median radius."""
    n = int(node_of.max()) + 1 if len(node_of) and node_of.max() >= 0 else 0
    if fallback is not None:
        n = max(n, len(fallback))
    if f is not None:
        w = np.zeros(len(v))
        np.add.at(w, f.ravel(), np.repeat(face_areas_normals(v, f)[0] / 3, 3))
    else:
        w = np.ones(len(v))
    w = np.where(node_of >= 0, w + 1e-15, 0.0)
    m = node_of >= 0
    wsum = np.bincount(node_of[m], weights=w[m], minlength=n)
    nodes = np.stack([np.bincount(node_of[m], weights=w[m] * v[m, k], minlength=n) for k in range(3)], 1)
    nodes /= np.maximum(wsum, 1e-300)[:, None]
    dist = np.linalg.norm(v[m] - nodes[node_of[m]], axis=1)
    radius = np.bincount(node_of[m], weights=w[m] * dist, minlength=n) / np.maximum(wsum, 1e-300)
    if edges is None:
        ve = _unique_edges(f)
        a, b = node_of[ve[:, 0]], node_of[ve[:, 1]]
        ok = (a >= 0) & (b >= 0) & (a != b)
        edges = np.unique(np.sort(np.stack([a[ok], b[ok]], 1), axis=1), axis=0)
    empty = wsum <= 0
    if empty.any():
        if fallback is None:  # cannot happen for rings: each has a vertex
            raise PdtError("skeletonize: a skeleton node has no mesh vertex")
        nodes[empty] = fallback[empty]
        radius[empty] = np.median(radius[~empty]) if (~empty).any() else 0.0
    return nodes, radius, edges.reshape(-1, 2)


def _spanning_forest(nodes: np.ndarray, edges: np.ndarray) -> list[set]:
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


def _prune(adj: list[set], nodes, radius, min_branch, floor: float) -> np.ndarray:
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


def _place_joints(nodes: np.ndarray, adj: list[set], dead: np.ndarray, radius: np.ndarray, floor: float,
                  spacing, target: int) -> tuple[np.ndarray, np.ndarray]:
    """Joints: the key nodes (branch points joined by a branch shorter than the threshold of
    `_prune` become one, placed by `_hub_position`), then round(length / spacing) - 1 joints equally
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


def _connect_parts(joints: np.ndarray, bones: np.ndarray) -> np.ndarray:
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


def _push_inside(joints: np.ndarray, v: np.ndarray, f: np.ndarray, diag: float, samples: int = 48) -> np.ndarray:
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


def _orient_from_centre(joints: np.ndarray, bones: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
