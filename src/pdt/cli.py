"""The `pdt` command. Each verb is a thin main over a function of `pdt.api`.

Bad input raises PdtError deep down; here it becomes one line on stderr and exit status 1.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from pdt.errors import PdtError


def _train(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.config import load_config

    cfg = load_config(a.config, a.set)
    path = api.train(cfg, a.out, resume=a.resume, device=a.device, progress=not a.quiet)
    print(f"checkpoint: {path}")
    return 0


def _sample(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.geometry.io import load_mesh

    mesh = load_mesh(a.input)  # fail on bad input before loading the model
    model = api.load(a.checkpoint, device=a.device)
    res = api.sample(model, mesh, num_points=a.points, steps=a.steps, sampler=a.sampler,
                     sga="none" if a.no_sga else None, rho=a.rho, exact_sga=a.exact_sga or None, seed=a.seed, threshold=a.threshold, min_cluster=a.min_cluster,
                     trajectory_every=a.trajectory_every if a.trajectory else 0, progress=not a.quiet)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    written = write_transform(res, Path(a.out), extra={"input": str(a.input), "checkpoint": str(a.checkpoint)})
    print(f"{len(res.points)} points -> {len(res.structure)} structure points; wrote {', '.join(str(p) for p in written)}")
    return 0


def write_transform(res, out: Path, extra: dict | None = None) -> list[Path]:
    """Write a Transform into directory `out`: points.ply, structure.ply, structure.json [, trajectory.npz]."""
    from pdt.geometry.io import atomic_write, save_points_ply

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    p = out / "points.ply"
    save_points_ply(p, res.points, {"ref_x": res.reference[:, 0], "ref_y": res.reference[:, 1],
                                    "ref_z": res.reference[:, 2], "cluster": res.labels})
    paths.append(p)
    p = out / "structure.ply"
    save_points_ply(p, res.structure, {"size": res.cluster_sizes})
    paths.append(p)
    doc = dict(extra or {}, structure=res.structure.tolist(), cluster_sizes=res.cluster_sizes.tolist(),
               num_points=len(res.points), notes=res.notes, normalization=res.normalization.to_dict())
    p = out / "structure.json"
    atomic_write(p, lambda tmp: tmp.write_text(json.dumps(doc, indent=1)))
    paths.append(p)
    if res.trajectory_x:
        p = out / "trajectory.npz"
        arrays = dict(t=np.asarray(res.trajectory_t), x=np.stack(res.trajectory_x).astype(np.float32),
                      x0=np.stack(res.trajectory_x0).astype(np.float32), reference=res.reference.astype(np.float32))

        def write_npz(tmp: Path) -> None:
            with open(tmp, "wb") as f:  # a file object: np.savez would append ".npz" to a name
                np.savez_compressed(f, **arrays)

        atomic_write(p, write_npz)
        paths.append(p)
    return paths


def _demo(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.config import load_config
    from pdt.data.procedural import procedural_shapes
    from pdt.evaluation import keypoint_recovery
    from pdt.geometry.io import Mesh, save_mesh

    out = Path(a.out)
    cfg = load_config("tiny", [f"train.max_minutes={a.minutes}", "train.steps=100000"])
    print(f"[1/3] training the 'tiny' preset for {a.minutes} min on {cfg.data.num_shapes} procedural polyhedra -> {out}")
    ckpt = api.train(cfg, out / "run", progress=not a.quiet)
    model = api.load(ckpt)
    shape = procedural_shapes(cfg.data.num_shapes, cfg.data.seed)[0]
    mesh_path = out / "input.obj"
    save_mesh(mesh_path, Mesh(shape.vertices, shape.faces))
    print(f"[2/3] transforming training shape 0 ({len(shape.targets)} vertices) with {model.diffusion.T} DDPM steps")
    res = api.sample(model, Mesh(shape.vertices, shape.faces), seed=a.seed, trajectory_every=50, progress=not a.quiet)
    written = write_transform(res, out / "sample", extra={"input": str(mesh_path), "checkpoint": str(ckpt)})
    rec = keypoint_recovery(res.structure, shape.targets, 0.05)
    print(f"[3/3] {len(res.points)} points -> {len(res.structure)} clusters after {model.step} training steps; "
          f"vertices recovered within 0.05: {rec['recall']:.0%}, keypoints near a vertex: {rec['precision']:.0%}")
    print("outputs:\n  " + "\n  ".join(str(p) for p in [mesh_path, ckpt, *written]))
    return 0


def _remesh(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.apps.remesh import remesh
    from pdt.geometry.io import load_mesh, load_points_ply, save_mesh, save_points_ply

    out = Path(a.out)
    if out.suffix.lower() not in (".obj", ".ply", ".glb"):
        raise PdtError(f"-o {out}: the output must end in .obj, .ply or .glb")
    mesh = load_mesh(a.input)
    keypoints = None
    if a.keypoints:
        keypoints = load_mesh(a.keypoints).vertices if not a.keypoints.endswith(".ply") else load_points_ply(a.keypoints)[0]
    model = None
    if keypoints is None:
        if not a.checkpoint:
            from pdt.checkpoints import builtin_checkpoint

            a.checkpoint = builtin_checkpoint("remesh")
            if not a.quiet:
                print(f"note: no --checkpoint: using the built-in one ({a.checkpoint.name}; its scores are in the "
                      "README)", file=sys.stderr)
        model = api.load(a.checkpoint, device=a.device)
    res = remesh(mesh, model=model, keypoints=keypoints, num_points=a.points, steps=a.steps, threshold=a.threshold,
                 min_cluster=a.min_cluster, seed=a.seed, target_faces=a.target_faces, feature_snap=a.feature_snap,
                 corners=not a.all_keypoints, progress=not a.quiet)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    kp_path = out.with_suffix(".keypoints.ply")
    save_points_ply(kp_path, res.keypoints)
    if res.mesh is None:
        raise PdtError(f"{a.input} is a point cloud: remeshing needs faces; wrote the predicted keypoints to {kp_path}")
    out.parent.mkdir(parents=True, exist_ok=True)
    save_mesh(out, res.mesh)
    print(f"{len(mesh.vertices)} vertices -> {len(res.keypoints)} keypoints -> {len(res.mesh.vertices)} vertices, "
          f"{len(res.mesh.faces)} faces; wrote {out} and {kp_path}")
    return 0


def _evaluate(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.data.artist import find_meshes
    from pdt.evaluation.remesh_eval import EvalOptions, evaluate

    paths = find_meshes(a.data)[: a.limit or None]
    if not paths:
        raise PdtError(f"--data {a.data}: no meshes found")
    methods = (["pdt"] if a.checkpoint else []) + list(a.baseline or ["qem", "isotropic", "voxel", "artist"])
    model = api.load(a.checkpoint, device=a.device) if a.checkpoint else None
    o = EvalOptions(resolution=a.resolution, num_points=a.points, steps=a.steps, seed=a.seed,
                    threshold=a.threshold, min_cluster=a.min_cluster, feature_snap=a.feature_snap,
                    corners=not a.all_keypoints)
    report = Path(a.out)
    report.parent.mkdir(parents=True, exist_ok=True)
    means = evaluate(paths, methods, model, o, report, root=Path(a.data) if Path(a.data).is_dir() else None,
                     progress=not a.quiet)
    print(report.read_text())
    print(f"wrote {report} and {report.with_suffix('.csv')} ({len(paths)} shapes, methods {', '.join(means)})")
    return 0


def _rig(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.apps.rig import rig, rig_format, write_rig
    from pdt.geometry.io import load_mesh, load_points_ply, save_points_ply

    out = Path(a.out)
    fmt = rig_format(out, a.format)
    if not out.parent.is_dir():
        raise PdtError(f"-o {out}: directory {out.parent} does not exist")
    mesh = load_mesh(a.input)
    joints = None
    if a.joints:
        joints = load_points_ply(a.joints)[0] if a.joints.lower().endswith(".ply") else load_mesh(a.joints).vertices
    model = api.load(a.checkpoint, device=a.device) if a.checkpoint and joints is None else None
    res = rig(mesh, model=model, joints=joints, num_points=a.points, steps=a.steps, threshold=a.threshold,
              seed=a.seed, weights=a.weights, progress=not a.quiet)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    jp = out.with_suffix(".joints.ply")
    save_points_ply(jp, res.joints)
    if res.rig is None:
        raise PdtError(f"{a.input} is a point cloud: a skeleton needs faces; wrote the predicted joints to {jp}")
    written = write_rig(res, out, fmt)
    print(f"{len(mesh.vertices)} vertices -> {len(res.joints)} joints, {len(res.rig.bones)} bones, root "
          f"{res.rig.names[res.rig.root]!r}; wrote " + ", ".join(str(p) for p in [*written, jp]))
    return 0


def _evaluate_joints(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.data.rigged import rigged_characters
    from pdt.evaluation.joints_eval import JointsEvalOptions, evaluate

    chars = rigged_characters(a.data, split=a.split, seed=a.data_seed, test_fraction=a.test_fraction)
    chars = chars[: a.limit or None]
    models = {}
    if a.checkpoint:
        models["pdt"] = api.load(a.checkpoint, device=a.device)
    if a.regression:
        models["regression"] = api.load(a.regression, device=a.device)
        if models["regression"].config.model.kind != "regression":
            raise PdtError(f"--regression {a.regression}: not a regression checkpoint (model.kind is "
                           f"{models['regression'].config.model.kind!r})")
    methods = list(models) + list(a.baseline or ["skeleton"])
    o = JointsEvalOptions(num_points=a.points, steps=a.steps, seed=a.seed, tolerance=a.tolerance)
    report = Path(a.out)
    report.parent.mkdir(parents=True, exist_ok=True)
    means = evaluate(chars, methods, models, o, report, progress=not a.quiet, source=str(a.data))
    print(report.read_text())
    print(f"wrote {report} and {report.with_suffix('.csv')} ({len(chars)} characters, methods {', '.join(means)})")
    return 0


def _lines(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.apps.lines import LINE_FORMATS, extract_lines
    from pdt.geometry.io import load_mesh, load_points_ply, save_points_ply
    from pdt.lines.polyline_io import write_polylines

    out = Path(a.out)
    if out.suffix.lower() not in LINE_FORMATS:
        raise PdtError(f"-o {out}: the output must end in {', '.join(LINE_FORMATS)}")
    if not out.parent.is_dir():
        raise PdtError(f"-o {out}: directory {out.parent} does not exist")
    mesh = load_mesh(a.input)
    given = None
    if a.points_file:
        given = (load_points_ply(a.points_file)[0] if a.points_file.lower().endswith(".ply")
                 else load_mesh(a.points_file).vertices)
    model = api.load(a.checkpoint, device=a.device) if a.checkpoint and given is None else None
    res = extract_lines(mesh, model=model, points=given, num_points=a.points, steps=a.steps, seed=a.seed,
                        progress=not a.quiet)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    pp = out.with_suffix(".points.ply")
    save_points_ply(pp, res.points)
    write_polylines(out, res.polylines)
    closed = sum(pl.closed for pl in res.polylines)
    print(f"{len(res.raw_points)} points -> {len(res.points)} line points -> {len(res.polylines)} polylines "
          f"({closed} closed); wrote {out} and {pp}")
    return 0


def _evaluate_lines(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.data.garments import garment_shapes
    from pdt.evaluation.lines_eval import LinesEvalOptions, evaluate

    shapes = garment_shapes(a.data, seed=a.seed)[: a.limit or None]
    model = api.load(a.checkpoint, device=a.device) if a.checkpoint else None
    methods = (["pdt"] if model else []) + list(a.baseline or ["sharp"])
    o = LinesEvalOptions(points=a.points or [model.config.data.num_points if model else 2048], steps=a.steps,
                         seed=a.seed)
    report = Path(a.out)
    report.parent.mkdir(parents=True, exist_ok=True)
    means = evaluate(shapes, methods, model, o, report, progress=not a.quiet, source=str(a.data))
    print(report.read_text())
    print(f"wrote {report} and {report.with_suffix('.csv')} ({len(shapes)} garments, methods {', '.join(means)})")
    return 0


def _view(a: argparse.Namespace) -> int:
    from pdt.viz.viewer import view

    out = view(a.files, a.out, layout=a.layout, title=a.title)
    print(f"wrote {out} (open it in a browser; it needs no network)")
    return 0


def _export(a: argparse.Namespace) -> int:
    from pdt.checkpoint import export_weights

    out = export_weights(a.checkpoint, a.out, a.set)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB, EMA weights only; from "
          f"{Path(a.checkpoint).stat().st_size / 1e6:.1f} MB)")
    return 0


def _render(a: argparse.Namespace) -> int:
    from pdt.viz.render import compare, render

    if a.compare:
        out = compare([(Path(f).name, [f]) for f in a.files], a.out, view=a.view, size=a.size)
    else:
        out = render(a.files, a.out, view=a.view, size=a.size, layout=a.layout, x0=a.x0, fit=a.fit)
    print(f"wrote {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from pdt.config import preset_names

    p = argparse.ArgumentParser(prog="pdt", description="Point distribution transformation with diffusion models.")
    sub = p.add_subparsers(dest="verb", required=True)

    t = sub.add_parser("train", help="train a model", description="Train a model from a preset or a JSON config.")
    t.add_argument("config", help=f"preset ({', '.join(preset_names())}) or a JSON config file")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override, e.g. train.steps=500")
    t.add_argument("--out", default="runs/pdt", help="output directory (checkpoint, log.jsonl)")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.safetensors")
    t.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(fn=_train)

    s = sub.add_parser("sample", help="transform one shape", description=(
        "Transform the surface samples of INPUT (a mesh, or a point cloud where no SGA needs faces) and "
        "cluster them into structure points. Writes OUT/points.ply, OUT/structure.ply, OUT/structure.json "
        "and, with --trajectory, OUT/trajectory.npz, all in the input's coordinates."))
    s.add_argument("input")
    s.add_argument("--checkpoint", required=True)
    s.add_argument("-o", "--out", required=True, help="output directory")
    s.add_argument("--steps", type=int, default=None, help="number of sampling steps (default: the checkpoint's, all T)")
    s.add_argument("--sampler", choices=["ddpm", "ddim"], default=None)
    s.add_argument("--no-sga", action="store_true", help="disable sampling gradient adjustment")
    s.add_argument("--rho", type=float, default=None, help="SGA step size rho (default: the checkpoint's)")
    s.add_argument("--exact-sga", action="store_true", help="SGA gradient through the network (slower)")
    s.add_argument("--points", type=int, default=None, help="number of reference points N")
    s.add_argument("--threshold", type=float, default=None, help="clustering radius in the unit-box frame")
    s.add_argument("--min-cluster", type=int, default=None, help="drop clusters with fewer points")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--trajectory", action="store_true", help="record x_t and the x0 estimate")
    s.add_argument("--trajectory-every", type=int, default=20, help="record every K steps")
    s.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    s.add_argument("--quiet", action="store_true")
    s.set_defaults(fn=_sample)

    r = sub.add_parser("remesh", help="dense mesh -> artist-like low-poly mesh", description=(
        "Predict keypoints with PDT (or take them from --keypoints), snap them to input vertices, lock them and "
        "collapse every other vertex with QEM. Writes OUT (.obj, .ply or .glb) and OUT's .keypoints.ply."))
    r.add_argument("input")
    r.add_argument("-o", "--out", required=True)
    r.add_argument("--checkpoint", default=None,
                   help="a remeshing checkpoint (e.g. from pdt train; default: the built-in one)")
    r.add_argument("--keypoints", default=None, help="use these keypoints (PLY or any point file) instead of PDT")
    r.add_argument("--steps", type=int, default=None)
    r.add_argument("--threshold", type=float, default=None, help="clustering radius in the unit-box frame")
    r.add_argument("--min-cluster", type=int, default=None,
                   help="drop clusters with fewer points (default: the checkpoint's; lower: more vertices, "
                        "higher recall, lower precision; see the README)")
    r.add_argument("--points", type=int, default=None,
                   help="reference points N (default: the checkpoint's training N; paper: 8192)")
    r.add_argument("--target-faces", type=int, default=None, help="stop at this face count")
    r.add_argument("--feature-snap", type=float, default=None, metavar="R",
                   help="move keypoints onto the nearest corner or crease within R (unit box) before snapping "
                        "them to vertices; 0: off (default: 0.08 for predicted keypoints, 0 for --keypoints)")
    r.add_argument("--all-keypoints", action="store_true",
                   help="keep every predicted keypoint (default: only those at corners of the input, where it "
                        "has corners; see the README)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    r.add_argument("--quiet", action="store_true")
    r.set_defaults(fn=_remesh)

    g = sub.add_parser("rig", help="character mesh -> joints, skeleton and skin weights", description=(
        "Predict joints inside the character with PDT (inward SGA), connect them into a skeleton (a spanning tree "
        "that avoids leaving the body), compute bone-heat skin weights, and write GLB (skinned mesh + armature), "
        "RigNet text (+ OBJ) or JSON. The joints are also written as OUT.joints.ply."))
    g.add_argument("input")
    g.add_argument("-o", "--out", required=True, help="OUT.glb, OUT.txt (RigNet) or OUT.json")
    g.add_argument("--checkpoint", default=None, help="a joints checkpoint (e.g. pdt train paper-joints)")
    g.add_argument("--joints", default=None, help="use these joints (PLY or any point file) instead of PDT")
    g.add_argument("--format", default=None, choices=["glb", "rignet", "json"], help="default: from the suffix")
    g.add_argument("--weights", default="heat", choices=["heat", "distance"], help="skin weights (default: bone heat)")
    g.add_argument("--steps", type=int, default=None)
    g.add_argument("--threshold", type=float, default=None, help="clustering radius in the unit-box frame")
    g.add_argument("--points", type=int, default=None, help="reference points N (default: the checkpoint's)")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    g.add_argument("--quiet", action="store_true")
    g.set_defaults(fn=_rig)

    ln = sub.add_parser("lines", help="garment mesh -> seam and boundary polylines", description=(
        "Move surface samples onto the garment's seams and boundaries with PDT (surface SGA), deduplicate them "
        "and connect them into polylines (closed loops for openings). Writes OBJ with l elements, PLY with edges "
        "or JSON, and the line points as OUT.points.ply."))
    ln.add_argument("input")
    ln.add_argument("-o", "--out", required=True, help="OUT.obj, OUT.ply or OUT.json")
    ln.add_argument("--checkpoint", default=None, help="a lines checkpoint (e.g. pdt train paper-lines)")
    ln.add_argument("--points-file", default=None, help="connect these line points instead of running PDT")
    ln.add_argument("--points", type=int, default=None, help="reference points N (default: the checkpoint's)")
    ln.add_argument("--steps", type=int, default=None)
    ln.add_argument("--seed", type=int, default=0)
    ln.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ln.add_argument("--quiet", action="store_true")
    ln.set_defaults(fn=_lines)

    v = sub.add_parser("view", help="one self-contained interactive HTML view of pdt outputs", description=(
        "Write one HTML file (three.js inlined, no network at view time) showing the given outputs with layer "
        "toggles, orbit/pan/zoom and a time slider over a recorded trajectory. Accepts pdt sample output "
        "folders, meshes (with their .keypoints.ply), rigs (.glb, .json, RigNet .txt) and feature lines."))
    v.add_argument("files", nargs="+")
    v.add_argument("-o", "--out", required=True, help="VIEW.html")
    v.add_argument("--layout", default="side", choices=["side", "overlay"], help="several meshes: side by side or overlaid")
    v.add_argument("--title", default=None)
    v.set_defaults(fn=_view)

    x = sub.add_parser("export", help="a training checkpoint -> its EMA weights alone (for inference)",
                       description="Write the EMA weights of a training checkpoint, with its config, to a file a "
                                   "quarter of the size: enough for sample, remesh, rig, lines and evaluate, not for "
                                   "--resume.")
    x.add_argument("checkpoint")
    x.add_argument("-o", "--out", required=True)
    x.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="change the stored config, e.g. sample.steps=100 (the sampling defaults)")
    x.set_defaults(fn=_export)

    rd = sub.add_parser("render", help="static pictures (PNG, trajectory GIF, comparisons)", description=(
        "Draw pdt outputs off-screen with matplotlib: a PNG from a chosen view, a GIF of a recorded trajectory "
        "(OUT.gif), or with --compare one panel per file side by side."))
    rd.add_argument("files", nargs="+")
    rd.add_argument("-o", "--out", required=True, help="OUT.png or OUT.gif")
    rd.add_argument("--view", default="iso", help="iso, front, back, left, right, top, bottom or ELEV,AZIM")
    rd.add_argument("--size", default="800x600", help="WxH in pixels")
    rd.add_argument("--layout", default="side", choices=["side", "overlay"])
    rd.add_argument("--x0", action="store_true", help="trajectory: draw the x0 estimate instead of x_t")
    rd.add_argument("--fit", default="final", choices=["final", "all"], help="trajectory framing")
    rd.add_argument("--compare", action="store_true", help="one panel per file, side by side")
    rd.set_defaults(fn=_render)

    e = sub.add_parser("evaluate", help="evaluate against baselines", description="Evaluate a task against baselines.")
    esub = e.add_subparsers(dest="task", required=True)
    er = esub.add_parser("remesh", help="remeshing, paper Table 1", description=(
        "Densify each artist mesh in --data, remesh it with PDT (given --checkpoint) and the baselines, and write "
        "a Table-1-like markdown report with a per-shape CSV beside it."))
    er.add_argument("--data", required=True, help="folder of artist meshes, a list file, or one mesh")
    er.add_argument("--checkpoint", default=None)
    er.add_argument("--baseline", action="append",
                    choices=["qem", "isotropic", "voxel", "cvt", "artist", "oracle", "refsnap"],
                    help="baselines to run (repeatable; default: qem, isotropic, voxel, artist; cvt needs the cvt "
                         "extra; oracle is PDT's pipeline with a perfect denoiser: the ceiling of what follows it; "
                         "refsnap is the pipeline with no network: the reference points feature-snapped)")
    er.add_argument("-o", "--out", required=True, help="REPORT.md (REPORT.csv is written beside it)")
    er.add_argument("--limit", type=int, default=0, help="evaluate only the first K meshes")
    er.add_argument("--resolution", type=int, default=128, help="densify resolution of the inputs")
    er.add_argument("--points", type=int, default=8192)
    er.add_argument("--steps", type=int, default=None)
    er.add_argument("--threshold", type=float, default=None,
                    help="clustering radius of pdt and oracle (default: the checkpoint's, else 0.02)")
    er.add_argument("--min-cluster", type=int, default=None,
                    help="minimum cluster size of pdt and oracle (default: the checkpoint's, else 1)")
    er.add_argument("--feature-snap", type=float, default=None, metavar="R",
                    help="pdt's feature snapping radius in the unit box (default 0.08; 0: off; see pdt remesh)")
    er.add_argument("--all-keypoints", action="store_true",
                    help="pdt and refsnap keep every keypoint, not only those at corners (see pdt remesh)")
    er.add_argument("--seed", type=int, default=0)
    er.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    er.add_argument("--quiet", action="store_true")
    er.set_defaults(fn=_evaluate)
    ej = esub.add_parser("joints", help="joint prediction, paper Table 2", description=(
        "Predict the joints of every rigged character in --data with PDT (given --checkpoint), the feed-forward "
        "regression baseline (given --regression) and the classical skeleton baseline, and write a Table-2-like "
        "markdown report with a per-shape CSV beside it."))
    ej.add_argument("--data", required=True, help="folder of glTF skins, or a ModelsResource-RigNetv1 folder")
    ej.add_argument("--split", default="all", choices=["train", "val", "test", "all"],
                    help="RigNet layout: which split file; a glTF folder: the fixed-seed hash split that "
                         "training uses (data.seed, data.test_fraction); default: every character")
    ej.add_argument("--test-fraction", type=float, default=0.1, help="glTF folder: as data.test_fraction in training")
    ej.add_argument("--data-seed", type=int, default=0, help="glTF folder: as data.seed in training")
    ej.add_argument("--checkpoint", default=None, help="a PDT joints checkpoint")
    ej.add_argument("--regression", default=None, help="a checkpoint trained with model.kind=regression")
    ej.add_argument("--baseline", action="append", choices=["skeleton"], help="classical baselines (default: skeleton)")
    ej.add_argument("-o", "--out", required=True, help="REPORT.md (REPORT.csv is written beside it)")
    ej.add_argument("--limit", type=int, default=0, help="evaluate only the first K characters")
    ej.add_argument("--tolerance", type=float, default=0.1, help="Hungarian hit radius (unit-box frame)")
    ej.add_argument("--points", type=int, default=None)
    ej.add_argument("--steps", type=int, default=None)
    ej.add_argument("--seed", type=int, default=0)
    ej.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ej.add_argument("--quiet", action="store_true")
    ej.set_defaults(fn=_evaluate_joints)
    el = esub.add_parser("lines", help="garment feature lines (paper 6.4.4)", description=(
        "Extract the feature lines of every GarmentCode garment in --data with PDT (given --checkpoint, at each "
        "--points N: the density test) and the classical sharp-edge baseline, and write a markdown report with "
        "a per-shape CSV beside it."))
    el.add_argument("--data", required=True, help="folder of garments (*_sim_segmentation.txt beside each mesh)")
    el.add_argument("--checkpoint", default=None, help="a lines checkpoint")
    el.add_argument("--baseline", action="append", choices=["sharp"], help="classical baselines (default: sharp)")
    el.add_argument("--points", type=int, nargs="+", default=None,
                    help="PDT reference-point counts, e.g. 2048 4096 8192 (default: the checkpoint's)")
    el.add_argument("-o", "--out", required=True, help="REPORT.md (REPORT.csv is written beside it)")
    el.add_argument("--limit", type=int, default=0)
    el.add_argument("--steps", type=int, default=None)
    el.add_argument("--seed", type=int, default=0)
    el.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    el.add_argument("--quiet", action="store_true")
    el.set_defaults(fn=_evaluate_lines)

    d = sub.add_parser("demo", help="train a tiny model briefly and transform a shape", description=(
        "The built-in default job: train the tiny preset on procedural polyhedra for MINUTES, then transform "
        "one of them into its keypoints."))
    d.add_argument("-o", "--out", default="pdt-out/demo")
    d.add_argument("--minutes", type=float, default=1.0)
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(fn=_demo)
    return p


def main(argv: list[str] | None = None) -> int:

    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except PdtError as e:
        print(f"pdt: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("pdt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
