"""Remeshing (paper 5.1): dense mesh -> PDT keypoints -> snapped, locked vertices -> constrained QEM.

A small model leaves its transformed points a few hundredths of the unit box off the corners and
creases they head for. So, before clustering, every transformed point is moved onto the nearest
sharp feature of the input within `feature_snap` (`pdt.remesh.features.snap_to_features`):
points that head for the same corner then coincide, and clustering with the checkpoint's threshold
and minimum size turns them into one keypoint on the corner. Of these keypoints only those at a
corner of the input are kept (`feature_rank` 3: the faces around span three plane directions).
Artist low-poly meshes have their vertices at corners (85% of those of the shipped training
meshes, densified, are), while a small model also leaves clumps on flat patches and along
creases, where a vertex only adds faces; on the training meshes this filter lifts precision from
0.28 to 0.74 for a loss of 0.02 in recall (README). An input with fewer than CORNER_SHARE of its
keypoints at corners (a sphere, a torus) counts as smooth and keeps every keypoint; smooth inputs
with a few folds or rims (cloth) do not count as smooth, and need `corners=False`. Given keypoints
are taken as exact (no feature snapping unless asked for). The keypoints are then snapped to their nearest input
vertices (deduplicated); those vertices are locked and QEM collapses every other vertex, so the
output's vertices are a subset of the input's and its faces follow the input surface. Everything
is in the input's own coordinates.

Vertices at exactly the same position are welded first: STL files store a triangle soup, and
GLB/glTF (and many OBJ exporters) split vertices along texture and normal seams. Unwelded, QEM
would see every seam as an open boundary and could not collapse across it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from pdt.errors import PdtError
from pdt.remesh.features import FEATURE_SNAP, feature_rank, snap_to_features
from pdt.geometry.io import Mesh
from pdt.geometry.qem import constrained_qem
from pdt.geometry.weld import weld
from pdt.pipeline import sample


@dataclass
class RemeshResult:
    mesh: Mesh | None  # the low-poly mesh (None for a point-cloud input)
    keypoints: np.ndarray  # (K, 3) the keypoints that were snapped to vertices, input coordinates
    locked: np.ndarray  # (L,) input vertex indices locked in QEM: those the keypoints snapped to, and
    # those added to hold --max-error (deduplicated; the first of each set of coincident input vertices)
    notes: list[str] = field(default_factory=list)
    error: float = float("nan")  # measured two-sided Hausdorff distance to the input, / its bbox diagonal
    added: int = 0  # vertices locked beyond the keypoints to stay within max_error
    intersections: int = 0  # crossing face pairs the output has beyond the input's own


MAX_ERROR = 0.01  # default two-sided Hausdorff bound of the output, as a fraction of the input's bbox diagonal
BOUND_MARGIN = 0.85  # the error is estimated on samples, which can miss the worst point by a little: aim below
CORNER_SHARE = 0.05  # below this share of keypoints at corners, an input counts as smooth (all are kept)


def snap_to_vertices(keypoints: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(K, 3) points -> sorted unique indices of their nearest vertices among (V, 3)."""
    if len(keypoints) == 0:
        return np.zeros(0, dtype=np.int64)
    _, idx = cKDTree(vertices).query(keypoints)
    return np.unique(idx).astype(np.int64)


def snapped_clusters(points: np.ndarray, mesh: Mesh, norm, radius: float, threshold: float,
                     min_cluster: int, corners: bool = True) -> tuple[np.ndarray, list[str]]:
    """(keypoints, notes) from transformed points (input coordinates): every point feature-snapped
    onto `mesh` within `radius`, then clustered, both in the unit-box frame `norm` (where the
    threshold is). With `corners` (and radius > 0), only the keypoints at corners of the input are
    kept (feature_rank 3 at `radius`) where the input has any (at least CORNER_SHARE of the
    keypoints): see the module docstring."""
    from pdt.geometry.clustering import cluster

    unit = norm.apply(points)
    if radius <= 0:
        return norm.undo(cluster(unit, threshold, min_cluster).centroids), []
    verts = norm.apply(mesh.vertices)
    unit = snap_to_features(unit, verts, mesh.faces, radius)
    kp = cluster(unit, threshold, min_cluster).centroids
    notes: list[str] = []
    if corners and len(kp):
        at_corner = feature_rank(kp, verts, mesh.faces, radius) == 3
        if at_corner.mean() >= CORNER_SHARE and at_corner.sum() >= 4:
            if not at_corner.all():
                notes.append(f"kept the {int(at_corner.sum())} of {len(kp)} keypoints that lie at corners of the "
                             "input (--all-keypoints keeps every one)")
            kp = kp[at_corner]
        else:
            notes.append(f"only {int(at_corner.sum())} of {len(kp)} keypoints lie at corners: the input looks "
                         f"smooth, so all are kept")
    return norm.undo(kp), notes


