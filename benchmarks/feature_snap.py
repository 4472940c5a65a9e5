"""Feature snapping for remeshing: how much it recovers, and how much of that is the network's.

On a list of artist meshes, each densified (winding number + marching cubes at --resolution, as
`pdt evaluate remesh` does), keypoints are snapped to the dense mesh's vertices and scored against
the artist vertices (recall / precision within --tol in the unit box; the locked vertices, which
the constrained QEM keeps exactly). Two modes:

- `--noise S [S ...]`: keypoints = the artist vertices moved by Gaussian noise of these RMS
  lengths, with and without `snap_to_features` at each `--radius` (no network: this tunes the
  radius against a known error; run it on training meshes);
- `--checkpoint CKPT`: for each `--min-cluster`, the checkpoint's transformed points and, as the
  no-network control, PDT's reference points themselves, each feature-snapped at `--radius` and
  clustered at the checkpoint's threshold, with all keypoints and with only those at corners of the
  input (`feature_rank` 3, what `pdt remesh` keeps). Where pdt leads the reference points, the
  network adds something beyond the geometry. Also: the share of the artist vertices themselves
  that lie at corners of the densified mesh.

Run from the repository root:
  PYTHONPATH=src .venv/bin/python benchmarks/feature_snap.py LIST.txt --noise 0 0.04 0.06
  PYTHONPATH=src .venv/bin/python benchmarks/feature_snap.py LIST.txt --checkpoint CKPT --min-cluster 3 5 8
"""
from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402

from _common import print_header  # noqa: E402
import pdt  # noqa: E402
from pdt.remesh.app import snap_to_vertices  # noqa: E402
from pdt.data.artist import find_meshes, load_artist_mesh  # noqa: E402
from pdt.evaluation.metrics import keypoint_recovery  # noqa: E402
from pdt.remesh.baselines import oracle_reference  # noqa: E402
from pdt.errors import PdtError  # noqa: E402
from pdt.geometry.clustering import cluster  # noqa: E402
from pdt.geometry.densify import densify  # noqa: E402
from pdt.remesh.features import feature_rank, snap_to_features  # noqa: E402
from pdt.geometry.io import Mesh  # noqa: E402


def dense_of(shape, resolution: int) -> Mesh:
    try:
        return Mesh(*densify(shape.vertices, shape.faces, resolution=resolution))
    except PdtError:  # an open sheet: thickened, as the evaluation does
        return Mesh(*densify(shape.vertices, shape.faces, resolution=resolution, shell=1.0))


def score(keypoints: np.ndarray, dense: Mesh, targets: np.ndarray, tol: float) -> tuple[float, float, int]:
    if len(keypoints) == 0:
        return 0.0, 0.0, 0
    locked = dense.vertices[snap_to_vertices(keypoints, dense.vertices)]
    r = keypoint_recovery(locked, targets, tol)
    return r["recall"], r["precision"], len(locked)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("meshes", help="a folder or list file of artist meshes")
    ap.add_argument("--noise", type=float, nargs="*", default=None, help="RMS noise lengths (unit box)")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--radius", type=float, nargs="+", default=[0.08])
    ap.add_argument("--min-cluster", type=int, nargs="+", default=[3])
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--resolution", type=int, default=64)
    ap.add_argument("--tol", type=float, default=0.02)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    if (a.noise is None) == (a.checkpoint is None):
        ap.error("give exactly one of --noise and --checkpoint")
    print_header("feature snapping")
    shapes = [load_artist_mesh(p) for p in find_meshes(a.meshes)]
    dense = [dense_of(s, a.resolution) for s in shapes]
    print(f"{len(shapes)} meshes from {a.meshes}, densified at {a.resolution}; tolerance {a.tol}; seed {a.seed}")
    rows: dict[str, list] = {}
    rng = np.random.default_rng(a.seed)
    model = pdt.load(a.checkpoint) if a.checkpoint else None
    for shape, d in zip(shapes, dense):
        gt = shape.targets
        if model is None:
            for sigma in a.noise:
                kp = gt + rng.normal(0.0, sigma / np.sqrt(3.0), gt.shape)
                rows.setdefault(f"noise {sigma:g}, no snapping", []).append(score(kp, d, gt, a.tol))
                for r in a.radius:
                    moved = snap_to_features(kp, d.vertices, d.faces, r)
                    rows.setdefault(f"noise {sigma:g}, radius {r:g}", []).append(score(moved, d, gt, a.tol))
            continue
        for r in a.radius:
            rows.setdefault(f"artist vertices at corners (radius {r:g}): share", []).append(
                (np.mean(feature_rank(gt, d.vertices, d.faces, r) == 3), np.nan, len(gt)))
        tr = pdt.sample(model, d, num_points=a.points, steps=a.steps, seed=a.seed)
        ref = oracle_reference(d, a.points, a.seed)
        th = model.config.sample.threshold
        for r in a.radius:
            sp, sr = (snap_to_features(x, d.vertices, d.faces, r) for x in (tr.points, ref))
            for m in a.min_cluster:
                for name, snapped in (("pdt", sp), ("reference points", sr)):
                    kp = cluster(snapped, th, m).centroids
                    rows.setdefault(f"{name}, radius {r:g}, min-cluster {m}", []).append(score(kp, d, gt, a.tol))
                    corner = feature_rank(kp, d.vertices, d.faces, r) == 3
                    rows.setdefault(f"{name}, radius {r:g}, min-cluster {m}, corners only", []).append(
                        score(kp[corner], d, gt, a.tol))
        for m in a.min_cluster:
            rows.setdefault(f"pdt, no snapping, min-cluster {m}", []).append(
                score(cluster(tr.points, th, m).centroids, d, gt, a.tol))
    print("\n| keypoints | recall | precision | locked vertices |\n|---|---|---|---|")
    for name, vals in rows.items():
        m = np.mean(vals, axis=0)
        prec = f"{m[1]:.3f}" if np.isfinite(m[1]) else "-"
        print(f"| {name} | {m[0]:.3f} | {prec} | {m[2]:.0f} |")


if __name__ == "__main__":
    main()
