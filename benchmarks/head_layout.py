"""One preset's whole denoiser step (encode + forward + backward) at several head counts, float32
against bfloat16 autocast, side by side in one run.

The evidence behind `small`'s head layout: the width and the parameter count stay the same, only
the split of the width into heads changes, and torch's CPU flash attention is much slower in
bfloat16 at head dimension 32 than at 64. Repetitions are interleaved across the cases; medians
and bests are printed.

Run from the repository root:
  PYTHONPATH=src .venv/bin/python benchmarks/head_layout.py [--preset small] [--heads 8 4] [--repeats 6]
"""
from __future__ import annotations

import argparse
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import median, print_header, randomize_, timed  # noqa: E402
from pdt.config import load_config  # noqa: E402
from pdt.models.denoiser import Denoiser  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="small")
    ap.add_argument("--heads", type=int, nargs="+", default=[8, 4])
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=6)
    ap.add_argument("--quick", action="store_true", help="2 repetitions, N = 512")
    a = ap.parse_args()
    if a.quick:
        a.points, a.repeats = 512, 2
    print_header(f"head_layout: {a.preset} at N = {a.points}, heads {a.heads}, forward+backward, batch 1")
    g = torch.Generator().manual_seed(0)
    n = a.points
    ref = torch.rand(1, n, 3, generator=g) - 0.5
    nrm = torch.nn.functional.normalize(torch.randn(1, n, 3, generator=g), dim=-1)
    x_t, t = torch.randn(1, n, 3, generator=g), torch.tensor([500])
    nets = {}
    for h in a.heads:
        cfg = load_config(a.preset, [f"model.heads={h}"]).model
        nets[h] = randomize_(Denoiser(cfg))
        width = cfg.width
        print(f"  heads {h} x head dim {width // h}: {sum(p.numel() for p in nets[h].parameters()) / 1e6:.2f} M params")

    def case(net, bf16):
        def step():
            net.zero_grad(set_to_none=True)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                eps = net(x_t, t, f_ref=net.encode(ref, nrm))
            eps.float().square().mean().backward()
        return step

    cases = {(h, bf16): case(nets[h], bf16) for h in a.heads for bf16 in (False, True)}
    for fn in cases.values():
        fn()  # warm-up
    times = {k: [] for k in cases}
    for r in range(a.repeats):
        for k, fn in cases.items():
            times[k].append(timed(fn))
        print(f"  repeat {r + 1}/{a.repeats} done", flush=True)
    print("\n| heads x head dim | float32 s (median / best) | bfloat16 s (median / best) | bf16 speed-up (medians / bests) |")
    print("|---|---|---|---|")
    for h in a.heads:
        f, b = times[(h, False)], times[(h, True)]
        print(f"| {h} x {width // h} | {median(f):.3f} / {min(f):.3f} | {median(b):.3f} / {min(b):.3f} | "
              f"{median(f) / median(b):.2f}x / {min(f) / min(b):.2f}x |")
    print("\nall timings (s), in repetition order:")
    for (h, bf16), xs in times.items():
        print(f"  heads {h} {'bf16' if bf16 else 'f32 '}: {', '.join(f'{x:.3f}' for x in xs)}")


if __name__ == "__main__":
    main()
