"""Ablations of the paper's section 6.4 on the built-in task (procedural polyhedra, tiny preset).

1. Noise schedule (6.4.1): identical tiny models trained with the linear, warmup and exponential
   schedules for the same number of steps; on the training shapes: clusters after thresholding
   against the true vertex count, keypoint recall / precision, and how tight the points are.
2. SGA (6.4.2): the exponential model sampled with and without surface SGA: distance of the
   keypoints (and of all points) to the surface, recall / precision.

    PYTHONPATH=src .venv/bin/python benchmarks/ablations.py [--steps 800] [--out runs/ablations]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parents[1] / "src"))
from pdt import api  # noqa: E402
from pdt.config import load_config  # noqa: E402
from pdt.data.procedural import procedural_shapes  # noqa: E402
from pdt.evaluation import keypoint_recovery  # noqa: E402
from pdt.geometry.clustering import cluster  # noqa: E402
from pdt.geometry.io import Mesh  # noqa: E402
from pdt.geometry.proximity import SurfaceQuery  # noqa: E402


def shape_stats(model, shape, sga, seed, threshold=0.02):
    res = api.sample(model, Mesh(shape.vertices, shape.faces), sga=sga, seed=seed, min_cluster=1)
    d_pts = np.linalg.norm(res.points[:, None] - shape.targets[None], axis=-1).min(1)
    all_clusters = cluster(res.points, threshold, 1)
    big = cluster(res.points, threshold, 5)
    rec05 = keypoint_recovery(big.centroids, shape.targets, 0.05)
    rec02 = keypoint_recovery(big.centroids, shape.targets, 0.02)
    q = SurfaceQuery(shape.vertices, shape.faces)
    kp_dist = np.sqrt(q.closest(big.centroids)[1]) if len(big.centroids) else np.array([np.nan])
    pt_dist = np.sqrt(q.closest(res.points)[1])
    return {"vertices": len(shape.targets), "clusters": len(all_clusters.sizes), "clusters>=5": len(big.sizes),
            "recall@0.05": rec05["recall"], "precision@0.05": rec05["precision"], "recall@0.02": rec02["recall"],
            "precision@0.02": rec02["precision"], "median point-vertex": float(np.median(d_pts)),
            "keypoint-surface mean": float(np.mean(kp_dist)), "keypoint-surface max": float(np.max(kp_dist)),
            "point-surface mean": float(np.mean(pt_dist))}


def table(rows: dict[str, dict[str, float]], keys: list[str]) -> str:
    out = "| run | " + " | ".join(keys) + " |\n|---|" + "---|" * len(keys) + "\n"
    for name, r in rows.items():
        out += f"| {name} | " + " | ".join(f"{r[k]:.4g}" for k in keys) + " |\n"
    return out


def mean_stats(model, shapes, sga):
    per = [shape_stats(model, s, sga, i) for i, s in enumerate(shapes)]
    return {k: float(np.mean([p[k] for p in per])) for k in per[0]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=800)
    p.add_argument("--out", default="runs/ablations")
    a = p.parse_args()
    print(f"command: {' '.join(sys.argv)}")
    models = {}
    for schedule in ("linear", "warmup", "exponential"):
        t0 = time.time()
        cfg = load_config("tiny", [f"train.steps={a.steps}", f"diffusion.schedule={schedule}"])
        models[schedule] = api.load(api.train(cfg, Path(a.out) / schedule, progress=False))
        print(f"trained {schedule}: {a.steps} steps in {time.time() - t0:.0f} s", flush=True)
    shapes = procedural_shapes(cfg.data.num_shapes, cfg.data.seed)
    print(f"\n## Noise schedule (mean over the {len(shapes)} training shapes, no SGA, 1000 DDPM steps, "
          f"threshold 0.02; true vertices per shape: {[len(s.targets) for s in shapes]})\n")
    rows = {s: mean_stats(m, shapes, "none") for s, m in models.items()}
    print(table(rows, ["vertices", "clusters", "clusters>=5", "recall@0.05", "precision@0.05", "recall@0.02",
                       "precision@0.02", "median point-vertex"]))
    print("## SGA (exponential model; mean over the training shapes)\n")
    rows = {f"SGA {sga}": mean_stats(models["exponential"], shapes, sga) for sga in ("none", "surface")}
    print(table(rows, ["keypoint-surface mean", "keypoint-surface max", "point-surface mean", "recall@0.05",
                       "precision@0.05"]))


if __name__ == "__main__":
    main()
