"""`pdt remesh`: Remesh a dense mesh; a thin main over `api.remesh`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pdt.cli.checks import NON_NEGATIVE, POINTS, POSITIVE, SEED, STEPS, check_paths, integer, real
from pdt.cli.common import load_points, task_model
from pdt.errors import PdtError


def main(a: argparse.Namespace) -> int:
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


def add_parser(sub) -> None:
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
    r.set_defaults(fn=main)