def remesh(mesh: Mesh, *, model=None, keypoints: np.ndarray | None = None, num_points: int | None = None,
           steps: int | None = None, threshold: float | None = None, min_cluster: int | None = None,
           seed: int = 0, target_faces: int | None = None, feature_snap: float | None = None,
           corners: bool = True, max_error: float | None = MAX_ERROR, progress: bool = False) -> RemeshResult:
    """Remesh `mesh` from PDT keypoints (a loaded model) or from given `keypoints` (K, 3).

    feature_snap: a radius in the input's unit-box frame; points are moved onto the nearest corner
    or crease of the input within it (predicted: every transformed point, before clustering; given:
    the keypoints), then snapped to its vertices; 0 turns it off. None: FEATURE_SNAP for predicted
    keypoints, 0 for given ones (taken as exact).
    corners: keep only the predicted keypoints at corners of the input (where it has corners; see
    the module docstring); False keeps every keypoint (`--all-keypoints`).
    max_error: hold the output within this two-sided Hausdorff distance of the input, as a fraction
    of its bounding-box diagonal, by locking more input vertices where the keypoints leave the
    surface uncovered (`bounded_qem`); 0 or None: no bound (QEM keeps the keypoints alone)."""
    if feature_snap is None:
        feature_snap = FEATURE_SNAP if keypoints is None else 0.0
    if min_cluster is not None and min_cluster < 1:
        raise PdtError(f"min_cluster (--min-cluster) must be at least 1, got {min_cluster}")
    if not (feature_snap >= 0 and np.isfinite(feature_snap)):
        raise PdtError(f"feature_snap (--feature-snap) must be a radius >= 0, got {feature_snap}")
    has_faces = mesh.faces is not None and len(mesh.faces) > 0
    if keypoints is None:
        if model is None:
            raise PdtError("remeshing needs a checkpoint (--checkpoint) or keypoints (--keypoints)")
        res = sample(model, mesh, num_points=num_points, steps=steps, sga="surface", threshold=threshold,
                     min_cluster=min_cluster, seed=seed, progress=progress)
        keypoints, notes = res.structure, list(res.notes)
        if feature_snap > 0 and has_faces:
            sc = model.config.sample
            keypoints, more = snapped_clusters(res.points, mesh, res.normalization, feature_snap,
                                               threshold or sc.threshold, min_cluster or sc.min_cluster, corners)
            notes += more
    else:
        keypoints = np.asarray(keypoints, dtype=np.float64).reshape(-1, 3)
        notes = []
        if not np.all(np.isfinite(keypoints)):
            raise PdtError("keypoints must be finite")
        if feature_snap > 0 and has_faces:
            extent = float(np.ptp(mesh.vertices, axis=0).max())
            keypoints = snap_to_features(keypoints, mesh.vertices, mesh.faces, feature_snap * extent)
    if mesh.faces is None or len(mesh.faces) == 0:
        return RemeshResult(None, keypoints, np.zeros(0, dtype=np.int64),
                            notes + ["the input is a point cloud: remeshing needs faces; only keypoints were predicted"])
    if len(keypoints) < 3:
        raise PdtError(f"only {len(keypoints)} keypoints: a mesh needs at least 3 (is the checkpoint trained?)")
    vertices, faces, inverse = weld(mesh.vertices, mesh.faces, 0.0)  # exact duplicates only
    if len(vertices) < len(mesh.vertices):
        notes.append(f"welded {len(mesh.vertices) - len(vertices)} vertices that duplicate another's position "
                     "(triangle soup or texture/normal seams)")
    if len(faces) == 0:
        raise PdtError("every face is degenerate (repeated vertices): nothing to remesh")
    locked = snap_to_vertices(keypoints, vertices)
    diagonal = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    q, locked, fid = bounded_qem(vertices, faces, locked, target_faces=target_faces,
                                 bound=BOUND_MARGIN * max_error * diagonal if max_error else np.inf)
    extra = len(q.vertices) - len(q.locked)
    if extra:
        notes.append(f"{extra} unlocked vertices could not be collapsed without a fold-over or a topology change")
    if fid.added:
        notes.append(f"kept {fid.added} more input vertices where the keypoints left the surface uncovered "
                     f"({fid.rounds} rounds), to stay within --max-error {max_error:g} of the diagonal")
    if fid.error > max_error * diagonal:
        notes.append(f"the output deviates {fid.error / diagonal:.3%} of the diagonal from the input, over the "
                     f"bound of {max_error:.3%}")
    if fid.components_out != fid.components_in:
        notes.append(f"the output has {fid.components_out} connected pieces where the input has {fid.components_in}")
    first = np.empty(len(vertices), dtype=np.int64)  # welded vertex -> its first input vertex
    first[inverse[::-1]] = np.arange(len(inverse))[::-1]
    return RemeshResult(Mesh(q.vertices, q.faces), keypoints, first[locked], notes,
                        error=fid.error / diagonal if diagonal > 0 else 0.0, added=fid.added,
                        intersections=fid.intersections)


