"""Fit the learned joint-clump filter (pdt.rigging.joint_filter) on TRAINING characters and choose
its setting on VALIDATION characters. The test split is never read here.

Every shape is sampled once (N = --points, --steps, seed --seed, SGA inward; the points are kept in
--cache so that a rerun costs only the grid). For every clustering setting (threshold x min
cluster) a filter is fitted on the clumps of the training shapes, labelled by the evaluation's own
Hungarian hits at 0.1: the real training characters of --split-file, --train-procedural procedural
characters and --train-critters few-joint ones of seed --train-seed (the joints recipe's training
set draws from the same seed). Then each cut-off of --cutoffs is scored on the real validation
characters and --procedural procedural ones of seed --procedural-seed, by the rule of
docs/rigging.md: the best mean of real-val and procedural-val IoU among settings whose real-val
precision is at least 0.75. Cut-off 0 is the plain clustering (no filter).

    python benchmarks/joints_filter.py src/pdt/shipped/joints-w192.safetensors --data ../shared/data/rigs \
        --cache runs/joints-filter

The filter is a logistic regression on a few numbers per clump that the sampling pass already
gives: its size (absolute and relative to the shape's median clump), how tight it is, how spread
out its reference points are and how far they travelled, its distance to the nearest other clump,
to the nearest reference point (the references lie on the medial axis) and to the surface, whether
it is inside the body, and how many clumps the shape has (unit-box frame). On the shipped weights it
did not beat the plain clustering (benchmarks/results/joints_val_filter.txt, docs/rigging.md), so it
is not part of pdt.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import cKDTree
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_header  # noqa: E402

from pdt import api  # noqa: E402
from pdt.evaluation.joint_metrics import hit_flags, joint_metrics  # noqa: E402
from pdt.geometry.clustering import cluster  # noqa: E402
from pdt.geometry.io import Mesh  # noqa: E402
from pdt.geometry.normalize import fit_unit_box  # noqa: E402
from pdt.geometry.proximity import SurfaceQuery  # noqa: E402

FEATURES = ("log_size", "log_relative_size", "radius", "ref_spread", "travel", "nearest_clump",
            "nearest_reference", "depth", "inside", "log_clumps")


def cluster_features(points: np.ndarray, references: np.ndarray, labels: np.ndarray, vertices: np.ndarray,
                     faces: np.ndarray) -> np.ndarray:
    """(K, len(FEATURES)) float64 features of the K clumps of one sampling pass.

    points, references: (N, 3) the sampled points and their reference points, in the mesh's frame;
    labels: (N,) clump index per point (-1: not in a kept clump), clumps numbered 0..K-1 as
    `pdt.geometry.clustering.cluster` numbers them; vertices, faces: the input mesh.
    """
    labels = np.asarray(labels, dtype=np.int64)
    k = int(labels.max()) + 1 if len(labels) else 0
    if k == 0:
        return np.zeros((0, len(FEATURES)))
    norm = fit_unit_box(vertices)
    pts, refs, verts = norm.apply(points), norm.apply(references), norm.apply(vertices)
    kept = labels >= 0
    sizes = np.bincount(labels[kept], minlength=k).astype(np.float64)
    centres = np.zeros((k, 3))
    np.add.at(centres, labels[kept], pts[kept])
    centres /= sizes[:, None]
    ref_centres = np.zeros((k, 3))
    np.add.at(ref_centres, labels[kept], refs[kept])
    ref_centres /= sizes[:, None]

    def rms(values: np.ndarray, around: np.ndarray) -> np.ndarray:
        sq = np.zeros(k)
        np.add.at(sq, labels[kept], np.sum((values[kept] - around[labels[kept]]) ** 2, axis=1))
        return np.sqrt(sq / sizes)

    travel = np.zeros(k)
    np.add.at(travel, labels[kept], np.linalg.norm(refs[kept] - centres[labels[kept]], axis=1))
    travel /= sizes
    if k > 1:
        nearest_clump = cKDTree(centres).query(centres, k=2)[0][:, 1]
    else:
        nearest_clump = np.full(1, np.sqrt(3.0))
    nearest_ref = cKDTree(refs).query(centres)[0]
    surface = SurfaceQuery(verts, np.asarray(faces, dtype=np.int64))
    depth = np.sqrt(surface.closest(centres)[1])
    inside = surface.inside(centres).astype(np.float64)
    return np.column_stack([
        np.log(sizes), np.log(sizes / np.median(sizes)), rms(pts, centres), rms(refs, ref_centres), travel,
        nearest_clump, nearest_ref, depth, inside, np.full(k, np.log(k)),
    ])


@dataclass
class JointFilter:
    """p(hit) = sigmoid(((features - mean) / std) . weights + bias); a clump is kept when p >= cutoff."""

    mean: np.ndarray
    std: np.ndarray
    weights: np.ndarray
    bias: float
    cutoff: float = 0.5

    def probabilities(self, features: np.ndarray) -> np.ndarray:
        z = (np.asarray(features, dtype=np.float64) - self.mean) / self.std
        return 1.0 / (1.0 + np.exp(-(z @ self.weights + self.bias)))

    def keep(self, features: np.ndarray) -> np.ndarray:
        """(K,) bool: the clumps to keep."""
        return self.probabilities(features) >= self.cutoff


def fit_joint_filter(features: np.ndarray, hits: np.ndarray, l2: float = 1.0,
                     sample_weight: np.ndarray | None = None) -> JointFilter:
    """Logistic regression of `hits` (K,) bool on `features` (K, F), L2-penalised (`l2` times half
    the squared weights, the bias free), fitted exactly by L-BFGS; cutoff 0.5."""
    x = np.asarray(features, dtype=np.float64)
    y = np.asarray(hits, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != len(FEATURES) or len(x) != len(y) or len(x) < 2:
        raise ValueError(f"fit_joint_filter needs features (K, {len(FEATURES)}) and K hit flags, K >= 2")
    if y.min() == y.max():
        raise ValueError("fit_joint_filter needs both hits and misses among the clumps")
    w = np.ones(len(y)) if sample_weight is None else np.asarray(sample_weight, dtype=np.float64)
    mean, std = x.mean(axis=0), x.std(axis=0)
    std = np.where(std > 1e-12, std, 1.0)
    z = (x - mean) / std

    def loss(theta):
        logits = z @ theta[:-1] + theta[-1]
        p = 1.0 / (1.0 + np.exp(-logits))
        nll = np.sum(w * (np.logaddexp(0.0, logits) - y * logits))
        grad = np.concatenate([z.T @ (w * (p - y)) + l2 * theta[:-1], [np.sum(w * (p - y))]])
        return nll + 0.5 * l2 * float(theta[:-1] @ theta[:-1]), grad

    res = minimize(loss, np.zeros(z.shape[1] + 1), jac=True, method="L-BFGS-B")
    return JointFilter(mean, std, res.x[:-1], float(res.x[-1]))


def shape_groups(a) -> dict[str, list]:
    from pdt.data.characters import character_shapes
    from pdt.data.characters.critters import FEW_JOINT_KINDS
    from pdt.data.rigged import rigged_characters

    def real(split):
        return [s for s, _ in rigged_characters(a.data, split=split, split_file=a.split_file)]

    return {
        "train real": real("train"),
        "train procedural": character_shapes(a.train_procedural, a.train_seed),
        "train critters": character_shapes(a.train_critters, a.train_seed, kinds=FEW_JOINT_KINDS),
        "val real": real("val"),
        "val procedural": character_shapes(a.procedural, a.procedural_seed),
    }


def sampled(model, shape, a, cache: Path | None, key: str):
    """(points, references) of one sampling pass, from --cache when it holds this shape."""
    f = cache / f"{key}.npz" if cache else None
    if f is not None and f.exists():
        d = np.load(f)
        if np.array_equal(d["vertices"], shape.vertices):
            return d["points"], d["refs"]
    r = api.sample(model, Mesh(shape.vertices, shape.faces), num_points=a.points, steps=a.steps, sga="inward",
                   seed=a.seed)
    if f is not None:
        np.savez(f, points=r.points, refs=r.reference, vertices=shape.vertices)
    return r.points, r.reference


def clumps(points, refs, shape, threshold, min_cluster):
    cl = cluster(points, threshold, min_cluster)
    return cl.centroids, cluster_features(points, refs, cl.labels, shape.vertices, shape.faces)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint")
    ap.add_argument("--data", required=True, help="the shared rigged characters (../shared/data/rigs)")
    ap.add_argument("--split-file", default="rigs-v1")
    ap.add_argument("--train-procedural", type=int, default=40)
    ap.add_argument("--train-critters", type=int, default=10)
    ap.add_argument("--train-seed", type=int, default=0)
    ap.add_argument("--procedural", type=int, default=10)
    ap.add_argument("--procedural-seed", type=int, default=2001)
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--thresholds", type=float, nargs="+", default=[0.015, 0.02])
    ap.add_argument("--min-cluster", type=int, nargs="+", default=[4, 8, 12],
                    help="smallest clump, as a count at the N sampled (not scaled)")
    ap.add_argument("--cutoffs", type=float, nargs="+", default=[0, 0.3, 0.4, 0.5, 0.6, 0.7])
    ap.add_argument("--l2", type=float, default=1.0)
    ap.add_argument("--real-weight", type=float, default=1.0,
                    help="weight of a real training character's clumps in the fit (procedural ones weigh 1)")
    ap.add_argument("--cache", default=None, help="folder for the sampled points (made if missing)")
    a = ap.parse_args()
    print_header(f"joint-clump filter: fit on training characters, chosen on validation: {a.checkpoint}")
    model = api.load(a.checkpoint)
    cache = Path(a.cache) if a.cache else None
    if cache:
        cache.mkdir(parents=True, exist_ok=True)
    groups = shape_groups(a)
    t0 = time.time()
    runs = {g: [sampled(model, s, a, cache, f"{g.replace(' ', '-')}-{i:03d}")
                for i, s in enumerate(tqdm(shapes, desc=g, dynamic_ncols=True))] for g, shapes in groups.items()}
    print(f"sampled {sum(len(v) for v in runs.values())} shapes in {time.time() - t0:.0f} s "
          f"(N = {a.points}, {a.steps} steps, seed {a.seed})")
    best, best_value = None, -1.0
    for thr in a.thresholds:
        for minc in a.min_cluster:
            per = {g: [clumps(p, r, s, thr, minc) for (p, r), s in zip(runs[g], groups[g])] for g in groups}
            xs, ys, ws = [], [], []
            for g in ("train real", "train procedural", "train critters"):
                for (centres, feats), s in zip(per[g], groups[g]):
                    xs.append(feats)
                    ys.append(hit_flags(centres, s.targets, 0.1))
                    ws.append(np.full(len(feats), a.real_weight if g == "train real" else 1.0))
            filt = fit_joint_filter(np.concatenate(xs), np.concatenate(ys), l2=a.l2, sample_weight=np.concatenate(ws))
            y = np.concatenate(ys)
            print(f"\n## threshold {thr}, min cluster {minc}: fitted on {len(y)} training clumps "
                  f"({y.mean():.2f} hits)")
            print("weights (standardised): " + ", ".join(f"{n} {w:+.2f}" for n, w in zip(FEATURES, filt.weights)))
            print("| cut-off | val real IoU | P | R | #joints | IoU@.05 | val procedural IoU | P | #joints | rule |")
            print("|---|---|---|---|---|---|---|---|---|---|")
            for cut in a.cutoffs:
                filt.cutoff = cut
                scores = {}
                for g in ("val real", "val procedural"):
                    ms = []
                    for (centres, feats), s in zip(per[g], groups[g]):
                        kept = centres[filt.keep(feats)] if cut > 0 else centres
                        ms.append((joint_metrics(kept, s.targets, 0.1), joint_metrics(kept, s.targets, 0.05)))
                    scores[g] = {k: float(np.mean([m[0][k] for m in ms])) for k in ("IoU", "precision", "recall",
                                                                                   "num_pred")}
                    scores[g]["IoU@.05"] = float(np.mean([m[1]["IoU"] for m in ms]))
                r, p = scores["val real"], scores["val procedural"]
                rule = (r["IoU"] + p["IoU"]) / 2 if r["precision"] >= 0.75 else float("nan")
                print(f"| {cut} | {r['IoU']:.3f} | {r['precision']:.3f} | {r['recall']:.3f} | {r['num_pred']:.1f} | "
                      f"{r['IoU@.05']:.3f} | {p['IoU']:.3f} | {p['precision']:.3f} | {p['num_pred']:.1f} | "
                      f"{rule:.3f} |")
                if rule == rule and rule > best_value:
                    best, best_value = (thr, minc, cut), rule
    print(f"\nbest mean IoU over val real and val procedural with val real precision >= 0.75: "
          f"threshold, min cluster, cut-off = {best} ({best_value:.3f}); cut-off 0 is no filter")
    return 0


if __name__ == "__main__":
    sys.exit(main())
