"""What a bigger joints network costs on this CPU: one training step and one sampling step of the
`tiny-joints` network and of variants of it (wider or deeper DiT, finer PVCNN grids, the `small`
preset's sizes), measured side by side in one run, interleaved, as ratios to tiny.

A training step is the forward and backward of an MSE at the training batch (8 shapes of N = 512 by
default, the joints recipe); `--precision float32 bfloat16` times it under both (bfloat16 is
`train.precision=bfloat16`: CPU autocast, attention through `pdt.models.fused_attention`),
interleaved in one run, and adds the ratios. `bfloat16-torch-attention` is bfloat16 with torch's
own bfloat16 attention backward in place of pdt's (fused kernel or float32 fallback). A sampling
step is one no-grad denoiser call at N = 2048, batch 1, with F_ref encoded once beforehand (as the
sampler does); the encode is timed on its own. Optimiser and
data loading are left out, so a run's steps per second are somewhat below 1 / train step.

Run from the repository root:  PYTHONPATH=src .venv/bin/python benchmarks/joints_network_cost.py [--repeats 5] [--precision float32 bfloat16 bfloat16-torch-attention]
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

from _common import median, print_header, randomize_, timed  # noqa: E402
from pdt.config import load_config  # noqa: E402
from pdt.models import dit  # noqa: E402
from pdt.models.denoiser import Denoiser, parameter_count  # noqa: E402

ATTENTION = dit.attention

# name -> ModelConfig fields changed from tiny-joints
VARIANTS = {
    "tiny": {},
    "tiny, PVCNN grids 24 / 12": {"pvcnn_resolutions": (24, 12)},
    "tiny, PVCNN grids 32 / 16": {"pvcnn_resolutions": (32, 16)},
    "width 192, depth 4, 6 heads (joints-w192)": {"width": 192, "depth": 4, "heads": 6},
    "width 256, depth 6, 8 heads": {"width": 256, "depth": 6, "heads": 8},
    "small (DiT and PVCNN)": {"width": 256, "depth": 6, "pvcnn_channels": (64, 128), "pvcnn_resolutions": (32, 16)},
}


def inputs(batch: int, n: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    ref = torch.rand(batch, n, 3, generator=g) * 2 - 1
    normals = torch.nn.functional.normalize(torch.randn(batch, n, 3, generator=g), dim=-1)
    x_t = torch.randn(batch, n, 3, generator=g)
    t = torch.randint(0, 1000, (batch,), generator=g)
    return ref, normals, x_t, t


def cases(net: Denoiser, batch: int, n_train: int, n_sample: int, precisions: list[str]):
    ref, normals, x_t, t = inputs(batch, n_train, 0)
    s_ref, s_normals, s_x, s_t = inputs(1, n_sample, 1)
    with torch.no_grad():
        f_ref = net.encode(s_ref, s_normals)

    def train_step(precision: str):
        def step():
            dit.attention = F.scaled_dot_product_attention if precision == "bfloat16-torch-attention" else ATTENTION
            try:
                net.zero_grad(set_to_none=True)
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision != "float32"):
                    out = net(x_t, t, ref=ref, normals=normals)
                out.float().square().mean().backward()
            finally:
                dit.attention = ATTENTION
        return step

    def sample_step():
        with torch.no_grad():
            net(s_x, s_t, f_ref=f_ref)

    def encode():
        with torch.no_grad():
            net.encode(s_ref, s_normals)

    fns = {f"train step {p}": train_step(p) for p in precisions}
    return fns | {"sampling step": sample_step, "encode": encode}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--train-points", type=int, default=512)
    p.add_argument("--sample-points", type=int, default=2048)
    p.add_argument("--sample-steps", type=int, default=50, help="for the per-shape sampling estimate")
    p.add_argument("--precision", nargs="+", choices=("float32", "bfloat16", "bfloat16-torch-attention"), default=["float32"],
                   help="training-step precisions to time (several: side by side, with the ratio)")
    args = p.parse_args()
    print_header("joints network cost: training and sampling steps of tiny-joints variants, ratios to tiny")
    print(f"train step: batch {args.batch}, N = {args.train_points}; sampling: batch 1, N = {args.sample_points}; "
          f"{args.repeats} interleaved repeats, medians")
    base = load_config("tiny-joints").model
    torch.manual_seed(0)
    nets = {name: randomize_(Denoiser(dataclasses.replace(base, **kw))) for name, kw in VARIANTS.items()}
    runs = {name: cases(net, args.batch, args.train_points, args.sample_points, args.precision)
            for name, net in nets.items()}
    for fns in runs.values():  # warm-up, untimed
        for fn in fns.values():
            fn()
    times: dict[str, dict[str, list[float]]] = {name: {k: [] for k in fns} for name, fns in runs.items()}
    for _ in range(args.repeats):
        for name, fns in runs.items():
            for k, fn in fns.items():
                times[name][k].append(timed(fn))
    med = {name: {k: median(v) for k, v in d.items()} for name, d in times.items()}
    tiny = med["tiny"]
    first = f"train step {args.precision[0]}"
    cols = "".join(f" train step {p} (s) | vs tiny |" for p in args.precision)
    extra = "".join(f" {args.precision[0]} / {p} |" for p in args.precision[1:])
    print(f"\n| network | parameters |{cols}{extra} sampling step (s) | vs tiny | encode (s) | "
          f"one shape at {args.sample_steps} steps (s) | vs tiny |")
    print("|---|---|" + "---|---|" * len(args.precision) + "---|" * (len(args.precision) - 1) + "---|---|---|---|---|")
    per_shape = {name: m["encode"] + args.sample_steps * m["sampling step"] for name, m in med.items()}
    for name, m in med.items():
        train = "".join(f" {m[f'train step {p}']:.3f} | {m[f'train step {p}'] / tiny[f'train step {p}']:.2f} |"
                        for p in args.precision)
        ratio = "".join(f" {m[first] / m[f'train step {p}']:.2f} |" for p in args.precision[1:])
        print(f"| {name} | {parameter_count(nets[name]) / 1e6:.2f} M |{train}{ratio} {m['sampling step']:.4f} | "
              f"{m['sampling step'] / tiny['sampling step']:.2f} | {m['encode']:.3f} | {per_shape[name]:.2f} | "
              f"{per_shape[name] / per_shape['tiny']:.2f} |")


if __name__ == "__main__":
    main()
