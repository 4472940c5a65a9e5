"""Polylines from predicted line points: light deduplication, extraction, and polyline files.

The third application of the paper (5.3) moves surface samples of a garment onto its seams and
boundaries; the points are then clustered into lines "with no merging". `extract_polylines` does
that step classically, in the frame the points are given in:

1. Exact duplicates are removed; with `dedupe_radius` > 0, points closer than it are averaged
   first (`dedupe_points`: greedy balls, so a thin line stays thin and is never collapsed).
2. A radius graph joins the points closer than `radius` (default 6 x `line_spacing`, the typical
   spacing along the lines; a random sample along a line has gaps of several spacings, which the
   radius must bridge), and its minimum spanning forest is taken.
3. Spurs are pruned: a leaf branch (leaf ... first junction) shorter than `spur_length` (default
   radius) is removed, shortest first, but never so many that a junction keeps fewer than two
   branches; so the noise twigs along a line and at its ends go while the line keeps its length.
   Repeated until nothing changes.
4. Loops are closed and gaps bridged: a leaf end gets an edge to the nearest live point within
   `close_tol` (default 2 radius) that is far from it along the current graph (graph distance
   >= max(2 spur_length, 3 close_tol), or in another tree). This is the cycle that the spanning
   tree had to cut (the two ends of a sampled circle), or a gap wider than the radius inside one
   line. Where the ends overlapped, the new edge leaves a short tail, which a second pruning pass
   removes.
5. The graph is cut into paths between endpoints and junctions, plus pure cycles; each path is
   ordered by the walk, lightly smoothed (`smooth` passes of the binomial filter 1/4, 1/2, 1/4 with
   ends and junctions fixed), optionally resampled at a uniform `spacing`, and dropped when shorter
   than `min_length` (default 2 radius). Cycles (and loops from a junction back to itself) are
   `closed`; their last point is not repeated.

Measured on a circle, a segment and a helix (spacing h, Gaussian noise 0.2 h and 0.5 h per
coordinate, 20 seeds each): evenly spaced samples give the 3 curves, correctly closed/open, every
time (Hausdorff to the truth <= 2.2 h); uniformly random samples, 19 of 20 (Hausdorff <= 4.7 h;
the miss is a genuine 13 h gap in the sample, split into two polylines). The samples of a cube's
edges (`baselines.sharp_edge_lines`) give its 12 edges, those of an open cylinder's rims 2 closed
circles.

Limitations: two different lines closer than `radius` are joined (they share one tree), and a line
end within `close_tol` of another line is joined to it (a T; on garments, seams do end on other
seams or on boundaries). Side branches shorter than `spur_length` are removed. A point set
thicker than about the radius (a tube, not a line) gives parallel strands; average it first with
`dedupe_radius` near the tube width, or pass a larger `radius`. Points collapsed into tight clumps
make `line_spacing` too small: dedupe them first (`dedupe_radius`) or pass `radius`.

Steps 3 to 5 (the graph work) are in `pdt.lines.graph`. Polyline files (OBJ, PLY, JSON) are read and
written by `pdt.lines.polyline_io`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial import cKDTree

from pdt.errors import PdtError
from pdt.geometry.checks import as_points
from pdt.lines.graph import close_loops, decompose, prune_spurs, smooth_path

RADIUS_FACTOR = 6.0  # default radius = RADIUS_FACTOR x line_spacing(points)
# defaults relative to the radius (see extract_polylines)
SPUR_FACTOR = 1.0  # spur_length
MIN_LENGTH_FACTOR = 2.0  # min_length
CLOSE_FACTOR = 2.0  # close_tol


@dataclass
class Polyline:
    """An ordered polyline: points (k, 3) float64; `closed` means the last point joins the first
    (which is not repeated)."""

    points: np.ndarray
    closed: bool = False

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64)
        self.closed = bool(self.closed)

    @property
    def length(self) -> float:
        """Total length, with the closing segment of a closed polyline."""
        p = self.points
        if len(p) < 2:
            return 0.0
        total = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
        if self.closed:
            total += float(np.linalg.norm(p[-1] - p[0]))
        return total

    def __len__(self) -> int:
        return len(self.points)

    def __array__(self, dtype=None, copy=None):
        return self.points if dtype is None else self.points.astype(dtype)


# ---------------------------------------------------------------------------------------------
# checks


def _check_points(a, name: str) -> np.ndarray:
    return as_points(a, name)


def _check_length(value, name: str, allow_zero: bool = True) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PdtError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise PdtError(f"{name} must be {'>= 0' if allow_zero else '> 0'} and finite, got {value!r}")
    return v


# ---------------------------------------------------------------------------------------------
# deduplication


def dedupe_points(points: np.ndarray, radius: float) -> np.ndarray:
    """Merge points closer than `radius` (light deduplication), keeping thin lines thin.

    Greedy balls: the points are visited by decreasing number of neighbours within `radius` (ties by
    index); each point not yet taken becomes a seed and takes every untaken point within `radius`
    of it; the group is replaced by its mean. Seeds are pairwise more than `radius` apart, so a line
    sampled at a spacing above `radius` is left as it is, and a group never spans more than
    2 radius (unlike merging connected components of the radius graph, which collapses a densely
    sampled line into one point). radius = 0 removes exact duplicates only.
    Returns (M, 3) float64, M <= N, ordered by the input index of each group's seed.
    """
    p = _check_points(points, "dedupe_points: points")
    radius = _check_length(radius, "dedupe_points: radius")
    if len(p) == 0:
        return p
    _, first = np.unique(p, axis=0, return_index=True)
    p = p[np.sort(first)]  # exact duplicates removed, first occurrence kept, input order
    if radius == 0 or len(p) < 2:
        return p
    tree = cKDTree(p)
    neighbours = tree.query_ball_point(p, radius, return_sorted=False)
    counts = np.array([len(nb) for nb in neighbours])
    if counts.max() == 1:
        return p
    order = np.lexsort((np.arange(len(p)), -counts))
    taken = np.zeros(len(p), dtype=bool)
    seeds, means = [], []
    for i in order:
        if taken[i]:
            continue
        nb = np.asarray(neighbours[i], dtype=np.int64)
        nb = nb[~taken[nb]]
        taken[nb] = True
        seeds.append(i)
        means.append(p[nb].mean(axis=0))
    means = np.asarray(means)
    return means[np.argsort(seeds, kind="stable")]


# ---------------------------------------------------------------------------------------------
# extraction


def extract_polylines(
    points: np.ndarray,
    radius: float | None = None,
    min_length: float | None = None,
    spur_length: float | None = None,
    close_tol: float | None = None,
    smooth: int = 2,
    spacing: float | None = None,
    dedupe_radius: float = 0.0,
) -> list[Polyline]:
    """Polylines through predicted line points (N, 3); see the module docstring for the steps.

    radius: neighbourhood graph radius; default 6 x `line_spacing` (after deduplication).
    min_length: polylines shorter than this are dropped (default 2 radius).
    spur_length: leaf branches shorter than this are pruned at junctions (default radius).
    close_tol: a leaf end joins the nearest point this close that is far along the graph: closes
        loops and bridges gaps (default 2 radius; 0 disables).
    smooth: passes of the binomial smoothing filter (ends and junctions fixed); 0 for none.
    spacing: if given, each polyline is resampled at this uniform arc-length spacing.
    dedupe_radius: points closer than this are averaged first (`dedupe_points`); 0 removes exact
        duplicates only.
    Returns the polylines, longest first. With dedupe_radius = 0 the result does not depend on the
    order of the points (they are sorted first). Raises PdtError for an empty or non-finite input or a
    bad setting.
    """
    p = _check_points(points, "extract_polylines: points")
    if len(p) == 0:
        raise PdtError("extract_polylines: no points given")
    if isinstance(smooth, bool) or not isinstance(smooth, (int, np.integer)) or smooth < 0:
        raise PdtError(f"extract_polylines: smooth must be an integer >= 0, got {smooth!r}")
    settings = {"radius": radius, "min_length": min_length, "spur_length": spur_length, "close_tol": close_tol, "spacing": spacing}
    for name, value in settings.items():
        if value is not None:
            _check_length(value, f"extract_polylines: {name}", allow_zero=name not in ("radius", "spacing"))
    _check_length(dedupe_radius, "extract_polylines: dedupe_radius")
    p = dedupe_points(p, dedupe_radius)
    p = p[np.lexsort(p.T[::-1])]  # a canonical order: the result does not depend on the input order
    if len(p) < 2:
        return []
    radius = RADIUS_FACTOR * line_spacing(p) if radius is None else float(radius)
    if radius <= 0:
        return []  # cannot happen for two distinct points, kept for safety
    min_length = MIN_LENGTH_FACTOR * radius if min_length is None else float(min_length)
    spur_length = SPUR_FACTOR * radius if spur_length is None else float(spur_length)
    close_tol = CLOSE_FACTOR * radius if close_tol is None else float(close_tol)

    n = len(p)
    tree = cKDTree(p)
    pairs = tree.query_pairs(radius, output_type="ndarray")
    adj: list[set[int]] = [set() for _ in range(n)]
    if len(pairs):
        w = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)  # > 0: no exact duplicates left
        mst = minimum_spanning_tree(coo_matrix((w, (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()).tocoo()
        for a, b in zip(mst.row.tolist(), mst.col.tolist()):
            adj[a].add(b)
            adj[b].add(a)
    alive = np.ones(n, dtype=bool)
    prune_spurs(adj, alive, p, spur_length)
    if close_tol > 0:
        if close_loops(adj, alive, p, tree, close_tol, max(2 * spur_length, 3 * close_tol)):
            prune_spurs(adj, alive, p, spur_length)

    polylines = []
    for path, closed, anchored in decompose(adj, alive):
        q = smooth_path(p[path], closed, anchored, smooth)
        if spacing is not None:
            q = resample_polyline(q, closed, spacing)
        line = Polyline(q, closed)
        if line.length >= min_length:
            polylines.append(line)
    polylines.sort(key=lambda line: -line.length)
    return polylines


def line_spacing(points: np.ndarray, k: int = 8) -> float:
    """Typical spacing of points sampled along lines: the median distance to the k-th nearest
    neighbour divided by k / 2 (along a line the k-th neighbour lies about k / 2 spacings away, half
    the neighbours on each side). Unlike the nearest-neighbour distance, this is not fooled by the
    random gaps of a random sample (whose median nearest-neighbour distance is a third of the mean
    spacing). Returns 0 for fewer than two distinct points."""
    p = _check_points(points, "line_spacing: points")
    p = np.unique(p, axis=0) if len(p) else p
    if len(p) < 2:
        return 0.0
    k = max(1, min(int(k), len(p) - 1))
    d, _ = cKDTree(p).query(p, k=k + 1)
    return float(np.median(d[:, k]) / max(1.0, k / 2))


def resample_polyline(points: np.ndarray, closed: bool, spacing: float, at_most: bool = False) -> np.ndarray:
    """Points at a uniform arc-length spacing (as close to `spacing` as a whole number of segments
    allows, or with `at_most` no farther apart than `spacing`) along an ordered polyline; an open one
    keeps both ends, a closed one its first point (and at least three)."""
    q = _check_points(points, "resample_polyline: points")
    spacing = _check_length(spacing, "resample_polyline: spacing", allow_zero=False)
    if len(q) < 2:
        return q
    ring = np.concatenate([q, q[:1]]) if closed else q
    seg = np.linalg.norm(np.diff(ring, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total == 0:
        return q[:1]
    count = max(1, int(np.ceil(total / spacing) if at_most else round(total / spacing)))
    if closed:
        count = max(count, 3)
        t = np.linspace(0.0, total, count, endpoint=False)
    else:
        t = np.linspace(0.0, total, count + 1)
    return np.stack([np.interp(t, s, ring[:, k]) for k in range(3)], axis=1)
