"""Where the float32 training step of a preset spends its time, by operator group, and the rate
each group achieves against this machine's float32 matmul rate measured in the same run.

This is the evidence behind the README's account of the 60% target: the step's FLOPs are the
linear layers (matmul kernels) plus attention (torch's CPU flash kernel); the script shows each
group's share of the time and its own rate, so the ceiling of the whole step is visible. With
--bf16 it profiles the same step under bfloat16 autocast and prints each group's speed-up (the
evidence behind the README's account of the 1.8x target).

Run from the repository root:  PYTHONPATH=src .venv/bin/python benchmarks/denoiser_profile.py [--preset P] [--points N] [--bf16]
"""
from __future__ import annotations

import argparse
import os
import sys
from collections import defaultdict

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import torch  # noqa: E402
from torch.profiler import ProfilerActivity, profile  # noqa: E402
from torch.utils.flop_counter import FlopCounterMode  # noqa: E402

from _common import FLOP_MAPPING, make_case, matmul_rate, print_header, randomize_  # noqa: E402
from pdt.config import load_config  # noqa: E402
from pdt.models.denoiser import Denoiser  # noqa: E402

GROUPS = {  # aten op name prefix -> group
    "aten::mm": "linear (matmul)", "aten::addmm": "linear (matmul)", "aten::bmm": "linear (matmul)",
    "aten::_scaled_dot_product_flash_attention_for_cpu": "attention (flash kernel)",
    "aten::_scaled_dot_product_flash_attention_for_cpu_backward": "attention (flash kernel)",
    "aten::convolution_backward": "PVCNN conv3d", "aten::mkldnn_convolution": "PVCNN conv3d",
    "aten::slow_conv3d_forward": "PVCNN conv3d", "aten::grid_sampler_3d": "PVCNN voxel ops",
    "aten::grid_sampler_3d_backward": "PVCNN voxel ops", "aten::scatter_add_": "PVCNN voxel ops",
}
FLOP_GROUPS = {"mm": "linear (matmul)", "addmm": "linear (matmul)", "bmm": "linear (matmul)",
               "_scaled_dot_product_flash_attention_for_cpu": "attention (flash kernel)",
               "_scaled_dot_product_flash_attention_for_cpu_backward": "attention (flash kernel)",
               "convolution": "PVCNN conv3d", "convolution_backward": "PVCNN conv3d"}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="paper-joints")
    p.add_argument("--points", type=int, default=2048)
    p.add_argument("--steps", type=int, default=2, help="profiled fwd+bwd steps (after one warm-up)")
    p.add_argument("--bf16", action="store_true",
                   help="also profile the step under bfloat16 autocast and compare each group's time")
    a = p.parse_args()
    print_header(f"denoiser_profile: {a.preset} N={a.points} float32 forward+backward, batch 1")
    torch.manual_seed(0)
    net = randomize_(Denoiser(load_config(a.preset).model))
    steps = {bf16: make_case(net, a.points, "bf16" if bf16 else "f32", True) for bf16 in (False, True)}

    def step(bf16: bool = False):
        steps[bf16]()

    step()
    flops = defaultdict(float)
    with FlopCounterMode(display=False, custom_mapping=FLOP_MAPPING) as fc:
        step()
    for op, n in fc.get_flop_counts()["Global"].items():
        flops[FLOP_GROUPS.get(str(op).split(".")[1] if "." in str(op) else str(op), "other")] += n
    mm_before = matmul_rate(torch.float32, 4096)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(a.steps):
            step()
    mm_after = matmul_rate(torch.float32, 4096)
    mm = max(mm_before, mm_after)
    secs = defaultdict(float)
    total = 0.0
    for ev in prof.key_averages():
        s = ev.self_cpu_time_total / 1e6 / a.steps
        total += s
        secs[GROUPS.get(ev.key, "elementwise, copies, norms, other")] += s
    print(f"float32 matmul rate (4096^3, best of before/after): {mm:.1f} GFLOP/s "
          f"(before {mm_before:.1f}, after {mm_after:.1f})")
    print(f"profiled step: {total * 1e3:.0f} ms, {sum(flops.values()) / 1e9:.1f} GFLOP -> "
          f"{sum(flops.values()) / 1e9 / total:.1f} GFLOP/s = {sum(flops.values()) / 1e9 / total / mm:.2f} of matmul")
    print("\n| group | ms / step | share of time | GFLOP | GFLOP/s | / f32 matmul |\n|---|---|---|---|---|---|")
    for name in sorted(secs, key=lambda k: -secs[k]):
        gf = flops.get(name, 0.0) / 1e9
        rate = f"{gf / secs[name]:.1f} | {gf / secs[name] / mm:.2f}" if gf else "- | -"
        print(f"| {name} | {secs[name] * 1e3:.0f} | {secs[name] / total:.0%} | {gf:.1f} | {rate} |")
    lin = flops["linear (matmul)"] / 1e9 / max(secs["linear (matmul)"], 1e-9)
    att = flops["attention (flash kernel)"] / 1e9 / max(secs["attention (flash kernel)"], 1e-9)
    gf_total = sum(flops.values()) / 1e9
    best = gf_total / (flops["linear (matmul)"] / 1e9 / lin + flops["attention (flash kernel)"] / 1e9 / att)
    print(f"\nceiling with zero time outside linear layers and attention: {best:.1f} GFLOP/s = {best / mm:.2f} "
          f"of the matmul rate (the 60% target needs {0.6 * mm:.1f})")
    if a.bf16:
        step(True)
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(a.steps):
                step(True)
        secs16 = defaultdict(float)
        for ev in prof.key_averages():
            grp = GROUPS.get(ev.key, "elementwise, copies, norms, other")
            secs16[grp] += ev.self_cpu_time_total / 1e6 / a.steps
        total16 = sum(secs16.values())
        print(f"\n## bfloat16 autocast, same step: {total16 * 1e3:.0f} ms ({total / total16:.2f}x faster than float32)")
        print("\n| group | float32 ms | bfloat16 ms | speed-up |\n|---|---|---|---|")
        for name in sorted(secs, key=lambda k: -secs[k]):
            print(f"| {name} | {secs[name] * 1e3:.0f} | {secs16[name] * 1e3:.0f} | "
                  f"{secs[name] / max(secs16[name], 1e-9):.2f}x |")
        att = "attention (flash kernel)"
        rest32, rest16 = total - secs[att], total16 - secs16[att]
        print(f"\nwith attention as measured and everything else {rest32 / max(rest16, 1e-9):.2f}x faster (as measured), "
              f"the step is {total / total16:.2f}x faster; even with everything but attention free it could be at most "
              f"{total / max(secs16[att], 1e-9):.2f}x")


if __name__ == "__main__":
    main()
