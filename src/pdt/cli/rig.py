"""`pdt rig`: Rig a character mesh; a thin main over `api.rig`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pdt.cli.checks import POINTS, POSITIVE, SEED, STEPS, check_paths, integer
from pdt.cli.common import load_points, task_model
from pdt.errors import PdtError


def main(a: argparse.Namespace) -> int:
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


def add_parser(sub) -> None:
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
    g.set_defaults(fn=main)
