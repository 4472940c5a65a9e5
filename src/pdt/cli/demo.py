"""`pdt demo`: the built-in default job (part of the `pdt` command, see pdt.cli): the three shipped
models on procedural inputs made on the spot, or with --train a short training demo."""
from __future__ import annotations

import argparse
from pathlib import Path

from pdt.cli.checks import SEED, STEPS, check_paths, real
from pdt.geometry.io import OutputSet

DEMO_SEEDS = {"remesh": 7, "rig": 12, "lines": 5}  # the built-in inputs (procedural, made on the spot)


def _demo(a: argparse.Namespace) -> int:
    """The three shipped models on built-in inputs, one viewer page and pictures (default), or
    with --train the old job: train the tiny preset briefly and transform a shape."""
    if a.train:
        return _demo_train(a)
    out = Path(a.out)
    check_paths(folders=[out, out / "inputs"])
    with OutputSet(defer=False) as tx:  # a failure removes what the demo wrote so far
        tx.mkdir(out / "inputs")
        return _demo_run(a, out)


def _demo_run(a: argparse.Namespace, out: Path) -> int:
    import time

    from pdt import api
    from pdt.rigging.app import write_rig
    from pdt.shipped import builtin_checkpoint
    from pdt.data.artist_procedural import artist_shapes
    from pdt.data.characters import characters
    from pdt.data.procedural_garments import garment_shapes_procedural
    from pdt.geometry.densify import densify
    from pdt.geometry.io import Mesh, save_mesh, save_points_ply
    from pdt.lines.polyline_io import write_polylines
    from pdt.viz.render import compare
    from pdt.viz.viewer import view

    inputs = out / "inputs"
    say = (lambda *x: None) if a.quiet else (lambda msg: print(msg, flush=True))
    written, figures = [], []
    t0 = time.time()

    # 1. remeshing: an artist-like low-poly shape, densified into a dense triangle soup-free mesh
    low = artist_shapes(1, DEMO_SEEDS["remesh"])[0]
    dv, df = densify(low.vertices, low.faces, resolution=96)
    dense = inputs / "dense_shape.obj"
    save_mesh(dense, Mesh(dv, df))
    say(f"[1/3] remesh {dense.name} ({len(df)} faces; the low-poly original has {len(low.vertices)} vertices) "
        "with the built-in remeshing model")
    model = api.load(builtin_checkpoint("remesh"))
    res = api.remesh(model, Mesh(dv, df), steps=a.steps, progress=not a.quiet)
    remeshed = out / "remeshed.obj"
    save_points_ply(remeshed.with_suffix(".keypoints.ply"), res.keypoints)
    save_mesh(remeshed, res.mesh)
    written += [dense, remeshed, remeshed.with_suffix(".keypoints.ply")]
    figures.append((f"remesh: {len(res.mesh.faces)} faces", [str(remeshed)]))
    say(f"      -> {len(res.keypoints)} keypoints, {len(res.mesh.vertices)} vertices, {len(res.mesh.faces)} faces")

    # 2. rigging: a procedural biped never used in training (training uses characters of seed 0)
    (shape, _), = characters(1, 1_000_000 + DEMO_SEEDS["rig"], kinds=["biped"])
    char = inputs / "character.obj"
    save_mesh(char, Mesh(shape.vertices, shape.faces))
    say(f"[2/3] rig {char.name} ({len(shape.faces)} faces) with the built-in joints model")
    model = api.load(builtin_checkpoint("rig"))
    rr = api.rig(model, Mesh(shape.vertices, shape.faces), steps=a.steps, progress=not a.quiet)
    rigged = out / "character_rigged.glb"
    save_points_ply(rigged.with_suffix(".joints.ply"), rr.joints)
    written += [char, *write_rig(rr, rigged), rigged.with_suffix(".joints.ply")]
    figures.append((f"rig: {len(rr.joints)} joints", [str(rigged)]))
    say(f"      -> {len(rr.joints)} joints, {len(rr.rig.bones)} bones, root {rr.rig.names[rr.rig.root]!r}")

    # 3. feature lines: a procedural garment never used in training
    g = garment_shapes_procedural(1, 1_000_000 + DEMO_SEEDS["lines"])[0]
    garment = inputs / "garment.obj"
    save_mesh(garment, Mesh(g.vertices, g.faces))
    say(f"[3/3] feature lines of {garment.name} ({len(g.faces)} faces) with the built-in lines model")
    model = api.load(builtin_checkpoint("lines"))
    lr = api.extract_lines(model, Mesh(g.vertices, g.faces), steps=a.steps, progress=not a.quiet)
    lines = out / "garment_lines.obj"
    save_points_ply(lines.with_suffix(".points.ply"), lr.points)
    write_polylines(lines, lr.polylines)
    written += [garment, lines, lines.with_suffix(".points.ply")]
    figures.append((f"lines: {len(lr.polylines)} polylines", [str(garment), str(lines)]))
    say(f"      -> {len(lr.points)} line points, {len(lr.polylines)} polylines")

    page = view([str(remeshed), str(rigged), str(garment), str(lines)], out / "demo.html", title="pdt demo")
    pic = compare([(f"input: {dense.name}", [str(dense)])] + figures, out / "demo.png", size=(1600, 420))
    print(f"done in {time.time() - t0:.0f} s. Open {page} in a browser (no network needed); picture: {pic}")
    print("outputs:\n  " + "\n  ".join(str(x) for x in [*written, page, pic]))
    return 0


