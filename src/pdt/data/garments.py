"""GarmentCode / GarmentCodeData garments: meshes with exact seam labels, turned into feature lines.

Format (see ../shared/data/README.md, "garments/"):
  `<name>_sim_segmentation.txt` has one line per mesh vertex: the comma-joined stitch ids
  (`stitch_<k>`) for a seam vertex, else the name of the panel the vertex belongs to.
  The mesh beside it is either GarmentCode's box mesh `<name>_boxmesh.obj` (panels stitched and
  placed around the body, not draped; its vertices are in the segmentation file's order, one
  line per `v` record) or GarmentCodeData's draped `<name>_sim.ply`, whose seam vertices appear
  once per panel at the same position: merging duplicate positions in first-occurrence order
  gives the segmentation file's vertex order.

Feature lines of a garment = its seams (mesh edges whose two end vertices share a stitch id)
plus its boundary loops (edges used by one face: the garment openings). Coordinates are kept
as stored (GarmentCode works in centimetres, y up); `garment_shape` brings a garment into the
unit-box frame with dense samples on the lines as targets.

OBJ files go through `pdt.geometry.io.load_mesh`, which keeps one vertex per `v` record: trimesh
splits OBJ vertices at texture seams (the box meshes carry `vt` records), which would break the
one-line-per-vertex correspondence.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pdt.data.shape import Shape
from pdt.errors import PdtError
from pdt.geometry.io import load_mesh
from pdt.geometry.normalize import fit_unit_box
from pdt.geometry.weld import weld

SEG_SUFFIX = "_sim_segmentation.txt"
MESH_STEM_SUFFIXES = ("_boxmesh", "_sim")
# meshes looked for beside a segmentation file, in order of preference (the draped mesh first)
MESH_CANDIDATES = ("_sim.ply", "_boxmesh.obj", "_sim.obj")
DUPLICATE_TOLERANCE = 1e-6  # relative to the extent; fallback when exact duplicates do not match


@dataclass
class Garment:
    """A garment mesh with its seam and boundary structure (original frame, centimetres).

    vertices: (V, 3) float64, in the segmentation file's order; faces: (F, 3) int64;
    labels: per vertex, the list of stitch ids (seam vertex) or [panel name];
    seam_edges: (E, 2) int64, mesh edges (i < j) whose end vertices share a stitch id;
    boundary_loops: closed loops of vertex indices (the first vertex is not repeated), each
      consecutive pair (and last -> first) a boundary edge (an edge used by one face);
    bridge_edges: (B, 2) int64, mesh edges closing one-edge gaps in the seam labelling (see
      `bridge_edges_of`; empty when built with bridge_gaps=False);
    lines: polylines of vertex indices covering every seam, bridge and boundary edge once:
      the seams (with bridges) chained between junctions (vertices where the seam graph does not
      continue as a simple curve), then the boundary loops with their first vertex repeated;
    name: the garment name (the segmentation file's stem minus `_sim_segmentation`);
    boundary_edges: (K, 2) int64, the edges used by exactly one face (i < j).
    """

    vertices: np.ndarray
    faces: np.ndarray
    labels: list[list[str]]
    seam_edges: np.ndarray
    boundary_loops: list[np.ndarray]
    lines: list[np.ndarray]
    name: str = ""
    boundary_edges: np.ndarray = field(default=None, repr=False)
    bridge_edges: np.ndarray = field(default=None, repr=False)

    def __post_init__(self):
        if self.boundary_edges is None:
            self.boundary_edges = np.zeros((0, 2), np.int64)
        if self.bridge_edges is None:
            self.bridge_edges = np.zeros((0, 2), np.int64)

    @property
    def seam_mask(self) -> np.ndarray:
        """(V,) bool, True for seam vertices (labelled with stitch ids)."""
        return np.array([is_seam_label(lab) for lab in self.labels], dtype=bool)

    def line_edges(self) -> np.ndarray:
        """(L, 2) int64, the union of seam, bridge and boundary edges (i < j, each once)."""
        parts = (self.seam_edges, self.bridge_edges, self.boundary_edges)
        edges = np.concatenate([np.asarray(p, dtype=np.int64).reshape(-1, 2) for p in parts])
        return np.unique(np.sort(edges, axis=1), axis=0) if len(edges) else np.zeros((0, 2), np.int64)


def is_seam_label(label: list[str]) -> bool:
    return bool(label) and label[0].startswith("stitch_")


# ---------------------------------------------------------------------------------------------
# reading


def read_segmentation(path: str | os.PathLike) -> list[list[str]]:
    """One entry per vertex line: the stitch ids of a seam vertex, or [panel name].

    Raises PdtError for a missing, empty or non-text file, a blank line before the end, an empty
    label between commas, or a line mixing stitch ids with a panel name.
    """
    path = Path(path)
    if not path.is_file():
        raise PdtError(f"{path}: segmentation file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError) as exc:
        raise PdtError(f"{path}: cannot be read as a text segmentation file ({exc})") from None
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise PdtError(f"{path}: segmentation file is empty")
    labels = []
    for number, line in enumerate(lines, start=1):
        parts = [p.strip() for p in line.split(",")]
        if not line.strip() or any(not p for p in parts):
            raise PdtError(f"{path}: line {number} has an empty label ({line!r})")
        stitch = [p.startswith("stitch_") for p in parts]
        if any(stitch) and not all(stitch):
            raise PdtError(f"{path}: line {number} mixes stitch ids with a panel name ({line!r})")
        if len(parts) > 1 and not all(stitch):
            raise PdtError(f"{path}: line {number} lists several panel names ({line!r})")
        labels.append(parts)
    return labels


def default_segmentation_path(mesh_path: str | os.PathLike) -> Path:
    """`<dir>/<stem minus _boxmesh or _sim>_sim_segmentation.txt` for a garment mesh."""
    mesh_path = Path(mesh_path)
    stem = mesh_path.stem
    for suffix in MESH_STEM_SUFFIXES:
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    return mesh_path.with_name(stem + SEG_SUFFIX)


def load_garment(
    mesh_path: str | os.PathLike, seg_path: str | os.PathLike | None = None, bridge_gaps: bool = True
) -> Garment:
    """Read a garment mesh (box mesh OBJ or draped PLY) and its segmentation file.

    When the mesh has exactly as many vertices as the file has lines they correspond in order;
    otherwise duplicate positions are merged in first-occurrence order (exactly equal positions,
    then, failing that, within 1e-6 of the extent) and the merged count must match. Faces that
    become degenerate by the merge are dropped. Raises PdtError when neither count matches.
    """
    mesh_path = Path(mesh_path)
    seg_path = default_segmentation_path(mesh_path) if seg_path is None else Path(seg_path)
    labels = read_segmentation(seg_path)
    mesh = load_mesh(mesh_path, require_faces=True)  # OBJ: one vertex per `v` record, in file order
    vertices, faces = mesh.vertices, mesh.faces
    vertices, faces = _match_vertices(mesh_path, seg_path, vertices, faces, len(labels))
    name = seg_path.name[: -len(SEG_SUFFIX)] if seg_path.name.endswith(SEG_SUFFIX) else seg_path.stem
    return build_garment(vertices, faces, labels, name, bridge_gaps)


def _match_vertices(mesh_path, seg_path, vertices, faces, n_labels):
    if len(vertices) == n_labels:
        return vertices, faces
    counts = []
    for tol in (0.0, DUPLICATE_TOLERANCE):
        merged, merged_faces, _ = weld(vertices, faces, tol)
        counts.append(len(merged))
        if len(merged) == n_labels:
            return merged, merged_faces
    raise PdtError(
        f"{mesh_path}: has {len(vertices)} vertices ({counts[0]} after merging duplicate positions) "
        f"but {seg_path} has {n_labels} lines"
    )


# ---------------------------------------------------------------------------------------------
# structure


def build_garment(
    vertices: np.ndarray, faces: np.ndarray, labels: list[list[str]], name: str = "", bridge_gaps: bool = True
) -> Garment:
    """A Garment from a mesh and its per-vertex labels (same order): seam edges, bridge edges
    (when `bridge_gaps`), boundary loops, lines."""
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(labels) != len(vertices):
        raise PdtError(f"garment {name!r}: {len(labels)} labels for {len(vertices)} vertices")
    edges, counts = mesh_edges(faces)
    boundary = edges[counts == 1]
    seam = seam_edges_of(edges, labels)
    if bridge_gaps:
        seam_mask = np.array([is_seam_label(lab) for lab in labels], dtype=bool)
        bridges = bridge_edges_of(vertices, edges, seam, seam_mask, np.isin(np.arange(len(vertices)), boundary))
    else:
        bridges = np.zeros((0, 2), np.int64)
    loops = boundary_loops_of(boundary)
    lines = chain_edges(np.concatenate([seam, bridges])) + [np.append(loop, loop[0]) for loop in loops]
    return Garment(vertices, faces, labels, seam, loops, lines, name, boundary, bridges)


def mesh_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges (E, 2) int64 (i < j, sorted) of triangles (F, 3) and how many faces use each."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.sort(e, axis=1)
    e = e[e[:, 0] != e[:, 1]]
    if len(e) == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    base = int(e.max()) + 1
    keys, counts = np.unique(e[:, 0] * base + e[:, 1], return_counts=True)
    return np.stack([keys // base, keys % base], axis=1).astype(np.int64), counts.astype(np.int64)


def seam_edges_of(edges: np.ndarray, labels: list[list[str]]) -> np.ndarray:
    """The edges (i < j) whose two end vertices are seam vertices sharing a stitch id."""
    seam = np.array([is_seam_label(lab) for lab in labels], dtype=bool)
    cand = edges[seam[edges[:, 0]] & seam[edges[:, 1]]] if len(edges) else edges
    sets = {}
    keep = np.zeros(len(cand), dtype=bool)
    for k, (a, b) in enumerate(cand):
        sa = sets.get(a) or sets.setdefault(a, set(labels[a]))
        sb = sets.get(b) or sets.setdefault(b, set(labels[b]))
        keep[k] = not sa.isdisjoint(sb)
    return cand[keep].reshape(-1, 2).astype(np.int64)


BRIDGE_MIN_COS = 0.9  # a bridge continues its seam within about 25 degrees
BRIDGE_MAX_RATIO = 2.0  # and is at most twice as long as the seam edge it continues


def bridge_edges_of(
    vertices: np.ndarray, edges: np.ndarray, seam_edges: np.ndarray, seam_mask: np.ndarray, boundary_mask: np.ndarray
) -> np.ndarray:
    """Mesh edges (i < j) that close one-edge gaps in GarmentCode's seam labelling.

    In the box meshes a seam often stops one edge short of the corner where it meets the next
    seam: the corner vertex is labelled with the other seams' ids only. Two cases are bridged,
    both between seam vertices joined by a mesh edge and off the boundary:
      - a seam end v (exactly one seam edge, from w) and the adjacent seam vertex u that best
        continues the seam straight on: cos(v - w, u - v) >= 0.9 and |u - v| <= 2 |v - w|;
      - a lone seam vertex (no seam edge at all: a stitch with one labelled vertex) and its
        nearest adjacent seam vertex.
    Seam ends with no such neighbour (dart tips, seams meeting a corner at an angle, seams whose
    next seam vertex lies across a panel) are left as they are.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    nbrs: dict[int, list[int]] = {}
    for a, b in edges[seam_mask[edges[:, 0]] & seam_mask[edges[:, 1]]].tolist():
        nbrs.setdefault(a, []).append(b)
        nbrs.setdefault(b, []).append(a)
    seam_adj: dict[int, set[int]] = {}
    for a, b in np.asarray(seam_edges).reshape(-1, 2).tolist():
        seam_adj.setdefault(a, set()).add(b)
        seam_adj.setdefault(b, set()).add(a)
    bridges = set()
    for v in np.flatnonzero(seam_mask & ~boundary_mask).tolist():
        own = seam_adj.get(v, set())
        cand = [u for u in nbrs.get(v, ()) if u not in own]
        if len(own) > 1 or not cand:
            continue
        lengths = np.linalg.norm(vertices[cand] - vertices[v], axis=1)
        if not own:
            u = cand[int(np.argmin(lengths))]
        else:
            d = vertices[v] - vertices[next(iter(own))]
            length = float(np.linalg.norm(d))
            cos = (vertices[cand] - vertices[v]) @ d / np.maximum(lengths * length, 1e-300)
            ok = (cos >= BRIDGE_MIN_COS) & (lengths <= BRIDGE_MAX_RATIO * length)
            if not ok.any():
                continue
            u = cand[int(np.argmax(np.where(ok, cos, -np.inf)))]
        bridges.add((min(u, v), max(u, v)))
    return np.array(sorted(bridges), dtype=np.int64).reshape(-1, 2)


def _adjacency(edges: np.ndarray) -> dict[int, list[int]]:
    """vertex -> indices of the edges touching it."""
    adj: dict[int, list[int]] = {}
    for k, (a, b) in enumerate(edges.tolist()):
        adj.setdefault(a, []).append(k)
        adj.setdefault(b, []).append(k)
    return adj


def boundary_loops_of(boundary_edges: np.ndarray) -> list[np.ndarray]:
    """Order boundary edges into closed loops (each edge used once; a vertex where the boundary
    touches itself may appear in one loop twice or in several loops). Walks start at vertices of
    odd degree first, so a non-manifold boundary gives open chains rather than an error; on an
    edge-manifold mesh every vertex has even degree and every walk closes."""
    edges = np.asarray(boundary_edges, dtype=np.int64).reshape(-1, 2)
    adj = _adjacency(edges)
    used = np.zeros(len(edges), dtype=bool)
    loops = []
    starts = [v for v, ks in adj.items() if len(ks) % 2] + sorted(adj)
    for start in starts:
        while any(not used[k] for k in adj[start]):
            walk, v = [start], start
            while True:
                nxt = next((k for k in adj[v] if not used[k]), None)
                if nxt is None:
                    break
                used[nxt] = True
                a, b = edges[nxt]
                v = int(b if a == v else a)
                if v == start:
                    break
                walk.append(v)
            loops.append(np.asarray(walk, dtype=np.int64))
    return loops


def chain_edges(edges: np.ndarray) -> list[np.ndarray]:
    """Split a set of edges into polylines of vertex indices: maximal chains between vertices
    whose degree is not 2, then the remaining closed cycles (first vertex repeated)."""
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    adj = _adjacency(edges)
    used = np.zeros(len(edges), dtype=bool)
    chains = []
    junctions = sorted(v for v, ks in adj.items() if len(ks) != 2)
    for start in junctions + sorted(adj):
        for k0 in adj[start]:
            if used[k0]:
                continue
            chain, v, k = [start], start, k0
            while True:
                used[k] = True
                a, b = edges[k]
                v = int(b if a == v else a)
                chain.append(v)
                if len(adj[v]) != 2 or v == start:
                    break
                k = next((j for j in adj[v] if not used[j]), None)
                if k is None:
                    break
            chains.append(np.asarray(chain, dtype=np.int64))
    return chains


# ---------------------------------------------------------------------------------------------
# samples and shapes


def sample_segments(starts: np.ndarray, ends: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniformly distributed (by length) on the segments starts[i] -> ends[i]."""
    lengths = np.linalg.norm(ends - starts, axis=1)
    total = float(lengths.sum())
    if len(lengths) == 0 or not total > 0:
        raise PdtError("cannot sample lines: there are no line edges of positive length")
    k = rng.choice(len(lengths), size=n, p=lengths / total)
    t = rng.random(n)[:, None]
    return starts[k] + t * (ends[k] - starts[k])


def line_samples(garment: Garment, n: int = 2048, rng: np.random.Generator | int | None = None) -> np.ndarray:
    """(n, 3) float64 points, uniform by length on the seam and boundary edges (each once), in
    the garment's own frame. rng: a Generator, or a seed (None = 0)."""
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(0 if rng is None else rng)
    if n < 0:
        raise PdtError(f"line_samples: n must be >= 0, got {n}")
    edges = garment.line_edges()
    if len(edges) == 0:
        raise PdtError(f"garment {garment.name!r}: has neither seams nor boundaries to sample")
    return sample_segments(garment.vertices[edges[:, 0]], garment.vertices[edges[:, 1]], n, rng)


def garment_shape(garment: Garment, n_line_samples: int = 2048, seed: int = 0) -> Shape:
    """The garment in the unit-box frame (of its vertices) with `n_line_samples` line samples
    as targets; the same seed gives the same samples."""
    norm = fit_unit_box(garment.vertices)
    samples = line_samples(garment, n_line_samples, np.random.default_rng(seed))
    return Shape(norm.apply(garment.vertices), garment.faces.copy(), norm.apply(samples), garment.name)


def find_garments(root: str | os.PathLike) -> list[tuple[Path, Path]]:
    """(mesh path, segmentation path) for every `*_sim_segmentation.txt` under `root`, sorted;
    the mesh beside it is `<name>_sim.ply`, else `<name>_boxmesh.obj`, else `<name>_sim.obj`."""
    root = Path(root)
    if not root.is_dir():
        raise PdtError(f"{root}: garment folder not found")
    pairs = []
    for seg in sorted(root.rglob("*" + SEG_SUFFIX)):
        stem = seg.name[: -len(SEG_SUFFIX)]
        mesh = next((seg.with_name(stem + c) for c in MESH_CANDIDATES if seg.with_name(stem + c).is_file()), None)
        if mesh is None:
            wanted = " or ".join(stem + c for c in MESH_CANDIDATES)
            raise PdtError(f"{seg}: no garment mesh beside it (looked for {wanted})")
        pairs.append((mesh, seg))
    if not pairs:
        raise PdtError(f"{root}: no garments found (no *{SEG_SUFFIX} files)")
    return pairs


def garment_shapes(root: str | os.PathLike, n_line_samples: int = 2048, seed: int = 0) -> list[Shape]:
    """Every garment under `root` (see `find_garments`) as a unit-box Shape, sorted by path."""
    return [garment_shape(load_garment(m, s), n_line_samples, seed) for m, s in find_garments(root)]
