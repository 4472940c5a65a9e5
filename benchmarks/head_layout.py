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

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import make_case, median, print_header, randomize_, timed  # noqa: E402
from pdt.config import load_config  # noqa: E402
from pdt.models.denoiser import Denoiser, parameter_count  # noqa: E402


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
    nets = {}
    for h in a.heads:
        cfg = load_config(a.preset, [f"model.heads={h}"]).model
        nets[h] = randomize_(Denoiser(cfg))
        width = cfg.width
        print(f"  heads {h} x head dim {width // h}: {parameter_count(nets[h]) / 1e6:.2f} M params")

    cases = {(h, bf16): make_case(nets[h], a.points, "bf16" if bf16 else "f32", True)
             for h in a.heads for bf16 in (False, True)}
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
