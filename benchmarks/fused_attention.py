"""pdt's fused bfloat16 attention backward against torch's, alone and inside whole denoiser steps.

Part 1, the kernel alone: the backward of softmax(q k^T / sqrt(d)) v on (B, heads, N, 64) tensors,
torch's float32 and bfloat16 CPU flash backward against pdt's fused kernel
(src/pdt/models/fused_attention.py), with each one's rate as a share of the dense bfloat16 matmul
rate measured in the same run. FLOPs of a backward: 10 N^2 d per head (five products).

Part 2, whole steps: the denoiser's forward+backward (batch 1) in float32, in bfloat16 autocast
with torch's attention backward (PDT_FUSED_ATTENTION=off) and with pdt's (on), interleaved;
the ratios are issue 2's target (b): bfloat16 at least 1.8x faster than float32.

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
    cases = {}
    for shape in shapes:
        torch.manual_seed(0)
        q, k, v = (torch.randn(shape).bfloat16() for _ in range(3))
        out, lse = torch.ops.aten._scaled_dot_product_flash_attention_for_cpu(q, k, v)[:2]
        out, lse = out.contiguous(), lse.contiguous()
        g = torch.randn(shape).bfloat16()
        scale = 1.0 / shape[-1] ** 0.5
        qf, kf, vf = (x.float().requires_grad_() for x in (q, k, v))
        qb, kb, vb = (x.clone().requires_grad_() for x in (q, k, v))
        out_f = F.scaled_dot_product_attention(qf, kf, vf)
        out_b = F.scaled_dot_product_attention(qb, kb, vb)
        ext = fa.load_extension()

        def torch_f32(o=out_f, g=g.float()):
            o.backward(g, retain_graph=True)

        def torch_bf16(o=out_b, g=g):
            o.backward(g, retain_graph=True)

        def fused(q=q, k=k, v=v, out=out, g=g, lse=lse, scale=scale):
            ext.attention_backward(q, k, v, out, g, lse, scale, fa.BLOCK_Q, fa.BLOCK_K)

        cases[shape] = {"torch float32": torch_f32, "torch bfloat16": torch_bf16, "pdt fused bfloat16": fused}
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
    times = {(s, name): [] for s, fns in cases.items() for name in fns}
    for s, fns in cases.items():  # warm-up
        for fn in fns.values():
            fn()
    for _ in range(a.repeats):
        for s, fns in cases.items():
            for name, fn in fns.items():
                times[(s, name)].append(timed(fn))
    print(f"\n## 1. attention backward alone, medians of {a.repeats} interleaved repetitions\n")
    print("| (B, heads, N, d) | torch float32 ms | torch bfloat16 ms | pdt fused ms | / bf16 matmul | fused vs torch bf16 | fused vs torch f32 |")
    print("|---|---|---|---|---|---|---|")
    for s in cases:
        f32, b16, fu = (median(times[(s, n)]) for n in ("torch float32", "torch bfloat16", "pdt fused bfloat16"))
        flops = 10 * s[0] * s[1] * s[2] ** 2 * s[3]
        print(f"| {s} | {f32 * 1e3:.1f} | {b16 * 1e3:.1f} | {fu * 1e3:.1f} | {flops / fu / 1e9 / rate:.2f} "
              f"| {b16 / fu:.2f}x | {f32 / fu:.2f}x |")

    print(f"\n## 2. denoiser forward+backward, batch 1, medians of {a.repeats} interleaved repetitions\n")
    steps = {}
    for preset in a.presets:
        net = randomize_(Denoiser(load_config(preset).model))
        for n in a.points:
            steps[(preset, n)] = {"float32": ("off", make_case(net, n, "f32", True)),
                                  "bf16, torch backward": ("off", make_case(net, n, "bf16", True)),
                                  "bf16, fused backward": ("on", make_case(net, n, "bf16", True))}
    st = {(key, name): [] for key, c in steps.items() for name in c}
    for rep in range(a.repeats + 1):  # the first round is a warm-up
        for key, c in steps.items():
            for name, (mode, fn) in c.items():
                os.environ[fa.ENV] = mode
                dt = timed(fn)
                if rep:
                    st[(key, name)].append(dt)
        print(f"  round {rep + 1}/{a.repeats + 1} done", file=sys.stderr, flush=True)
    print("| preset, N | float32 s | bf16 torch bwd s | bf16 fused bwd s | speed-up, torch bwd | speed-up, fused bwd | best-time speed-up, fused |")
    print("|---|---|---|---|---|---|---|")
    for key in steps:
        f32, tb, fu = (st[(key, n)] for n in ("float32", "bf16, torch backward", "bf16, fused backward"))
        print(f"| {key[0]}, {key[1]} | {median(f32):.3f} | {median(tb):.3f} | {median(fu):.3f} "
              f"| {median(f32) / median(tb):.2f}x | {median(f32) / median(fu):.2f}x | {min(f32) / min(fu):.2f}x |")


if __name__ == "__main__":
    main()
