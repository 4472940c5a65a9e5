"""What bfloat16 autocast costs a trained denoiser in precision: its training loss (the checkpoint's
own weighting) at fixed timesteps, in float32, under bfloat16 autocast as pdt runs it (embeddings and
final layer kept float32, attention with gradients in float32 where pdt's kernel is not used), and
under bfloat16 autocast with those three layers in bfloat16 too (pdt before 2026-12-24).

The batch is procedural characters (or `--preset`'s default data) drawn by the trainer's own
dataset; the same x0, noise and t feed every column. Forward only, no gradients.

Run from the repository root:
  PYTHONPATH=src .venv/bin/python benchmarks/bf16_precision.py src/pdt/shipped/joints-w192.safetensors
"""
from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import torch  # noqa: E402

from _common import print_header  # noqa: E402
from pdt import api  # noqa: E402
from pdt.config import load_config  # noqa: E402
from pdt.diffusion.precond import eps_model  # noqa: E402
from pdt.training import KeyedSamples, build_shapes  # noqa: E402


def _bfloat16_inside(module: torch.nn.Module) -> None:
    """Run `module` under bfloat16 autocast even where the caller turned autocast off."""
    forward = module.forward

    def run(*args, **kwargs):
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return forward(*args, **kwargs)
    module.forward = run


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint")
    p.add_argument("--preset", default="tiny-joints", help="data of this preset (default: procedural characters)")
    p.add_argument("--set", action="append", default=["data.source=characters", "data.num_shapes=16",
                                                      "data.reference=medial", "data.rotate_up=true"])
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--timesteps", type=int, nargs="+", default=[0, 10, 50, 100, 200, 400, 700, 999])
    args = p.parse_args()
    print_header("bfloat16 precision: training loss of a trained denoiser by timestep")
    model = api.load(args.checkpoint)
    net = model.denoiser.float().eval()
    cfg = model.config
    shapes = build_shapes(load_config(args.preset, args.set))
    items = [KeyedSamples(shapes, 0)[i] for i in range(args.batch)]
    ref, normals, x0 = (torch.stack([x[k] for x in items]) for k in ("ref", "normals", "x0"))
    x0 = x0 * cfg.diffusion.scale
    eps = eps_model(net, model.diffusion, cfg)
    noise = torch.randn(x0.shape, generator=torch.Generator().manual_seed(0))
    weighting = cfg.train.loss_weighting

    def loss(t: int, bf16: bool) -> float:
        tt = torch.full((args.batch,), t)
        with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            return float(model.diffusion.loss(lambda x_t, s: eps(x_t, s, ref=ref, normals=normals), x0, tt, noise,
                                              weighting=weighting, sigma_data=cfg.model.sigma_data))

    rows = {t: [loss(t, False), loss(t, True)] for t in args.timesteps}
    for m in (net.t_embed, net.pos_embed, net.final):
        _bfloat16_inside(m)
    for t in args.timesteps:
        rows[t].append(loss(t, True))
    print(f"\ncheckpoint {args.checkpoint} (step {model.step}), {args.batch} shapes, loss weighting {weighting}")
    print("\n| t | float32 | bfloat16, pdt's autocast | vs float32 | bfloat16, embeddings and final layer too | vs float32 |")
    print("|---|---|---|---|---|---|")
    for t, (f, b, a) in rows.items():
        print(f"| {t} | {f:.4f} | {b:.4f} | {b / f:.2f} | {a:.4f} | {a / f:.2f} |")


if __name__ == "__main__":
    main()
