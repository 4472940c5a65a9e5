"""How well a keypoint (remeshing) checkpoint fits shapes, read off the shapes' own meshes (no
densification): the diagnosis of a remeshing model that loses to plain QEM.

For each checkpoint, on K procedural artist-like shapes (`--seed` 0 with the training run's
data.num_shapes = the shapes it was trained on; another seed = unseen shapes) and/or a list of
mesh files (`--meshes`, keypoints = their welded unique vertices):
- recall / precision: shares of vertices with a predicted keypoint within --tol, and of
  predicted keypoints within --tol of a vertex (unit-box frame), after sampling and clustering
  with the checkpoint's own settings (surface SGA);
- point distance: the median distance of the transformed points to the nearest vertex;
- x0 error at t: the median distance between F(ref) and the network's x0 estimate from a
  freshly noised x_t at step t (unit-box frame): where the estimate is poor at high t, the
  network has not learned F from the reference features, and sampling cannot recover. For a
  regression checkpoint (model.kind=regression) it is the error of its one estimate of F(ref);
- ref error: the same for the estimate x0 = ref (no network), the baseline the network must beat;
- with --by-corner: recall split between corner vertices (|angle defect| > 0.2 rad, the vertices
  that any geometric simplifier keeps) and the others (on flat regions or along straight creases,
  where the surface alone does not show them), and the share of corners among the vertices.

Run from the repository root:
  PYTHONPATH=src .venv/bin/python benchmarks/keypoint_fit.py CKPT [CKPT ...] [--seed S] [--count K]
      [--num-shapes N] [--meshes LIST.txt] [--steps 100] [--min-cluster M [M ...]]
--min-cluster re-clusters the same sampled points with other minimum cluster sizes (tune it on
training shapes, not on the evaluation set).
"""
from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402
import torch  # noqa: E402
import trimesh  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from _common import print_header  # noqa: E402
import pdt  # noqa: E402
from pdt.data.artist import find_meshes, load_artist_mesh  # noqa: E402
from pdt.data.artist_procedural import artist_shapes  # noqa: E402
from pdt.data.dataset import ShapeDataset  # noqa: E402
from pdt.diffusion.precond import eps_model  # noqa: E402
from pdt.evaluation.metrics import keypoint_recovery  # noqa: E402
from pdt.geometry.clustering import cluster  # noqa: E402
from pdt.geometry.io import Mesh  # noqa: E402

T_PROBES = (300, 600, 900, 999)


CORNER_DEFECT = 0.2  # radians


def corner_mask(shape) -> np.ndarray:
    """(K,) bool: whether each target vertex is a corner (|angle defect| > CORNER_DEFECT) of the
    shape's welded mesh."""
    tm = trimesh.Trimesh(shape.vertices, shape.faces, process=False)
    tm.merge_vertices()
    defect = np.abs(tm.vertex_defects)
    return defect[cKDTree(tm.vertices).query(shape.targets)[1]] > CORNER_DEFECT


