"""Tune a joints or lines model's inference settings on VALIDATION shapes only.

Every validation shape is transformed once per (N reference points, sampling steps, sampler); the
transformed points are then post-processed with every setting of the grid, so the grid costs
almost nothing beyond the sampling. The test split is never read here.

joints: val = the `val` part of a fixed split of rigged characters (--data, --split-file) plus
        --procedural unseen procedural characters (seed --procedural-seed); grid = clustering
        threshold x min cluster size (x --core, x --centres, x --passes); scored by IoU / precision /
        recall at 0.1 and 0.05. `--real-split train` scores the real TRAINING characters instead, to
        see how well a model fits what it trained on; never use it to choose a setting.
lines:  val = --procedural unseen procedural garments (seed --procedural-seed; the 12 shared
        GarmentCode garments are the test set and are never read here); grid = the density
        filter (keep a line point with at least K others within R, see pdt.lines.app); scored by
        F at 0.01 and 0.02.

Prints one table per (N, steps, sampler, SGA step --rho) and the best setting by the mean of the two headline
scores (joints: also the earlier rules of docs/rigging.md, and with --margin-rule the setting with the largest
smaller margin over the two targets, IoU >= best classical baseline's + 0.10 and precision >= 0.75, on the
real val characters), and writes nothing but stdout (tee it into benchmarks/results/).

    python benchmarks/clustering_tuning.py joints CKPT --data ../shared/data/rigs --split-file rigs-v1 \
        --procedural 10 --points 512 1024 --steps 100 1000
    python benchmarks/clustering_tuning.py lines CKPT --procedural 12 --points 1024 2048 4096 --steps 100
"""
from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_header  # noqa: E402

from pdt import api  # noqa: E402
from pdt.diffusion.samplers import SAMPLERS  # noqa: E402
from pdt.geometry.io import Mesh  # noqa: E402


def joints_shapes(a):
    from pdt.data.characters import characters
    from pdt.data.rigged import rigged_characters

    real = [s for s, _ in rigged_characters(a.data, split=a.real_split, split_file=a.split_file)] if a.data else []
    if a.real_limit:
        real = real[:a.real_limit]
    proc = [s for s, _ in characters(a.procedural, a.procedural_seed)] if a.procedural else []
    return {f"real {a.real_split}": real, "procedural val": proc}


def lines_shapes(a):
    from pdt.data.procedural_garments import garment_shapes_procedural

    return {"procedural val": garment_shapes_procedural(a.procedural, a.procedural_seed)}


def densest_centres(pts, clusters, radius):
    """Each cluster's centre as the mean of its points within `radius` of its densest point (the point
    with the most cluster neighbours within `radius`), instead of the mean of all its points: a clump
    that a thin chain of stragglers joins to another keeps its centre on the clump."""
    from scipy.spatial import cKDTree

    out = []
    for k in range(len(clusters)):
        p = pts[clusters.labels == k]
        tree = cKDTree(p)
        counts = np.array([len(x) for x in tree.query_ball_point(p, radius)])
        near = tree.query_ball_point(p[int(np.argmax(counts))], radius)
        out.append(p[near].mean(axis=0))
    return np.asarray(out).reshape(-1, 3)


def ensemble_spec(text: str) -> tuple[int, bool, int]:
    """'K' / 'Km' (K passes, half of them mirrored) pool the passes' points; 'KvV' / 'KmvV' cluster each
    pass alone and keep a joint where at least V passes put one within --vote-radius."""
    import re

    m = re.fullmatch(r"(\d+)(m?)(?:v(\d+))?", text)
    k, mirror, votes = (int(m[1]), bool(m[2]), int(m[3] or 0)) if m else (0, False, 0)
    if k < 1 or (mirror and k % 2) or votes > k:
        raise SystemExit(f"--passes {text}: K[m][vV], K >= 1 (even where mirrored), V <= K")
    return k, mirror, votes


def voted_centres(centres: list[np.ndarray], radius: float, votes: int) -> np.ndarray:
    """Pool the passes' joints, link those within `radius`, keep a group that `votes` passes or more
    share; its centre is the mean of its joints."""
    from pdt.geometry.clustering import cluster

    pooled = np.concatenate(centres)
    owner = np.concatenate([np.full(len(c), i) for i, c in enumerate(centres)])
    groups = cluster(pooled, radius, 1)
    keep = [k for k in range(len(groups)) if len(set(owner[groups.labels == k])) >= votes]
    return np.asarray([pooled[groups.labels == k].mean(axis=0) for k in keep]).reshape(-1, 3)


