"""torch's CPU attention kernel alone: float32 against bfloat16, forward and forward+backward, by
head layout, next to the dense matmul rate measured in the same run.

The denoiser's two missed speed targets (issue 2) are capped by this kernel, so this script
isolates it: scaled_dot_product_attention on (1, heads, N, head_dim) tensors, for the head
layouts of the presets (small: 8 x 32; paper-joints: 8 x 64; paper-remesh: 12 x 64) and the
layout small would have with 4 heads (4 x 64). Repetitions are interleaved across cases; the
figure is the median. FLOPs: 4 N^2 d per head forward, 2.5 times that for the backward.

Run from the repository root:
  PYTHONPATH=src .venv/bin/python benchmarks/attention.py [--points 2048] [--repeats 5]
"""
from __future__ import annotations

import argparse
import os
import sys

import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(__file__))
from _common import matmul_rate, median, print_header, timed  # noqa: E402

LAYOUTS = ((8, 32), (4, 64), (8, 64), (12, 64))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="2 repetitions, N = 1024")
    a = ap.parse_args()
    if a.quick:
        a.points, a.repeats = 1024, 2
    print_header("attention kernel")
    n = a.points
    cases = {}
    for heads, dim in LAYOUTS:
        for dt in (torch.float32, torch.bfloat16):
            q, k, v = (torch.randn(1, heads, n, dim, dtype=dt, requires_grad=True) for _ in range(3))

            def fwd(q=q, k=k, v=v):
                with torch.no_grad():
                    F.scaled_dot_product_attention(q, k, v)

            def fwd_bwd(q=q, k=k, v=v):
                F.scaled_dot_product_attention(q, k, v).float().sum().backward()

            fwd(), fwd_bwd()  # warm-up
            cases[(heads, dim, dt)] = (fwd, fwd_bwd)
    times = {key: ([], []) for key in cases}
    for _ in range(a.repeats):  # interleaved
        for key, (fwd, fwd_bwd) in cases.items():
            times[key][0].append(timed(fwd))
            times[key][1].append(timed(fwd_bwd))
    rate = {dt: matmul_rate(dt, 2048) for dt in (torch.float32, torch.bfloat16)}
    print(f"dense matmul rate (2048^3, best of 3): float32 {rate[torch.float32]:.0f} GFLOP/s, "
          f"bfloat16 {rate[torch.bfloat16]:.0f} GFLOP/s")
    print(f"\nN = {n}, batch 1, medians of {a.repeats} interleaved repetitions\n")
    print("| heads x head_dim | pass | float32 ms | / f32 matmul | bfloat16 ms | / bf16 matmul | bf16 speed-up |")
    print("|---|---|---|---|---|---|---|")
    for heads, dim in LAYOUTS:
        flops = 4 * heads * n * n * dim
        for i, (name, f) in enumerate((("fwd", flops), ("fwd+bwd", 3.5 * flops))):
            t32 = median(times[(heads, dim, torch.float32)][i])
            t16 = median(times[(heads, dim, torch.bfloat16)][i])
            print(f"| {heads} x {dim} | {name} | {t32 * 1e3:.1f} | {f / t32 / 1e9 / rate[torch.float32]:.2f} | "
                  f"{t16 * 1e3:.1f} | {f / t16 / 1e9 / rate[torch.bfloat16]:.2f} | {t32 / t16:.2f}x |")


if __name__ == "__main__":
    main()
