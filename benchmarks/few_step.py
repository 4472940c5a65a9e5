"""Quality against network evaluations: each task's shipped model on that task's VALIDATION shapes,
sampled with respaced DDPM, DDIM and DPM-Solver++(2M) at 1000, 250, 100, 50, 25 and 10 steps (one
network evaluation a step; SGA Jacobian-free, so it adds none), everything else at the model's
defaults. One table per task, with the wall time per shape of the whole job (sampling, clustering and
the application's pipeline up to its metric), then the cheapest setting whose headline score is
within 2% (relative) of DDPM at 1000 steps.

remesh: the first --shapes meshes of the `val` part of lowpoly-v1 (densified at --resolution, as
        `pdt evaluate remesh` does), `pdt remesh`'s pipeline at its defaults; headline = mean of
        artist-vertex recall and precision at 0.02.
joints: the first --shapes characters of the `val` part of rigs-v1, `pdt rig`'s joints and bones;
        headline = IoU at 0.1 (precision and recall beside it).
lines:  --shapes procedural garments of seed 2001 (the tuning set of the shipped lines model; the
        12 shared garments are the test set and are not read), `pdt lines`; headline = mean of F at
        0.01 and 0.02.

The test splits are never read. Writes nothing but stdout (tee it into benchmarks/results/).

    python benchmarks/few_step.py --data ../shared/data --tasks remesh joints lines --shapes 4
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_header  # noqa: E402

from pdt import api  # noqa: E402
from pdt.geometry.io import Mesh  # noqa: E402
from pdt.shipped import builtin_checkpoint  # noqa: E402

SHIPPED_TASK = {"remesh": "remesh", "joints": "rig", "lines": "lines"}  # this script's task -> pdt.shipped's
WITHIN = 0.02


def remesh_shapes(a):
    from pdt.data.artist import load_artist_mesh
    from pdt.data.splits import split_mesh_paths
    from pdt.evaluation.remesh_eval import densify_artist

    out = []
    for p in split_mesh_paths(a.data, "lowpoly-v1", "val")[: a.shapes]:
        shape = load_artist_mesh(p, root=Path(a.data))
        artist = Mesh(shape.vertices, shape.faces)
        out.append((shape.name, artist, densify_artist(artist, a.resolution)))
    return out


def remesh_run(model, item, steps, seed):
    from pdt.remesh.app import remesh
    from pdt.evaluation.metrics import keypoint_recovery

    _, artist, dense = item
    out = remesh(dense, model=model, steps=steps, seed=seed).mesh
    rec = keypoint_recovery(out.vertices, artist.vertices, 0.02)
    return {"recall": rec["recall"], "precision": rec["precision"], "V": float(len(out.vertices))}


def joints_shapes(a):
    from pdt.data.rigged import rigged_characters

    return [(s.name, s, r) for s, r in rigged_characters(Path(a.data) / "rigs", split="val", split_file="rigs-v1")][: a.shapes]


def joints_run(model, item, steps, seed):
    from pdt.evaluation.joints_eval import JointsEvalOptions, measure, predict

    _, shape, rig = item
    o = JointsEvalOptions(steps=steps, seed=seed, extra_tolerances=())
    joints, bones = predict("pdt", shape, {"pdt": model}, o)
    m = measure(joints, bones, shape, rig, o)
    return {"IoU": m["IoU"], "precision": m["precision"], "recall": m["recall"], "#joints": m["#joints"]}


def lines_shapes(a):
    from pdt.data.procedural_garments import garment_shapes_procedural

    return [(s.name, s) for s in garment_shapes_procedural(a.shapes, 2001)]


def lines_run(model, item, steps, seed):
    from pdt.lines.app import extract_lines
    from pdt.evaluation.line_metrics import line_metrics

    _, shape = item
    res = extract_lines(Mesh(shape.vertices, shape.faces), model=model, steps=steps, seed=seed)
    m = line_metrics(res.points, shape.targets, (0.01, 0.02))
    return {"F@0.01": m["F@0.01"], "F@0.02": m["F@0.02"], "#points": float(len(res.points))}


TASKS = {
    "remesh": (remesh_shapes, remesh_run, ("recall", "precision")),
    "joints": (joints_shapes, joints_run, ("IoU",)),
    "lines": (lines_shapes, lines_run, ("F@0.01", "F@0.02")),
}


def study(task: str, a) -> None:
    shapes_fn, run, head = TASKS[task]
    model = api.load(a.checkpoint.get(task) or builtin_checkpoint(SHIPPED_TASK[task]))
    sc = model.config.sample
    default = (sc.sampler, sc.steps or model.diffusion.T)
    items = shapes_fn(a)
    print(f"\n## {task}: {len(items)} validation shapes ({', '.join(i[0] for i in items)}); the model's default "
          f"is {default[0]} at {default[1]} steps", flush=True)
    rows = []
    for sampler in a.samplers:
        for nfe in a.nfe:
            if sampler != "ddpm" and nfe > a.ode_max and not a.all_full:
                continue  # the ODE solvers are for few steps: at many they only re-solve the ODE that DDPM samples
            sc.sampler = sampler
            scores, t0 = [], time.perf_counter()
            for item in items:
                scores.append(run(model, item, nfe, a.seed))
            per = (time.perf_counter() - t0) / len(items)
            mean = {k: float(np.mean([s[k] for s in scores])) for k in scores[0]}
            rows.append((sampler, nfe, mean, float(np.mean([mean[h] for h in head])), per))
            print(f"  {sampler} {nfe}: headline {rows[-1][3]:.4f}, {per:.2f} s a shape", flush=True)
    sc.sampler = default[0]
    keys = list(rows[0][2])
    print(f"\n| sampler | NFE | {' | '.join(keys)} | headline ({' + '.join(head)}) | s / shape |")
    print("|---|---|" + "---|" * (len(keys) + 2))
    for sampler, nfe, mean, h, per in rows:
        cells = [f"{mean[k]:.1f}" if k in ("V", "#joints", "#points") else f"{mean[k]:.3f}" for k in keys]
        print(f"| {sampler} | {nfe} | {' | '.join(cells)} | {h:.4f} | {per:.2f} |")
    ref = next((r for r in rows if r[0] == "ddpm" and r[1] == max(a.nfe)), None)
    if ref is None:
        return
    ok = [r for r in rows if r[3] >= (1 - WITHIN) * ref[3]]
    best = min(ok, key=lambda r: (r[1], -r[3]))
    print(f"\nreference: ddpm at {ref[1]} steps, headline {ref[3]:.4f}, {ref[4]:.2f} s a shape")
    print(f"cheapest within {WITHIN:.0%}: {best[0]} at {best[1]} steps, headline {best[3]:.4f} "
          f"({best[3] / ref[3] - 1:+.1%}), {best[4]:.2f} s a shape")
    cur = next((r for r in rows if (r[0], r[1]) == default), None)
    if cur is not None:
        print(f"the current default ({default[0]} at {default[1]}): headline {cur[3]:.4f} ({cur[3] / ref[3] - 1:+.1%})")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="../shared/data", help="the folder holding lowpoly/, lowpoly_extra/ and rigs/")
    ap.add_argument("--tasks", nargs="+", choices=list(TASKS), default=list(TASKS))
    ap.add_argument("--shapes", type=int, default=4, help="validation shapes per task")
    ap.add_argument("--nfe", type=int, nargs="+", default=[1000, 250, 100, 50, 25, 10])
    ap.add_argument("--samplers", nargs="+", default=["ddpm", "ddim", "dpmpp2m"])
    ap.add_argument("--ode-max", type=int, default=100, help="run DDIM and DPM-Solver++ only up to this many steps")
    ap.add_argument("--all-full", action="store_true", help="run DDIM and DPM-Solver++ at every --nfe")
    ap.add_argument("--shapes-per-task", nargs=2, action="append", metavar=("TASK", "K"), default=[],
                    help="another number of validation shapes for one task (e.g. lines 2: it samples N = 4096)")
    ap.add_argument("--resolution", type=int, default=64, help="remesh: the densify grid")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--checkpoint", nargs=2, action="append", metavar=("TASK", "PATH"), default=[],
                    help="another checkpoint for a task (default: the shipped ones)")
    a = ap.parse_args()
    a.checkpoint = dict(a.checkpoint)
    per_task = {t: int(k) for t, k in a.shapes_per_task}
    print_header("few-step sampling: quality against network evaluations on validation shapes")
    shapes = a.shapes
    for task in a.tasks:
        a.shapes = per_task.get(task, shapes)
        study(task, a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