def pass_names(spec) -> list[tuple[str, int]]:
    """The passes of an ensemble: ('plain', i) or ('mirror', i) for i < K; mirrored ones alternate."""
    k, mirror = spec[:2]
    return [("mirror" if mirror and i % 2 else "plain", i) for i in range(k)]


def sample_passes(model, shape, n, steps, sga, seed, specs, sampler=None):
    """The sampled points of each pass any ensemble in `specs` needs: ('plain', i) uses seed + i on the
    mesh as it is, ('mirror', i) seed + i on the mesh mirrored in x (winding flipped so that it stays
    outward), its points mirrored back."""
    need = {p for spec in specs for p in pass_names(spec)}
    flip = np.array([-1.0, 1.0, 1.0])
    out = {}
    for kind, i in sorted(need):
        mesh = Mesh(shape.vertices, shape.faces) if kind == "plain" else \
            Mesh(shape.vertices * flip, shape.faces[:, ::-1].copy())
        pts = api.sample(model, mesh, num_points=n, steps=steps, sga=sga, seed=seed + i, sampler=sampler).points
        out[kind, i] = pts if kind == "plain" else pts * flip
    return out


def ensemble_points(passes, spec):
    return np.concatenate([passes[p] for p in pass_names(spec)])


def joint_centres(pts, setting):
    from pdt.geometry.clustering import cluster
    from pdt.lines.app import density_filter

    thr, minc, core, centre = setting
    kept = density_filter(pts, thr, core)  # core > 0: only points with >= core others within thr take part
    cl = cluster(kept, thr, minc)
    return cl.centroids if centre == "centroid" else densest_centres(kept, cl, thr)


def ensemble_scores(runs, shape, setting, spec, vote_radius):
    k, _, votes = spec
    if not votes:  # pooled: the min cluster and core count scale with the passes
        thr, minc, core, centre = setting
        return joints_scores(ensemble_points(runs, spec), shape, (thr, minc * k, core * k, centre))
    centres = [joint_centres(runs[p], setting) for p in pass_names(spec)]
    return joints_scores(None, shape, setting, centres=voted_centres(centres, vote_radius, votes))


def ensemble_model(first, others):
    """A PDTModel whose denoiser averages the heads of `first` and `others` (pdt.models.ensemble)."""
    from pdt.models.ensemble import Ensemble, check_members
    from pdt.pipeline import PDTModel

    check_members([first.config] + [m.config for m in others])
    net = Ensemble([first.denoiser] + [m.denoiser for m in others]).eval()
    return PDTModel(first.config, net, first.diffusion, first.step, first.device)


def baseline_floor(groups) -> float:
    """The IoU target on the first group of shapes: the best classical baseline's mean IoU + 0.10
    (`pdt evaluate joints`'s baselines: skeleton always, teasar where the skeletor extra is installed)."""
    import importlib.util

    from pdt.evaluation.joint_metrics import joint_metrics
    from pdt.evaluation.joints_eval import JointsEvalOptions, predict

    methods = ["skeleton"] + (["teasar"] if importlib.util.find_spec("skeletor") else [])
    name, shapes = next(iter(groups.items()))
    best = 0.0
    for method in methods:
        iou = float(np.mean([joint_metrics(predict(method, s, {}, JointsEvalOptions())[0], s.targets, 0.1)["IoU"]
                             for s in shapes]))
        print(f"{method} baseline on {name}: IoU {iou:.3f}")
        best = max(best, iou)
    return best + 0.10


def joints_scores(pts, shape, setting, centres=None):
    from pdt.evaluation.joint_metrics import joint_metrics

    c = joint_centres(pts, setting) if centres is None else centres
    m1, m5 = joint_metrics(c, shape.targets, 0.1), joint_metrics(c, shape.targets, 0.05)
    return {"IoU": m1["IoU"], "P": m1["precision"], "R": m1["recall"], "IoU@.05": m5["IoU"],
            "P@.05": m5["precision"], "#j": float(len(c)), "#true": float(len(shape.targets))}


