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
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from pdt.errors import PdtError
from pdt.geometry.densify import densify
from pdt.geometry.sampling import face_areas_normals
from pdt.geometry.weld import weld
from pdt.rigging.rig import Rig
from pdt.rigging.curve_skeleton import (
    connect_parts, orient_from_centre, place_joints, prune, push_joints_inside, spanning_forest,
)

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
    tree = spanning_forest(nodes, node_edges)
    dead = prune(tree, nodes, radius, min_branch, 1.5 * step)
    joints, bones = place_joints(nodes, tree, dead, radius, 1.5 * step, spacing, target_joints)
    if len(joints) == 0:
        raise PdtError("skeletonize: no skeleton found")
    bones = connect_parts(joints, bones)
    if push_inside:
        joints = push_joints_inside(joints, v, f, diag)
    return orient_from_centre(joints, bones)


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
