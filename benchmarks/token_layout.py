"""The memory layout of the DiT's token stream: row-major (B, N, C), as pdt keeps it, against the
(B, C, N) layout the PVCNN features used to hand it (a transposed view), side by side in one run.

Elementwise ops follow their inputs' layout, so a column-major token tensor makes the whole
residual stream (x + gate * f(x) in every block) column-major: each residual add runs strided and
each layer norm and linear layer copies its input first. The old layout is reproduced here by a
forward pre-hook that hands the first block a column-major copy of its (identical) tokens; the
rest of the step is pdt's own code. Repetitions are interleaved; medians and bests are printed.

Run from the repository root:
  PYTHONPATH=src .venv/bin/python benchmarks/token_layout.py [--presets small paper-joints] [--repeats 5]
"""
from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import torch  # noqa: E402

from _common import make_case, median, print_header, randomize_, timed  # noqa: E402
from pdt.config import load_config  # noqa: E402
from pdt.models.denoiser import Denoiser  # noqa: E402


def column_major(module, args):
    x, *rest = args
    return (x.transpose(1, 2).contiguous().transpose(1, 2), *rest)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--presets", nargs="+", default=["small", "paper-joints"])
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="tiny at N = 512, 2 repetitions")
    a = ap.parse_args()
    if a.quick:
        a.presets, a.points, a.repeats = ["tiny"], 512, 2
    print_header(f"token_layout: {a.presets} at N = {a.points}, forward+backward, batch 1")
    print("| preset | precision | row-major ms (median / best) | column-major ms (median / best) | "
          "row-major speed-up (medians / bests) |\n|---|---|---|---|---|", flush=True)
    for preset in a.presets:
        torch.manual_seed(0)
        net = randomize_(Denoiser(load_config(preset).model))
        for precision in ("f32", "bf16"):
            step = make_case(net, a.points, precision, True)
            times = {"row": [], "col": []}
            for rep in range(a.repeats + 1):  # the first round warms up both
                for layout in ("row", "col"):
                    hook = net.blocks[0].register_forward_pre_hook(column_major) if layout == "col" else None
                    t = timed(step)
                    if hook is not None:
                        hook.remove()
                    if rep:
                        times[layout].append(t)
            r, c = times["row"], times["col"]
            print(f"| {preset} | {precision} | {median(r) * 1e3:.0f} / {min(r) * 1e3:.0f} | "
                  f"{median(c) * 1e3:.0f} / {min(c) * 1e3:.0f} | "
                  f"{median(c) / median(r):.2f}x / {min(c) / min(r):.2f}x |", flush=True)


if __name__ == "__main__":
    main()