def fit(model, shape, steps: int, tol: float, seed: int, min_clusters=(), by_corner: bool = False
        ) -> dict[str, float]:
    tr = pdt.sample(model, Mesh(shape.vertices, shape.faces), steps=steps, seed=seed)
    norm = tr.normalization
    gt, pts, st = norm.apply(shape.targets), norm.apply(tr.points), norm.apply(tr.structure)
    out = {"point_dist": float(np.median(cKDTree(gt).query(pts)[0]))}
    out.update(keypoint_recovery(st, gt, tol))
    if by_corner:
        corner = corner_mask(shape)
        hit = cKDTree(st).query(gt)[0] <= tol if len(st) else np.zeros(len(gt), bool)
        out["corner_share"] = float(corner.mean())
        out["recall_corner"] = float(hit[corner].mean()) if corner.any() else float("nan")
        out["recall_other"] = float(hit[~corner].mean()) if (~corner).any() else float("nan")
    for m in min_clusters:  # the same points, clustered again with another minimum cluster size
        rec = keypoint_recovery(cluster(pts, model.config.sample.threshold, m).centroids, gt, tol)
        out[f"recall_m{m}"], out[f"precision_m{m}"] = rec["recall"], rec["precision"]
    # x0 estimates from freshly noised inputs (shapes are already in the unit box)
    item = ShapeDataset([shape], model.config.data.num_points).draw(0, np.random.default_rng(seed))
    s = model.config.diffusion.scale
    ref, x0, nrm = item["ref"][None], item["x0"][None] * s, item["normals"][None]
    g = torch.Generator().manual_seed(seed)
    # the estimate x0 = ref (where model.output=ref-precond starts): what the network must beat
    out["ref_err"] = float((ref * s - x0).norm(dim=-1).median() / s)
    with torch.no_grad():
        if model.config.model.kind == "regression":  # one estimate of F(ref), the same at every t
            err = float(((model.denoiser(ref, nrm) - x0).norm(dim=-1) / s).median())
            out.update({f"x0_err_t{t}": err for t in T_PROBES})
            return out
        f_ref = model.denoiser.encode(ref, nrm)
        eps = eps_model(model.denoiser, model.diffusion, model.config)  # the head as eps (model.output)
        for t in T_PROBES:
            tt = torch.tensor([t])
            x_t = model.diffusion.q_sample(x0, tt, torch.randn(x0.shape, generator=g))
            x0_hat = model.diffusion.predict_x0(x_t, tt, eps(x_t, tt, f_ref=f_ref, ref=ref))
            out[f"x0_err_t{t}"] = float(((x0_hat - x0).norm(dim=-1) / s).median())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--seed", type=int, default=0, help="procedural shapes' seed (0: the training set's)")
    ap.add_argument("--num-shapes", type=int, default=200, help="data.num_shapes of the training run")
    ap.add_argument("--count", type=int, default=24, help="procedural shapes to measure (0: none)")
    ap.add_argument("--meshes", default=None, help="a folder or list file of meshes to measure as well")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--tol", type=float, default=0.02)
    ap.add_argument("--min-cluster", type=int, nargs="*", default=[],
                    help="also report recall/precision with these minimum cluster sizes (same points)")
    ap.add_argument("--by-corner", action="store_true",
                    help="also report recall on corner vertices and on the others")
    a = ap.parse_args()
    print_header("keypoint fit")
    sets = {}
    if a.count > 0:
        sets[f"procedural seed {a.seed} (first {a.count} of {a.num_shapes})"] = artist_shapes(a.num_shapes, a.seed)[:a.count]
    if a.meshes:
        sets[f"meshes {a.meshes}"] = [load_artist_mesh(p) for p in find_meshes(a.meshes)]
    keys = ["recall", "precision", "point_dist", "ref_err"] + [f"x0_err_t{t}" for t in T_PROBES]
    keys += [f"{k}_m{m}" for m in a.min_cluster for k in ("recall", "precision")]
    keys += ["corner_share", "recall_corner", "recall_other"] if a.by_corner else []
    for name, shapes in sets.items():
        print(f"\n{name}: {len(shapes)} shapes, {a.steps} sampling steps, tolerance {a.tol}")
        print("| checkpoint | step | " + " | ".join(keys) + " |")
        print("|---" * (len(keys) + 2) + "|")
        for ck in a.checkpoints:
            model = pdt.load(ck)
            rows = [fit(model, s, a.steps, a.tol, seed=i, min_clusters=a.min_cluster, by_corner=a.by_corner)
                    for i, s in enumerate(shapes)]
            means = [np.nanmean([r[k] for r in rows]) for k in keys]
            print(f"| {ck} | {model.step} | " + " | ".join(f"{m:.3f}" for m in means) + " |", flush=True)


if __name__ == "__main__":
    main()
