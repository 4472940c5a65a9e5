"""`pdt lines`: Extract the feature lines of a garment mesh; a thin main over `api.extract_lines`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pdt.cli.checks import POINTS, SEED, STEPS, check_paths
from pdt.cli.common import load_points, task_model
from pdt.errors import PdtError


def main(a: argparse.Namespace) -> int:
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


def add_parser(sub) -> None:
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
    ln.set_defaults(fn=main)