def lines_scores(pts, shape, setting):
    from pdt.lines.app import density_filter, dedupe_points
    from pdt.evaluation.line_metrics import line_metrics

    radius, k = setting
    kept = dedupe_points(density_filter(pts, radius, k), 0.002) if k else dedupe_points(pts, 0.002)
    m = line_metrics(kept, shape.targets, (0.01, 0.02))
    return {"F@.01": m["F@0.01"], "P@.01": m["precision@0.01"], "R@.01": m["recall@0.01"], "F@.02": m["F@0.02"],
            "#pts": float(len(kept))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("task", choices=["joints", "lines"])
    ap.add_argument("checkpoint")
    ap.add_argument("--data", default=None)
    ap.add_argument("--split-file", default="rigs-v1")
    ap.add_argument("--real-split", choices=["val", "train"], default="val",
                    help="joints: the part of the split the real characters come from; 'train' measures how "
                         "well a model fits the characters it trained on (never for choosing settings)")
    ap.add_argument("--real-limit", type=int, default=0, help="joints: only the first this many real characters")
    ap.add_argument("--procedural", type=int, default=10)
    ap.add_argument("--procedural-seed", type=int, default=2001)
    ap.add_argument("--points", type=int, nargs="+", default=[512])
    ap.add_argument("--steps", type=int, nargs="+", default=[100])
    ap.add_argument("--samplers", nargs="+", default=[None], choices=SAMPLERS,
                    help="samplers to compare (default: the checkpoint's own)")
    ap.add_argument("--rho", type=float, nargs="+", default=[None],
                    help="SGA step sizes to sample with (0 = unguided; default: the checkpoint's sample.sga_rho)")
    ap.add_argument("--thresholds", type=float, nargs="+", default=[0.01, 0.015, 0.02, 0.03, 0.04])
    ap.add_argument("--min-cluster", type=float, nargs="+", default=[1, 2, 4, 8, 16, 32],
                    help="joints: smallest cluster, as a count at N = 512 (scaled by N / 512)")
    ap.add_argument("--core", type=int, nargs="+", default=[0],
                    help="joints: only points with at least this many others within the threshold are clustered (0: all)")
    ap.add_argument("--centres", nargs="+", choices=["centroid", "densest"], default=["centroid"],
                    help="joints: a cluster's centre: the mean of its points, or of those near its densest point")
    ap.add_argument("--radii", type=float, nargs="+", default=[0.005, 0.01])
    ap.add_argument("--neighbours", type=int, nargs="+", default=[0, 2, 4, 8])
    ap.add_argument("--passes", nargs="+", default=["1"],
                    help="joints: test-time ensembles of sampling passes (seeds seed, seed+1, ...): 'K' K "
                         "plain passes, 'Km' half of them on the x-mirrored mesh (mirrored back), pooled and "
                         "clustered with the min cluster times K; 'KvV' / 'KmvV' each pass clustered alone, a "
                         "joint kept where V passes agree (--vote-radius); '1' a single pass")
    ap.add_argument("--vote-radius", type=float, default=0.04,
                    help="joints, voted ensembles: passes' joints within this distance are one joint")
    ap.add_argument("--ensemble", nargs="+", default=[], metavar="CKPT",
                    help="more checkpoints whose denoisers are averaged with the first one's at every step "
                         "(pdt.models.ensemble)")
    ap.add_argument("--margin-rule", action="store_true",
                    help="joints: also run the classical baselines (skeleton, and teasar where skeletor is "
                         "installed) on the first group and print the setting with the largest smaller margin "
                         "over the issue's two targets there: IoU at least the best baseline's + 0.10, "
                         "precision at least 0.75")
    ap.add_argument("--seed", type=int, nargs="+", default=[0],
                    help="sampling seeds; with several, every character is sampled once per seed and the "
                         "table's means run over characters and seeds together (the rule's seed spread)")
    a = ap.parse_args()
    where = "validation shapes" if a.task == "lines" or a.real_split == "val" else "real TRAINING characters (a fit check)"
    print_header(f"{a.task} inference tuning on {where}: {a.checkpoint}")
    model = api.load(a.checkpoint)
    print(f"checkpoint step {model.step}, trained N = {model.config.data.num_points}")
    if a.ensemble:
        model = ensemble_model(model, [api.load(p) for p in a.ensemble])
        print(f"averaged with {len(a.ensemble)} more: " + ", ".join(a.ensemble))
    groups = joints_shapes(a) if a.task == "joints" else lines_shapes(a)
    score = joints_scores if a.task == "joints" else lines_scores
    head = ("IoU", "P") if a.task == "joints" else ("F@.01", "F@.02")
    sga = "inward" if a.task == "joints" else "surface"
    sharp_done = False
    iou_floor = baseline_floor(groups) if a.task == "joints" and a.margin_rule else None
    for n, steps, sampler, rho in itertools.product(a.points, a.steps, a.samplers, a.rho):
        if a.task == "joints":
            specs = [ensemble_spec(p) for p in a.passes]
            grid = [(t, max(1, int(round(m * n / 512))), k, c) for t in a.thresholds for m in a.min_cluster
                    for k in a.core for c in a.centres]
            if a.passes != ["1"]:  # (setting, ensemble)
                grid = [g + (p,) for p in a.passes for g in grid]
        else:
            grid = [(r, k) for r in a.radii for k in a.neighbours if k or r == a.radii[0]]
        t0, results = time.time(), {}
        for name, shapes in groups.items():
            rows = []
            for shape, seed in itertools.product(shapes, a.seed):
                if a.task == "joints" and a.passes != ["1"]:
                    runs = sample_passes(model, shape, n, steps, sga, seed, specs, sampler)
                    rows.append([ensemble_scores(runs, shape, g[:4], ensemble_spec(g[4]), a.vote_radius) for g in grid])
                    continue
                res = api.sample(model, Mesh(shape.vertices, shape.faces), num_points=n, steps=steps, sga=sga,
                                 seed=seed, sampler=sampler, rho=rho)
                rows.append([score(res.points, shape, g) for g in grid])
            results[name] = rows
        per = (time.time() - t0) / max(1, len(a.seed) * sum(len(s) for s in groups.values()))
        if a.task == "lines" and not sharp_done:  # the classical baseline on the same shapes, once
            from pdt.evaluation.line_metrics import line_metrics
            from pdt.lines.baselines import sharp_edge_lines

            sharp_done = True
            for name, shapes in groups.items():
                ms = [line_metrics(sharp_edge_lines(s.vertices, s.faces, angle_deg=30.0, samples=2048, rng=a.seed[0]),
                                   s.targets, (0.01, 0.02)) for s in shapes]
                print(f"\nsharp baseline on {name}: F@.01 {np.mean([m['F@0.01'] for m in ms]):.3f}, "
                      f"F@.02 {np.mean([m['F@0.02'] for m in ms]):.3f}")
        how = ("" if sampler is None else f", sampler {sampler}") + ("" if rho is None else f", SGA rho {rho:g}")
        print(f"\n## N = {n}, {steps} steps{how} ({per:.1f} s a shape to sample)")
        results = {name: rows for name, rows in results.items() if rows}
        keys = list(next(iter(results.values()))[0][0].keys())
        print("| setting | " + " | ".join(f"{g}: {k}" for g in results for k in keys) + " |")
        print("|---|" + "---|" * (len(keys) * len(results)))
        best, best_val, best_iou, best_iou_val, best_rule, best_rule_val = None, -1.0, None, -1.0, None, -1.0
        best_margin, best_margin_val = None, -np.inf
        for i, g in enumerate(grid):
            cells, main = [], []
            for name, rows in results.items():
                mean = {k: float(np.mean([r[i][k] for r in rows])) for k in keys}
                cells += [f"{mean[k]:.1f}" if k.startswith("#") else f"{mean[k]:.3f}" for k in keys]
                main.append(np.mean([mean[h] for h in head]))
            print(f"| {g} | " + " | ".join(cells) + " |")
            first = {k: float(np.mean([r[i][k] for r in next(iter(results.values()))])) for k in keys}
            if main[0] > best_val:  # the first group (real val where there is one) decides
                best, best_val = g, main[0]
            if a.task == "joints" and first["P"] >= 0.75 and first["IoU"] > best_iou_val:
                best_iou, best_iou_val = g, first["IoU"]
            if a.task == "joints" and first["P"] >= 0.75:  # the selection rule of docs/rigging.md
                both = float(np.mean([np.mean([r[i]["IoU"] for r in rows]) for rows in results.values()]))
                if both > best_rule_val:
                    best_rule, best_rule_val = g, both
            if iou_floor is not None:
                margin = min(first["IoU"] - iou_floor, first["P"] - 0.75)
                if margin > best_margin_val:
                    best_margin, best_margin_val = g, margin
        print(f"best on {next(iter(results))} by mean of {' and '.join(head)}: {best} ({best_val:.3f})")
        if a.task == "joints":
            print(f"best IoU on {next(iter(results))} with precision >= 0.75: {best_iou} ({best_iou_val:.3f})")
            print(f"best mean IoU over {' and '.join(results)} with {next(iter(results))} precision >= 0.75: "
                  f"{best_rule} ({best_rule_val:.3f})")
        if iou_floor is not None:
            print(f"largest smaller margin over the targets on {next(iter(results))} (IoU >= {iou_floor:.3f}, "
                  f"P >= 0.75): {best_margin} ({best_margin_val:+.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
