"""What several `pdt` verbs share (the single-file verbs in pdt.cli and `pdt batch`): the model of a
task, and given points read from a file."""
from __future__ import annotations

import argparse
import sys


def task_model(a: argparse.Namespace, task: str):
    """--checkpoint, else the built-in model of `task`; refused when trained for another task or
    when a sampling option is out of its range (--steps beyond the model's T)."""
    from pdt import api
    from pdt.shipped import builtin_checkpoint, check_task

    if not a.checkpoint:
        a.checkpoint = builtin_checkpoint(task)
        if not a.quiet:
            print(f"note: no --checkpoint: using the built-in one ({a.checkpoint.name}; its scores are in the "
                  "README)", file=sys.stderr)
    model = api.load(a.checkpoint, device=a.device)
    check_task(model, task, a.checkpoint)
    api.check_sample_options(model, steps=a.steps, num_points=a.points, threshold=getattr(a, "threshold", None),
                             min_cluster=getattr(a, "min_cluster", None), seed=a.seed)
    return model


def load_points(path: str):
    """Given keypoints, joints or line points: a PLY point file, or the vertices of any mesh file."""
    from pdt.geometry.io import load_mesh, load_points_ply

    return load_points_ply(path)[0] if path.lower().endswith(".ply") else load_mesh(path).vertices
