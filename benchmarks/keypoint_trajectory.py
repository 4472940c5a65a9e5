"""Where a remeshing checkpoint's points go during sampling: at every tenth sampling step, the
median distance of x_t and of the network's x0 estimate to the nearest vertex of the shape, and
the share of x0 estimates within --tol of a vertex (unit-box frame, surface SGA as the checkpoint
says), averaged over procedural artist-like shapes. A model that knows where the vertices are pulls
its x0 estimates onto them as the noise falls; one that does not lets them drift.

Run from the repository root:
  PYTHONPATH=src .venv/bin/python benchmarks/keypoint_trajectory.py CKPT [CKPT ...] [--seed 1] [--count 6]
      [--num-shapes 200] [--steps 100]
"""
from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from _common import print_header  # noqa: E402
import pdt  # noqa: E402
from pdt.data.artist_procedural import artist_shapes  # noqa: E402
from pdt.geometry.io import Mesh  # noqa: E402


def trajectory(model, shape, steps: int, tol: float, seed: int) -> dict[int, tuple[float, ...]]:
    s = model.config.diffusion.scale
    seen: list[tuple[int, int, np.ndarray, np.ndarray]] = []
    tr = pdt.sample(model, Mesh(shape.vertices, shape.faces), steps=steps, seed=seed,
                    callback=lambda k, t, x_t, x0: seen.append((k, t, x_t[0].numpy() / s, x0[0].numpy() / s)))
    tree = cKDTree(tr.normalization.apply(shape.targets))
    every = max(1, steps // 10)
    out = {}
    for k, t, x_t, x0 in seen:
        if k % every == 0 or k == len(seen) - 1:
            d_x0 = tree.query(x0)[0]
            out[k] = (t, float(np.median(tree.query(x_t)[0])), float(np.median(d_x0)), float(np.mean(d_x0 < tol)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--seed", type=int, default=1, help="procedural shapes' seed (0: the training set's)")
    ap.add_argument("--num-shapes", type=int, default=200)
    ap.add_argument("--count", type=int, default=6)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--tol", type=float, default=0.02)
    a = ap.parse_args()
    print_header("keypoint trajectory")
    shapes = artist_shapes(a.num_shapes, a.seed)[:a.count]
    for ck in a.checkpoints:
        model = pdt.load(ck)
        runs = [trajectory(model, sh, a.steps, a.tol, seed=i) for i, sh in enumerate(shapes)]
        print(f"\n{ck} (step {model.step}): {len(shapes)} shapes of seed {a.seed}, {a.steps} sampling steps")
        print(f"| steps done | t | x_t to vertex | x0 estimate to vertex | x0 estimates within {a.tol} |")
        print("|---|---|---|---|---|")
        for k in sorted(runs[0]):
            m = np.mean([r[k] for r in runs], axis=0)
            print(f"| {k} | {int(m[0])} | {m[1]:.3f} | {m[2]:.3f} | {m[3]:.3f} |", flush=True)


if __name__ == "__main__":
    main()
