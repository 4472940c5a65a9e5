"""The remeshing network as a vote on geometric keypoints, on VALIDATION meshes only.

refsnap's keypoints (the reference points feature-snapped, clustered and corner-filtered, no
network) are the proposals; the network's transformed points, feature-snapped the same way, vote:
a proposal is kept when at least K of them lie within --radius of it. K = 0 is refsnap itself.
Each variant goes through the same `pdt.remesh` (constrained QEM and the fidelity bound) and is
scored by artist-vertex recall and precision at 0.02, beside pdt's own keypoints (the default
pipeline), all from one sampling pass per mesh (the one `pdt remesh` would make: same N, steps,
seed, SGA). Inputs are the artist meshes densified as `pdt evaluate remesh` densifies them.

    python benchmarks/remesh_votes.py src/pdt/shipped/remesh-tiny.safetensors --data ../shared/data \
        --split-file lowpoly-v1 --votes 0 1 2 3 5
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_header  # noqa: E402

from pdt import api  # noqa: E402
from pdt.data.artist import load_artist_mesh  # noqa: E402
from pdt.data.splits import split_mesh_paths  # noqa: E402
from pdt.errors import PdtError  # noqa: E402
from pdt.evaluation.metrics import keypoint_recovery  # noqa: E402
from pdt.evaluation.remesh_eval import densify_artist  # noqa: E402
from pdt.geometry.io import Mesh  # noqa: E402
from pdt.remesh.app import FEATURE_SNAP, remesh, snapped_clusters  # noqa: E402
from pdt.remesh.baselines import refsnap_keypoints  # noqa: E402
from pdt.remesh.features import snap_to_features  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint")
    ap.add_argument("--data", required=True)
    ap.add_argument("--split-file", default="lowpoly-v1")
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--resolution", type=int, default=64)
    ap.add_argument("--votes", type=int, nargs="+", default=[0, 1, 2, 3, 5])
    ap.add_argument("--radius", type=float, default=None, help="vote radius, unit box (default: the clustering threshold)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--limit", type=int, default=0, help="only the first this many validation meshes")
    a = ap.parse_args()
    print_header(f"remeshing: the network as a vote on refsnap's keypoints, validation meshes: {a.checkpoint}")
    model = api.load(a.checkpoint)
    sc = model.config.sample
    radius = a.radius if a.radius is not None else sc.threshold
    paths = split_mesh_paths(a.data, a.split_file, "val")[: a.limit or None]
    names = ["pdt"] + [f"refsnap, votes >= {k}" if k else "refsnap" for k in a.votes]
    scores: dict[str, list[tuple[float, float, int]]] = {n: [] for n in names}
    skipped, t0 = [], time.time()
    for path in tqdm(paths, desc="meshes", dynamic_ncols=True):
        shape = load_artist_mesh(path, root=Path(a.data))
        try:
            dense = densify_artist(Mesh(shape.vertices, shape.faces), a.resolution)
        except PdtError as exc:
            skipped.append(f"{path.name} ({exc})")
            continue
        res = api.sample(model, dense, num_points=a.points, steps=a.steps, sga="surface", seed=a.seed)
        norm = res.normalization
        own = snapped_clusters(res.points, dense, norm, FEATURE_SNAP, sc.threshold, sc.min_cluster, True)[0]
        voters = snap_to_features(norm.apply(res.points), norm.apply(dense.vertices), dense.faces, FEATURE_SNAP)
        proposals = refsnap_keypoints(dense, sc.threshold, sc.min_cluster, a.points, a.seed)
        counts = np.array([len(x) for x in cKDTree(voters).query_ball_point(norm.apply(proposals), radius)]) \
            if len(proposals) else np.zeros(0, dtype=int)
        keypoint_sets = {"pdt": own} | {n: proposals[counts >= k] for n, k in zip(names[1:], a.votes)}
        for name, kp in keypoint_sets.items():
            out = remesh(dense, keypoints=kp).mesh
            rec = keypoint_recovery(out.vertices, shape.vertices, 0.02)
            scores[name].append((rec["recall"], rec["precision"], len(out.vertices)))
    n = len(scores["pdt"])
    print(f"{n} validation meshes ({len(skipped)} skipped: {', '.join(skipped) or 'none'}); N = {a.points}, "
          f"{a.steps} steps, seed {a.seed}, clustering ({sc.threshold}, {sc.min_cluster}), vote radius {radius}; "
          f"{time.time() - t0:.0f} s\n")
    print("| keypoints | artist_recall | artist_precision | V | recall - refsnap's | precision - refsnap's |")
    print("|---|---|---|---|---|---|")
    base = np.array(scores["refsnap"]) if "refsnap" in scores else None
    for name in names:
        s = np.array(scores[name])
        diff = "" if base is None else " | ".join(f"{d:+.4f}" for d in (s[:, :2] - base[:, :2]).mean(axis=0))
        print(f"| {name} | {s[:, 0].mean():.3f} | {s[:, 1].mean():.3f} | {s[:, 2].mean():.0f} | {diff} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
