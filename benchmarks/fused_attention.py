"""pdt's fused bfloat16 attention backward against torch's, alone and inside whole denoiser steps.

Part 1, the kernel alone: the backward of softmax(q k^T / sqrt(d)) v on (B, heads, N, 64)
tensors, torch's float32 and bfloat16 CPU flash backward against pdt's kernel
(src/pdt/models/fused_attention.py), with pdt's rate as a share of the dense bfloat16 matmul rate
measured in the same run. FLOPs of a backward: 10 N^2 d per head (five products). The forward,
torch's flash kernel in both bfloat16 cases, is timed alongside for scale.

Part 2, whole steps: the denoiser's forward+backward (batch 1) in float32, in bfloat16 autocast
with torch's attention backward (PDT_FUSED_ATTENTION=off) and with pdt's (on), interleaved; the
ratios are issue 2's target (b): bfloat16 at least 1.8x faster than float32.

Run from the repository root:
  PYTHONPATH=src .venv/bin/python benchmarks/fused_attention.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import sys

import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(__file__))
from _common import make_case, matmul_rate, median, print_header, randomize_, timed  # noqa: E402

from pdt.config import load_config  # noqa: E402
from pdt.models import fused_attention as fa  # noqa: E402
from pdt.models.denoiser import Denoiser  # noqa: E402


def kernel_cases(shapes):
    """{shape: {pass: {implementation: fn}}}"""
    ext = fa.load_extension()
    cases = {}
    for shape in shapes:
        torch.manual_seed(0)
        q, k, v = (torch.randn(shape).bfloat16() for _ in range(3))
        qf, kf, vf = (x.float() for x in (q, k, v))
        scale = 1.0 / shape[-1] ** 0.5
        out, lse = torch.ops.aten._scaled_dot_product_flash_attention_for_cpu(q, k, v)[:2]
        out, lse = out.contiguous(), lse.contiguous()
        g = torch.randn(shape).bfloat16()
        qg, kg, vg = (x.float().requires_grad_() for x in (q, k, v))
        qb, kb, vb = (x.clone().requires_grad_() for x in (q, k, v))
        out_f = F.scaled_dot_product_attention(qg, kg, vg)
        out_b = F.scaled_dot_product_attention(qb, kb, vb)
        cases[shape] = {
            "forward": {
                "torch float32": lambda q=qf, k=kf, v=vf: F.scaled_dot_product_attention(q, k, v),
                "torch bfloat16": lambda q=q, k=k, v=v: F.scaled_dot_product_attention(q, k, v),
            },
            "backward": {
                "torch float32": lambda o=out_f, g=g.float(): o.backward(g, retain_graph=True),
                "torch bfloat16": lambda o=out_b, g=g: o.backward(g, retain_graph=True),
                "pdt": lambda q=q, k=k, v=v, o=out, g=g, lse=lse, s=scale: ext.attention_backward(
                    q, k, v, o, g, lse, s, fa.BLOCK_Q, fa.BLOCK_K),
            },
        }
    return cases


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--presets", nargs="+", default=["small", "paper-joints"])
    ap.add_argument("--points", nargs="+", type=int, default=[2048, 8192])
    ap.add_argument("--quick", action="store_true", help="2 repetitions, small N, tiny preset")
    a = ap.parse_args()
    shapes = [(1, 4, 8192, 64), (4, 4, 2048, 64), (1, 8, 2048, 64), (1, 12, 2048, 64)]
    if a.quick:
        a.repeats, a.presets, a.points = 2, ["tiny"], [512]
        shapes = [(1, 4, 1024, 64)]
    print_header("fused bfloat16 attention backward")
    if fa.load_extension() is None:
        sys.exit(f"error: the fused kernel is unavailable here: {fa.unavailable_reason()}")
    rate = matmul_rate(torch.bfloat16, 2048)
    print(f"dense bfloat16 matmul rate (2048^3, best of 3): {rate:.0f} GFLOP/s")

    cases = kernel_cases(shapes)
    fns = [(s_, p, name, fn) for s_, passes in cases.items() for p, impls in passes.items() for name, fn in impls.items()]
    times = {(s_, p, name): [] for s_, p, name, _ in fns}
    with torch.no_grad():
        for _ in range(2):  # warm-up
            for s_, p, name, fn in fns:
                if p == "forward":
                    fn()
    for _ in range(a.repeats):
        for s_, p, name, fn in fns:
            if p == "forward":
                with torch.no_grad():
                    times[(s_, p, name)].append(timed(fn))
            else:
                times[(s_, p, name)].append(timed(fn))
    print(f"\n## 1. attention backward alone, medians of {a.repeats} interleaved repetitions\n")
    print("| (B, heads, N, d) | pass | torch float32 ms | torch bfloat16 ms | pdt ms | pdt / bf16 matmul "
          "| pdt vs torch bf16 | pdt vs torch f32 |")
    print("|---|---|---|---|---|---|---|---|")
    for s_ in cases:
        f32f, b16f = (median(times[(s_, "forward", n)]) for n in ("torch float32", "torch bfloat16"))
        print(f"| {s_} | forward (torch's in both) | {f32f * 1e3:.1f} | {b16f * 1e3:.1f} | | | | |")
        f32, b16, fu = (median(times[(s_, "backward", n)]) for n in ("torch float32", "torch bfloat16", "pdt"))
        flops = 10 * s_[0] * s_[1] * s_[2] ** 2 * s_[3]
        print(f"| {s_} | backward | {f32 * 1e3:.1f} | {b16 * 1e3:.1f} | {fu * 1e3:.1f} | {flops / fu / 1e9 / rate:.2f} "
              f"| {b16 / fu:.2f}x | {f32 / fu:.2f}x |")

    print(f"\n## 2. denoiser forward+backward, batch 1, medians of {a.repeats} interleaved repetitions\n")
    steps = {}
    for preset in a.presets:
        net = randomize_(Denoiser(load_config(preset).model))
        for n in a.points:
            steps[(preset, n)] = {"float32": ("off", make_case(net, n, "f32", True)),
                                  "bf16, torch backward": ("off", make_case(net, n, "bf16", True)),
                                  "bf16, pdt backward": ("on", make_case(net, n, "bf16", True))}
    st = {(key, name): [] for key, c in steps.items() for name in c}
    for rep in range(a.repeats + 1):  # the first round is a warm-up
        for key, c in steps.items():
            for name, (mode, fn) in c.items():
                os.environ[fa.ENV] = mode
                dt = timed(fn)
                if rep:
                    st[(key, name)].append(dt)
        print(f"  round {rep + 1}/{a.repeats + 1} done", file=sys.stderr, flush=True)
    print("| preset, N | float32 s | bf16, torch backward s | bf16, pdt backward s | speed-up, torch "
          "| speed-up, pdt | best-time speed-up, pdt |")
    print("|---|---|---|---|---|---|---|")
    for key in steps:
        f32, tb, fu = (st[(key, n)] for n in ("float32", "bf16, torch backward", "bf16, pdt backward"))
        print(f"| {key[0]}, {key[1]} | {median(f32):.3f} | {median(tb):.3f} | {median(fu):.3f} "
              f"| {median(f32) / median(tb):.2f}x | {median(f32) / median(fu):.2f}x | {min(f32) / min(fu):.2f}x |")


if __name__ == "__main__":
    main()
