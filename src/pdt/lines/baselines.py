"""A classical feature-line baseline: boundary, sharp and crest edges of a mesh, sampled by length.

`sharp_edge_lines` takes the edges of the mesh (after welding coincident vertices, so that the
vertices a UV or normal seam duplicates do not show up as boundaries) that are:
- boundary edges: used by exactly one face;
- non-manifold edges: used by three faces or more (where garment panels are stitched together);
- sharp edges: used by two faces whose normals differ by more than `angle_deg` (the dihedral
  angle; the second normal is flipped when the two faces are inconsistently oriented, so a badly
  oriented flat region is not "sharp"); edges beside a zero-area face are never sharp;
- with `crest`, crest edges (a discrete ridge/valley detector, a simple proxy for the crest lines of
  Ohtake et al. 2004): with libigl's principal curvatures (quadric fit, `igl.principal_curvature`),
  let k be the principal curvature of largest magnitude at a vertex and d its direction. A vertex is
  a crest vertex when |k| >= max(the `crest_percentile` percentile of |k| over the mesh,
  3 x the median |k|, 10 / bbox diagonal) and no 1-ring neighbour lying across the crest (within
  45 degrees of +-d) has a larger |k|: a local maximum of |k| along its direction. An edge is a
  crest edge when both ends are crest vertices with the same sign of k and the edge runs along the
  crest (more than 45 degrees from d at both ends). The three thresholds keep, respectively, the
  top few percent, nothing on a shape of uniform curvature (a sphere), and nothing gentler than a
  radius of curvature of a tenth of the shape's size (wrinkles of a flat cloth).
The selected edges are sampled uniformly by length: `samples` points, stratified (one uniform
draw in each of `samples` equal stretches of the total length, the edges of each connected line
taken together), so every edge, and every connected line, gets a share of the points proportional to
its length (to within one point).
"""
from __future__ import annotations

import igl
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from pdt.errors import PdtError
from pdt.geometry.weld import weld


def _mesh(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise PdtError(f"sharp_edge_lines: vertices must have shape (V, 3) with V >= 1, got {v.shape}")
    if not np.isfinite(v).all():
        raise PdtError("sharp_edge_lines: vertices have NaN or infinite coordinates")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or not np.issubdtype(f.dtype, np.integer):
        raise PdtError(f"sharp_edge_lines: faces must be an integer (F, 3) array with F >= 1, got {f.dtype} {f.shape}")
    if f.min() < 0 or f.max() >= len(v):
        raise PdtError(f"sharp_edge_lines: face indices out of range (min {int(f.min())}, max {int(f.max())}, {len(v)} vertices)")
    return v, f.astype(np.int64)


def feature_edges(
    vertices: np.ndarray,
    faces: np.ndarray,
    angle_deg: float = 30.0,
    crest: bool = True,
    crest_percentile: float = 95.0,
    weld_rel: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray]:
    """The boundary, non-manifold, sharp and (with `crest`) crest edges; see the module docstring.

    Returns (welded vertices (V', 3), edges (E, 2) int64 into them, each edge once, a < b, the
    edges of each connected feature line contiguous).
    weld_rel: vertices closer than weld_rel x the largest bounding-box side are merged first.
    """
    v, f = _mesh(vertices, faces)
    if not (np.isfinite(angle_deg) and 0 <= angle_deg <= 180):
        raise PdtError(f"sharp_edge_lines: angle_deg must be in [0, 180], got {angle_deg!r}")
    if not (np.isfinite(crest_percentile) and 0 <= crest_percentile <= 100):
        raise PdtError(f"sharp_edge_lines: crest_percentile must be in [0, 100], got {crest_percentile!r}")
    v, f, _ = weld(v, f, weld_rel)
    if len(f) == 0:
        return v, np.zeros((0, 2), dtype=np.int64)
    nf = len(f)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])  # row r belongs to face r % nf
    face_of = np.tile(np.arange(nf), 3)
    key = np.sort(directed, axis=1)
    edges, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    selected = counts != 2  # boundary (1) and non-manifold (>= 3)

    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    norm = np.linalg.norm(cross, axis=1)
    normals = np.divide(cross, norm[:, None], out=np.zeros_like(cross), where=norm[:, None] > 0)
    order = np.argsort(inverse, kind="stable")
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    two = np.flatnonzero(counts == 2)
    r1, r2 = order[start[two]], order[start[two] + 1]  # the two directed copies of each manifold edge
    f1, f2 = face_of[r1], face_of[r2]
    n1, n2 = normals[f1], normals[f2]
    same_direction = directed[r1, 0] == directed[r2, 0]  # inconsistent orientation: flip one normal
    n2 = np.where(same_direction[:, None], -n2, n2)
    cos = np.clip(np.einsum("ij,ij->i", n1, n2), -1.0, 1.0)
    valid = (norm[f1] > 0) & (norm[f2] > 0)
    selected[two[valid & (np.degrees(np.arccos(cos)) > angle_deg)]] = True

    if crest:
        selected |= _crest_edges(v, f, edges, crest_percentile)
    chosen = edges[selected].astype(np.int64)
    if len(chosen):  # group the edges of each connected feature line, for the stratified sampling
        graph = coo_matrix((np.ones(len(chosen)), (chosen[:, 0], chosen[:, 1])), shape=(len(v), len(v)))
        _, label = connected_components(graph, directed=False)
        chosen = chosen[np.argsort(label[chosen[:, 0]], kind="stable")]
    return v, chosen