def _demo_train(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.config import load_config
    from pdt.data.procedural import procedural_shapes
    from pdt.evaluation import keypoint_recovery
    from pdt.geometry.io import Mesh, save_mesh

    out = Path(a.out)
    check_paths(folders=[out, out / "run", out / "sample"])
    cfg = load_config("tiny", [f"train.max_minutes={a.minutes}", "train.steps=100000"])
    print(f"[1/3] training the 'tiny' preset for {a.minutes} min on {cfg.data.num_shapes} procedural polyhedra -> {out}")
    ckpt = api.train(cfg, out / "run", progress=not a.quiet)
    model = api.load(ckpt)
    shape = procedural_shapes(cfg.data.num_shapes, cfg.data.seed)[0]
    mesh_path = out / "input.obj"
    save_mesh(mesh_path, Mesh(shape.vertices, shape.faces))
    print(f"[2/3] transforming training shape 0 ({len(shape.targets)} vertices) with {model.diffusion.T} DDPM steps")
    res = api.sample(model, Mesh(shape.vertices, shape.faces), seed=a.seed, trajectory_every=50, progress=not a.quiet)
    written = api.write_transform(res, out / "sample", extra={"input": str(mesh_path), "checkpoint": str(ckpt)})
    rec = keypoint_recovery(res.structure, shape.targets, 0.05)
    print(f"[3/3] {len(res.points)} points -> {len(res.structure)} clusters after {model.step} training steps; "
          f"vertices recovered within 0.05: {rec['recall']:.0%}, keypoints near a vertex: {rec['precision']:.0%}")
    print("outputs:\n  " + "\n  ".join(str(p) for p in [mesh_path, ckpt, *written]))
    return 0


def add_parser(sub) -> None:
    """Add the `demo` verb to the `pdt` subparsers `sub`."""
    d = sub.add_parser("demo", help="the three shipped models on built-in inputs (or --train: a training demo)",
                       description=(
        "The built-in default job: remesh a dense artist-like shape, rig a character and extract the feature lines "
        "of a garment (all procedural, made on the spot) with the three models that ship with pdt, then write one "
        "viewer page (demo.html) and a picture (demo.png). --train instead trains the tiny preset on procedural "
        "polyhedra for MINUTES and transforms one of them into its keypoints."))
    d.add_argument("-o", "--out", default="pdt-out/demo")
    d.add_argument("--steps", type=STEPS, default=None, help="sampling steps (default: each checkpoint's)")
    d.add_argument("--train", action="store_true", help="the training demo instead")
    d.add_argument("--minutes", type=real(0.0, 600.0, above=True), default=1.0, help="--train: training time")
    d.add_argument("--seed", type=SEED, default=0)
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(fn=_demo)
