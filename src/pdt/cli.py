"""The `pdt` command. Each verb is a thin main over a function of `pdt.api`.

Bad input raises PdtError deep down; here it becomes one line on stderr and exit status 1.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from pdt.cli_batch import add_batch_parser
from pdt.cli_checks import NON_NEGATIVE, POINTS, POSITIVE, SEED, STEPS, Parser, check_paths, integer, real
from pdt.cli_common import load_points, task_model
from pdt.cli_demo import add_demo_parser
from pdt.cli_evaluate import add_evaluate_parser
from pdt.errors import PdtError
from pdt.geometry.io import OutputSet


def _train(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.config import load_config, preset_names

    out = Path(a.out)
    config_file = a.config if a.config not in preset_names() and os.path.lexists(a.config) else None
    check_paths(inputs=[config_file], folders=[out], files=[out / "checkpoint.safetensors", out / "log.jsonl"])
    cfg = load_config(a.config, a.set)
    path = api.train(cfg, a.out, resume=a.resume, device=a.device, progress=not a.quiet)
    print(f"checkpoint: {path}")
    return 0


def _sample(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.geometry.io import load_mesh

    out = Path(a.out)
    names = ["points.ply", "structure.ply", "structure.json"] + (["trajectory.npz"] if a.trajectory else [])
    check_paths(inputs=[a.input, a.checkpoint], folders=[out], files=[out / n for n in names])
    mesh = load_mesh(a.input)  # fail on bad input before loading the model
    model = api.load(a.checkpoint, device=a.device)
    res = api.sample(model, mesh, num_points=a.points, steps=a.steps, sampler=a.sampler,
                     sga="none" if a.no_sga else None, rho=a.rho, exact_sga=a.exact_sga or None, seed=a.seed, threshold=a.threshold, min_cluster=a.min_cluster,
                     trajectory_every=a.trajectory_every if a.trajectory else 0, progress=not a.quiet)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    with OutputSet():
        written = api.write_transform(res, out, extra={"input": str(a.input), "checkpoint": str(a.checkpoint)})
    print(f"{len(res.points)} points -> {len(res.structure)} structure points; wrote {', '.join(str(p) for p in written)}")
    return 0


def _remesh(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.geometry.io import load_mesh

    out = Path(a.out)
    if out.suffix.lower() not in (".obj", ".ply", ".glb"):
        raise PdtError(f"-o {out}: the output must end in .obj, .ply or .glb")
    kp_path = out.with_suffix(".keypoints.ply")
    check_paths(inputs=[a.input, a.keypoints, a.checkpoint], files=[out, kp_path])
    mesh = load_mesh(a.input)
    if mesh.is_point_cloud:
        raise PdtError(f"{a.input}: is a point cloud: remeshing needs faces")
    keypoints = load_points(a.keypoints) if a.keypoints else None
    model = task_model(a, "remesh") if keypoints is None else None
    res = api.remesh(model, mesh, keypoints=keypoints, num_points=a.points, steps=a.steps, threshold=a.threshold,
                     min_cluster=a.min_cluster, seed=a.seed, target_faces=a.target_faces, feature_snap=a.feature_snap,
                     corners=not a.all_keypoints, max_error=a.max_error, progress=not a.quiet)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    api.save_remesh(res, out, kp_path)
    error = f", within {res.error:.2%} of the input's diagonal (Hausdorff)" if a.max_error else ""
    print(f"{len(mesh.vertices)} vertices -> {len(res.keypoints)} keypoints -> {len(res.mesh.vertices)} vertices, "
          f"{len(res.mesh.faces)} faces{error}; wrote {out} and {kp_path}")
    return 0


def _rig(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.geometry.io import load_mesh

    out = Path(a.out)
    fmt = api.rig_format(out, a.format)
    if fmt == "glb" and out.suffix.lower() != ".glb":
        raise PdtError(f"-o {out}: GLB output needs a .glb file name")
    jp = out.with_suffix(".joints.ply")
    check_paths(inputs=[a.input, a.joints, a.checkpoint],
                files=[out, *([out.with_suffix(".obj")] if fmt == "rignet" else []), jp])
    mesh = load_mesh(a.input)
    if mesh.is_point_cloud:
        raise PdtError(f"{a.input}: is a point cloud: a skeleton and skin weights need faces")
    joints = load_points(a.joints) if a.joints else None
    model = task_model(a, "rig") if joints is None else None
    res = api.rig(model, mesh, joints=joints, num_points=a.points, steps=a.steps, threshold=a.threshold,
                  min_cluster=a.min_cluster, seed=a.seed, weights=a.weights, progress=not a.quiet)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    written = api.save_rig(res, out, fmt, jp)
    print(f"{len(mesh.vertices)} vertices -> {len(res.joints)} joints, {len(res.rig.bones)} bones, root "
          f"{res.rig.names[res.rig.root]!r}; wrote " + ", ".join(str(p) for p in written))
    return 0


def _lines(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.geometry.io import load_mesh

    out = Path(a.out)
    if out.suffix.lower() not in api.LINE_FORMATS:
        raise PdtError(f"-o {out}: the output must end in {', '.join(api.LINE_FORMATS)}")
    pp = out.with_suffix(".points.ply")
    check_paths(inputs=[a.input, a.points_file, a.checkpoint], files=[out, pp])
    mesh = load_mesh(a.input)
    given = load_points(a.points_file) if a.points_file else None
    model = task_model(a, "lines") if given is None else None
    res = api.extract_lines(model, mesh, points=given, num_points=a.points, steps=a.steps, seed=a.seed,
                            progress=not a.quiet, boundary=False if a.no_boundary else None)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    api.save_lines(res, out, pp)
    closed = sum(pl.closed for pl in res.polylines)
    print(f"{len(res.raw_points)} points -> {len(res.points)} line points -> {len(res.polylines)} polylines "
          f"({closed} closed, {res.boundary_polylines} of them the mesh's own boundaries); wrote {out} and {pp}")
    return 0


def _view(a: argparse.Namespace) -> int:
    from pdt.viz.viewer import view

    check_paths(inputs=a.files, files=[a.out])
    with OutputSet() as tx:
        tx.mkdir(Path(a.out).parent)
        out = view(a.files, a.out, layout=a.layout, title=a.title)
    print(f"wrote {out} (open it in a browser; it needs no network)")
    return 0


def _export(a: argparse.Namespace) -> int:
    from pdt.checkpoint import export_weights

    if Path(a.out).resolve() == Path(a.checkpoint).resolve():
        raise PdtError(f"-o {a.out}: the output would replace the training checkpoint it is exported from")
    check_paths(inputs=[a.checkpoint], files=[a.out])
    with OutputSet() as tx:
        tx.mkdir(Path(a.out).parent)
        out = export_weights(a.checkpoint, a.out, a.set, half=a.half, recipe=a.recipe, data=a.data)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB, EMA weights only; from "
          f"{Path(a.checkpoint).stat().st_size / 1e6:.1f} MB)")
    return 0


def _render(a: argparse.Namespace) -> int:
    from pdt.viz.render import compare, render

    check_paths(inputs=a.files, files=[a.out])
    with OutputSet() as tx:
        tx.mkdir(Path(a.out).parent)
        if a.compare:
            out = compare([(Path(f).name, [f]) for f in a.files], a.out, view=a.view, size=a.size)
        else:
            out = render(a.files, a.out, view=a.view, size=a.size, layout=a.layout, x0=a.x0, fit=a.fit)
    print(f"wrote {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from pdt.config import preset_names

    p = Parser(prog="pdt", description="Point distribution transformation with diffusion models.")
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
    s.add_argument("--steps", type=STEPS, default=None, help="number of sampling steps (default: the checkpoint's, all T)")
    s.add_argument("--sampler", choices=["ddpm", "ddim", "dpmpp2m"], default=None,  # pdt.diffusion.samplers.SAMPLERS
                   help="ddpm (the paper's), ddim, or dpmpp2m (DPM-Solver++(2M)); default: the checkpoint's")
    s.add_argument("--no-sga", action="store_true", help="disable sampling gradient adjustment")
    s.add_argument("--rho", type=NON_NEGATIVE, default=None, help="SGA step size rho (default: the checkpoint's)")
    s.add_argument("--exact-sga", action="store_true", help="SGA gradient through the network (slower)")
    s.add_argument("--points", type=POINTS, default=None, help="number of reference points N")
    s.add_argument("--threshold", type=POSITIVE, default=None, help="clustering radius in the unit-box frame")
    s.add_argument("--min-cluster", type=integer(1), default=None, help="drop clusters with fewer points")
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--trajectory", action="store_true", help="record x_t and the x0 estimate")
    s.add_argument("--trajectory-every", type=integer(1), default=20, help="record every K steps")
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
    r.add_argument("--steps", type=STEPS, default=None)
    r.add_argument("--threshold", type=POSITIVE, default=None, help="clustering radius in the unit-box frame")
    r.add_argument("--min-cluster", type=integer(1), default=None,
                   help="drop clusters with fewer points (default: the checkpoint's; lower: more vertices, "
                        "higher recall, lower precision; see the README)")
    r.add_argument("--points", type=POINTS, default=None,
                   help="reference points N (default: the checkpoint's training N; paper: 8192)")
    r.add_argument("--target-faces", type=integer(1), default=None, help="stop at this face count")
    r.add_argument("--feature-snap", type=NON_NEGATIVE, default=None, metavar="R",
                   help="move keypoints onto the nearest corner or crease within R (unit box) before snapping "
                        "them to vertices; 0: off (default: 0.08 for predicted keypoints, 0 for --keypoints)")
    r.add_argument("--max-error", type=real(0.0, 1.0), default=0.01, metavar="E",
                   help="keep the output within E times the input's bounding-box diagonal of the input (two-sided "
                        "Hausdorff): more input vertices are kept where the keypoints leave parts uncovered "
                        "(default 0.01; 0: no bound, the keypoints alone)")
    r.add_argument("--all-keypoints", action="store_true",
                   help="keep every predicted keypoint (default: only those at corners of the input, where it "
                        "has corners; see the README)")
    r.add_argument("--seed", type=SEED, default=0)
    r.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    r.add_argument("--quiet", action="store_true")
    r.set_defaults(fn=_remesh)

    g = sub.add_parser("rig", help="character mesh -> joints, skeleton and skin weights", description=(
        "Predict joints inside the character with PDT (inward SGA), connect them into a skeleton (a spanning tree "
        "that avoids leaving the body), compute bone-heat skin weights, and write GLB (skinned mesh + armature), "
        "RigNet text (+ OBJ) or JSON. The joints are also written as OUT.joints.ply."))
    g.add_argument("input")
    g.add_argument("-o", "--out", required=True, help="OUT.glb, OUT.txt (RigNet) or OUT.json")
    g.add_argument("--checkpoint", default=None, help="a joints checkpoint (default: the built-in joints model)")
    g.add_argument("--joints", default=None, help="use these joints (PLY or any point file) instead of PDT")
    g.add_argument("--format", default=None, choices=["glb", "rignet", "json"], help="default: from the suffix")
    g.add_argument("--weights", default="heat", choices=["heat", "distance"], help="skin weights (default: bone heat)")
    g.add_argument("--steps", type=STEPS, default=None)
    g.add_argument("--threshold", type=POSITIVE, default=None, help="clustering radius in the unit-box frame")
    g.add_argument("--points", type=POINTS, default=None, help="reference points N (default: the checkpoint's)")
    g.add_argument("--min-cluster", type=integer(1), default=None, help="smallest cluster kept as a joint (default: the checkpoint's)")
    g.add_argument("--seed", type=SEED, default=0)
    g.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    g.add_argument("--quiet", action="store_true")
    g.set_defaults(fn=_rig)

    ln = sub.add_parser("lines", help="garment mesh -> seam and boundary polylines", description=(
        "Move surface samples onto the garment's seams and boundaries with PDT (surface SGA), deduplicate them "
        "and connect them into polylines (closed loops for openings). Writes OBJ with l elements, PLY with edges "
        "or JSON, and the line points as OUT.points.ply."))
    ln.add_argument("input")
    ln.add_argument("-o", "--out", required=True, help="OUT.obj, OUT.ply or OUT.json")
    ln.add_argument("--checkpoint", default=None, help="a lines checkpoint (default: the built-in lines model)")
    ln.add_argument("--points-file", default=None, help="connect these line points instead of running PDT")
    ln.add_argument("--points", type=POINTS, default=None, help="reference points N (default: the checkpoint's)")
    ln.add_argument("--steps", type=STEPS, default=None)
    ln.add_argument("--seed", type=SEED, default=0)
    ln.add_argument("--no-boundary", action="store_true", help=(
        "the network's points alone; by default the mesh's open boundaries (and non-manifold edges) are taken "
        "from the mesh itself as exact polylines and the network places the seams"))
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
    x.add_argument("--half", action="store_true", help="store float16 weights (half the size; loaded as float32)")
    x.add_argument("--recipe", default="", help="the command that trained it, recorded in the file")
    x.add_argument("--data", default="", help="what it was trained on, recorded in the file")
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

    add_evaluate_parser(sub)

    add_demo_parser(sub)

    add_batch_parser(sub)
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