@dataclass
class Fidelity:
    error: float  # two-sided Hausdorff distance of the output from the input (input units)
    bound: float  # the bound it was held to (input units; inf: none)
    added: int  # input vertices locked beyond the keypoints to meet it
    rounds: int  # QEM runs
    components_in: int
    components_out: int
    intersections: int  # face pairs of the output that cross (beyond the input's own)


MAX_ROUNDS = 10
FINAL_SHARE = 0.02  # the last round's QEM tolerance (a share of the bound): more vertices, rarely a stray
HAUSDORFF_SHARE = 0.6  # OpenMesh's Hausdorff module refuses collapses beyond this share of the bound (it
# watches the removed vertices only; the measurement after it catches the rest)


def bounded_qem(vertices: np.ndarray, faces: np.ndarray, locked: np.ndarray, *, target_faces: int | None = None,
                bound: float = np.inf, samples: int = 20000):
    """Constrained QEM held to a two-sided Hausdorff `bound` (input units): after each decimation the
    output is measured against the input (`pdt.remesh.fidelity.hausdorff`), and more input vertices
    are locked where it strays (input parts the output lost, output surface that cuts through air),
    where its faces cross each other (more crossing pairs than the input has) or where it lost a
    piece, until none of that is left. Output surface over air is taken at its closest input point
    (where the output should have followed the input). The locking grows where the output keeps
    straying, not everywhere: a stray point seen for the first or second time (no stray point of an
    earlier round within `bound` of it, or of one earlier round) locks its nearest unlocked vertex,
    thinned to one per `bound`-sized region; one seen in r > 2 rounds locks every unlocked vertex
    within 2**(r-3) bounds. (Locking one region changes QEM's collapse order, so new stray regions
    appear elsewhere; growing every radius each round, as this once did, locked more.) The last round
    runs QEM with a much tighter tolerance (FINAL_SHARE of the bound); if that still strays, QEM runs
    with the given locks alone at that tolerance (the added locks can be what strays: a lone locked vertex
    in a dense region pulls long faces around it over air), and if that strays too, the output is
    the input itself, so the bound always holds. Returns (QEMResult, locked indices, Fidelity)."""
    from pdt.remesh.fidelity import components, hausdorff, self_intersections

    locked = np.unique(np.asarray(locked, dtype=np.int64))
    start = len(locked)
    used = np.unique(faces)
    tree = cKDTree(vertices)
    bounded = bool(np.isfinite(bound))
    comps_in = components(faces, len(vertices))
    given = locked
    base_crossings: list[int] = []  # the input's own crossing pairs, counted once when first needed

    def measure(q):
        """(deviation, output pieces, crossing pairs beyond the input's own) of a QEM output."""
        crossing = self_intersections(q.vertices, q.faces)
        if len(crossing) and not base_crossings:
            base_crossings.append(len(self_intersections(vertices, faces)))
        extra = max(0, len(crossing) - (base_crossings[0] if base_crossings else 0))
        return (hausdorff(vertices, faces, q.vertices, q.faces, bound, samples=samples),
                components(q.faces, len(q.vertices)), extra, crossing)

    history: list[cKDTree] = []  # the stray points of each earlier round
    for rounds in range(1, MAX_ROUNDS + 1):
        # with a bound, no relaxed retries: they exist to remove every unlocked vertex, which a bound
        # does not ask for, and their wide normal turns are where crossings come from
        share = FINAL_SHARE if rounds == MAX_ROUNDS else HAUSDORFF_SHARE
        q = constrained_qem(vertices, faces, locked, target_faces=target_faces,
                            **({"tolerance": share * bound, "relax": ()} if bounded else {}))
        if not bounded:
            return q, locked, Fidelity(np.nan, bound, 0, rounds, comps_in, components(q.faces, len(q.vertices)), 0)
        dev, comps_out, extra_crossings, crossing = measure(q)
        fid = Fidelity(dev.distance, bound, len(locked) - start, rounds, comps_in, comps_out, extra_crossings)
        unlocked = np.setdiff1d(used, locked)
        if dev.distance <= bound and extra_crossings == 0 and comps_out >= comps_in:
            return q, locked, fid
        if rounds == MAX_ROUNDS or len(unlocked) == 0:
            # the locks added can be what strays (a lone locked vertex in a dense region pulls long faces
            # around it over air): the given locks alone with the tight tolerance, before giving up
            q = constrained_qem(vertices, faces, given, target_faces=target_faces, tolerance=FINAL_SHARE * bound,
                                relax=())
            dev, comps_out, extra_crossings, _ = measure(q)
            fid = Fidelity(dev.distance, bound, len(given) - start, rounds + 1, comps_in, comps_out, extra_crossings)
            if dev.distance <= bound and extra_crossings == 0 and comps_out >= comps_in:
                return q, given, fid
            return _whole(vertices, faces, locked, bound, rounds + 1, start, comps_in)  # no simplification held the bound
        # output surface over air: lock input vertices where the output should have followed the input,
        # at the closest input points (the stray point itself can lie nearer another part of the input)
        stray = [dev.far_input, dev.far_output_on_input]
        if extra_crossings:
            stray.append(q.vertices[q.faces[np.unique(crossing.ravel())]].mean(axis=1))
        if comps_out < comps_in:  # a lost piece (not seen: locked vertices keep pieces; kept as a guard)
            stray.append(vertices[used])
        pts = np.concatenate([x for x in stray if len(x)])
        seen = np.zeros(len(pts), dtype=np.int64)  # in how many earlier rounds each point strayed
        for past in history:
            seen += np.isfinite(past.query(pts, distance_upper_bound=bound)[0])
        new = _lock_more(vertices, tree, pts, seen, locked, unlocked, bound)
        history.append(cKDTree(pts))
        locked = np.union1d(locked, new)
    raise AssertionError("unreachable")