def _crest_edges(v: np.ndarray, f: np.ndarray, edges: np.ndarray, percentile: float) -> np.ndarray:
    try:
        pd1, pd2, pv1, pv2, _ = igl.principal_curvature(v, f)
    except Exception:  # too small or degenerate a mesh for the quadric fit: no crest
        return np.zeros(len(edges), dtype=bool)
    pd1, pd2, pv1, pv2 = (np.asarray(a, dtype=np.float64) for a in (pd1, pd2, pv1, pv2))
    if len(pv1) != len(v) or not (np.isfinite(pv1).all() and np.isfinite(pv2).all()):
        finite = np.isfinite(pv1) & np.isfinite(pv2)
        pv1, pv2 = np.where(finite, pv1, 0.0), np.where(finite, pv2, 0.0)
        if len(pv1) != len(v):
            return np.zeros(len(edges), dtype=bool)
    first = np.abs(pv1) >= np.abs(pv2)
    k = np.where(first, pv1, pv2)
    d = np.where(first[:, None], pd1, pd2)
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    ka = np.abs(k)
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    threshold = max(np.percentile(ka, percentile), 3 * np.median(ka), 10.0 / diag if diag > 0 else np.inf)
    a, b = edges[:, 0], edges[:, 1]
    e = v[b] - v[a]
    e = e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-300)
    c45 = np.cos(np.pi / 4)
    # a vertex beaten by a neighbour across its crest is not a local maximum
    across_a = np.abs(np.einsum("ij,ij->i", e, d[a])) > c45  # b lies across a's crest
    across_b = np.abs(np.einsum("ij,ij->i", e, d[b])) > c45
    beaten = np.zeros(len(v), dtype=bool)
    beaten[a[across_a & (ka[b] > ka[a])]] = True
    beaten[b[across_b & (ka[a] > ka[b])]] = True
    crest_vertex = (ka >= threshold) & ~beaten
    return crest_vertex[a] & crest_vertex[b] & (np.sign(k[a]) == np.sign(k[b])) & ~across_a & ~across_b


def sample_edges(vertices: np.ndarray, edges: np.ndarray, samples: int, rng=None) -> np.ndarray:
    """`samples` points on the segments `edges` (E, 2), uniform by length (stratified)."""
    v = np.asarray(vertices, dtype=np.float64)
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if samples < 0:
        raise PdtError(f"sharp_edge_lines: samples must be >= 0, got {samples}")
    seg = np.linalg.norm(v[e[:, 1]] - v[e[:, 0]], axis=1) if len(e) else np.zeros(0)
    e, seg = e[seg > 0], seg[seg > 0]
    total = float(seg.sum())
    if samples == 0 or total == 0:
        return np.zeros((0, 3))
    rng = np.random.default_rng(rng)
    s = (np.arange(samples) + rng.uniform(size=samples)) * (total / samples)
    cum = np.cumsum(seg)
    idx = np.minimum(np.searchsorted(cum, s, side="right"), len(e) - 1)
    t = np.clip((s - (cum[idx] - seg[idx])) / seg[idx], 0.0, 1.0)
    p0, p1 = v[e[idx, 0]], v[e[idx, 1]]
    return p0 + t[:, None] * (p1 - p0)


def sharp_edge_lines(
    vertices: np.ndarray,
    faces: np.ndarray,
    angle_deg: float = 30.0,
    crest: bool = True,
    samples: int = 2048,
    rng=None,
    crest_percentile: float = 95.0,
    weld_rel: float = 1e-6,
) -> np.ndarray:
    """Points (samples, 3) on the boundary, non-manifold, sharp (dihedral > angle_deg) and, with
    `crest`, crest edges of a triangle mesh, uniform by length; (0, 3) when the mesh has none.
    rng: a seed or numpy Generator for the stratified draw. See the module docstring."""
    samples = int(samples)
    if samples < 0:
        raise PdtError(f"sharp_edge_lines: samples must be >= 0, got {samples}")
    v, e = feature_edges(vertices, faces, angle_deg, crest, crest_percentile, weld_rel)
    return sample_edges(v, e, samples, rng)
