"""`pdt sample`: Transform the surface samples of one shape and cluster them; a thin main over `api.sample`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pdt.cli.checks import NON_NEGATIVE, POINTS, POSITIVE, SEED, STEPS, check_paths, integer
from pdt.geometry.io import OutputSet


def main(a: argparse.Namespace) -> int:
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


def add_parser(sub) -> None:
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
    s.set_defaults(fn=main)