def _whole(vertices, faces, locked, bound: float, rounds: int, start: int, comps: int):
    """The input itself (of `comps` pieces) as bounded_qem's output (no simplification held the bound)."""
    from pdt.geometry.qem import QEMResult

    keep = np.unique(faces)
    index = np.full(len(vertices), -1, dtype=np.int64)
    index[keep] = np.arange(len(keep))
    q = QEMResult(vertices[keep], index[faces], keep, index[locked[index[locked] >= 0]])
    return q, keep, Fidelity(0.0, bound, len(keep) - start, rounds, comps, comps, 0)


def _lock_more(vertices, tree: cKDTree, pts: np.ndarray, seen: np.ndarray, locked: np.ndarray,
               unlocked: np.ndarray, bound: float) -> np.ndarray:
    """The input vertices to lock for the stray points `pts` (worst first), each seen straying in
    `seen` earlier rounds: the nearest unlocked vertex (thinned) for those seen at most once, every
    unlocked vertex within 2**(seen-2) bounds for the others. Where that adds nothing (all already
    locked), each point is taken as seen once more, until something is added (`unlocked` is not empty)."""
    while True:
        new = [_thin(vertices, _nearest_unlocked(tree, pts[seen <= 1], locked), bound) if (seen <= 1).any()
               else np.zeros(0, dtype=np.int64)]
        for r in np.unique(seen[seen > 1]):
            near = tree.query_ball_point(pts[seen == r], bound * 2.0 ** (r - 2))
            new.append(np.concatenate([np.asarray(x, dtype=np.int64) for x in near]))
        new = np.intersect1d(np.concatenate(new), unlocked)
        if len(new):
            return new
        seen = seen + 1


def _nearest_unlocked(tree: cKDTree, points: np.ndarray, locked: np.ndarray, k: int = 16) -> np.ndarray:
    """For each point (in the given order), its nearest vertex that is not locked (among its k nearest)."""
    k = min(k, tree.n)
    _, idx = tree.query(points, k=k)
    idx = np.asarray(idx).reshape(len(points), k)
    free = ~np.isin(idx, locked)
    has = free.any(axis=1)
    return idx[has, np.argmax(free[has], axis=1)]


def _thin(vertices: np.ndarray, candidates: np.ndarray, radius: float) -> np.ndarray:
    """Of the candidate vertex indices (worst first), those with no earlier chosen one within `radius`."""
    chosen: list[int] = []
    seen = set()
    pts = []
    for c in candidates:
        c = int(c)
        if c in seen:
            continue
        seen.add(c)
        p = vertices[c]
        if pts and np.min(np.linalg.norm(np.asarray(pts) - p, axis=1)) < radius:
            continue
        chosen.append(c)
        pts.append(p)
    return np.asarray(chosen, dtype=np.int64)
