"""Denoiser throughput on CPU: float32 vs bfloat16 autocast, forward and forward+backward, against
this machine's dense matmul rate, all measured side by side in one run (interleaved; medians and bests).

The table also reports the minor page faults of the timed calls (fresh pages the kernel had to map
and zero), the allocator's share of a step's system time.

For target (a), each float32 forward+backward step of paper-joints at N = 2048 is also paired with a
block of back-to-back float32 4096^3 matmuls run right after it for as long as the step took
(sustained rate: all their FLOPs over all their time). On a shared machine whose other jobs come
and go, the step and its block then see the same interference for the same length of time; the
short matmul samples between repetitions (one 0.05-0.4 s product each) can miss it. The paired
ratio is printed for reference only: the sustained rate swings by up to 2x from one block to the
next, so it shows how noisy the machine is rather than what the step achieves.

Run from the repository root:  PYTHONPATH=src .venv/bin/python benchmarks/denoiser_speed.py [--quick]
"""
from __future__ import annotations

import argparse
import functools
import os
import resource
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import torch  # noqa: E402

from _common import count_flops, make_case, matmul_rate, median, print_header, randomize_, timed  # noqa: E402
from pdt.config import load_config  # noqa: E402
from pdt.models.denoiser import Denoiser, parameter_count  # noqa: E402

MM_SIZES = (2048, 4096)
WARMUP_BELOW_GFLOP = 300.0  # untimed warm-up call of each case below this forward cost
TARGET_A = ("paper-joints", 2048, "f32", "fwd+bwd")


@functools.cache
def _square_operands(n: int) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.randn(n, n), torch.randn(n, n)


def sustained_matmul_rate(seconds: float, n: int = 4096) -> float:
    """GFLOP/s of back-to-back float32 n x n matmuls run for at least `seconds` (at least one):
    total FLOPs over total time, no best-of."""
    a, b = _square_operands(n)
    a @ b  # warm-up, untimed
    done, t0 = 0, time.perf_counter()
    while True:
        a @ b
        done += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return 2 * n**3 * done / elapsed / 1e9


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--presets", nargs="+", default=["small", "paper-joints", "paper-remesh"])
    p.add_argument("--points", nargs="+", type=int, default=[2048, 8192], help="N values (batch is 1)")
    p.add_argument("--repeats", type=int, default=3, help="timed repetitions of each case (median)")
    p.add_argument("--skip-backward-above", type=float, default=400.0, metavar="GFLOP",
                   help="skip forward+backward where the forward exceeds this many GFLOP (default 400: "
                        "fwd+bwd only for small and paper-joints at N=2048; use 1e9 to time all)")
    p.add_argument("--group-seconds", type=float, default=90.0, metavar="S",
                   help="stop repeating a (preset, N) group once another repetition would exceed "
                        "this wall time (at least 1 repetition; 0: always --repeats)")
    p.add_argument("--threads", type=int, default=0, help="torch.set_num_threads (0: leave torch's default)")
    p.add_argument("--quick", action="store_true", help="smoke run: small preset, N=2048, 2 repeats")
    a = p.parse_args()
    if a.quick:
        a.presets, a.points, a.repeats = ["small"], [2048], 2
    return a


def minor_faults() -> int:
    """Minor page faults of this process so far (fresh pages the kernel had to map and zero)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def main() -> None:
    a = parse_args()
    if a.threads:
        torch.set_num_threads(a.threads)
    print_header("denoiser_speed: PDT denoiser (encode + forward) throughput, batch 1")
    print(f"presets {a.presets} | N {a.points} | repeats {a.repeats} (fewer when a group would pass "
          f"{a.group_seconds:g} s) | skip fwd+bwd when forward > {a.skip_backward_above:g} GFLOP")
    print("GFLOP: model FLOPs from torch.utils.flop_counter.FlopCounterMode on the meta device (matmul, "
          "conv, attention; elementwise ops not counted; attention backward as in the math path, "
          "i.e. without the flash kernel's recomputation)")
    mm = {("f32", s): [] for s in MM_SIZES} | {("bf16", s): [] for s in MM_SIZES}

    def sample_matmul(tries: int) -> None:
        for (prec, s), xs in mm.items():
            xs.append(matmul_rate(torch.float32 if prec == "f32" else torch.bfloat16, s, tries))

    sample_matmul(3)
    rows, t_start = [], time.perf_counter()
    for preset in a.presets:
        cfg = load_config(preset)
        torch.manual_seed(0)
        net = randomize_(Denoiser(cfg.model))
        with torch.device("meta"):
            meta_net = Denoiser(cfg.model)
        params = parameter_count(net)
        for n in a.points:
            fwd_gflop = count_flops(make_case(meta_net, n, "f32", False)) / 1e9
            passes = ["fwd"] + (["fwd+bwd"] if fwd_gflop <= a.skip_backward_above else [])
            keys = [(prec, ps) for ps in passes for prec in ("f32", "bf16")]
            cases = {k: make_case(net, n, k[0], k[1] == "fwd+bwd") for k in keys}
            # FLOPs are counted on the meta device (shapes only, no compute); same ops in both precisions
            flops = {k: count_flops(make_case(meta_net, n, k[0], k[1] == "fwd+bwd")) / 1e9 for k in keys}
            skipped = "" if "fwd+bwd" in passes else " (fwd+bwd skipped: --skip-backward-above)"
            print(f"  [{preset} N={n}] {params / 1e6:.1f}M params, forward {fwd_gflop:.0f} GFLOP{skipped}",
                  flush=True)
            if fwd_gflop < WARMUP_BELOW_GFLOP:
                for fn in cases.values():
                    fn()  # warm-up (allocator, oneDNN primitives); heavy cases amortise it anyway
            times = {k: [] for k in cases}
            faults = {k: [] for k in cases}
            paired = {k: [] for k in cases}  # target (a) only: (step s, sustained f32 GFLOP/s right after it)
            t_group = time.perf_counter()
            for r in range(a.repeats):
                order = keys[r % len(keys):] + keys[:r % len(keys)]  # rotate to spread drift evenly
                t_rep = time.perf_counter()
                for k in order:
                    f0 = minor_faults()
                    times[k].append(timed(cases[k]))
                    faults[k].append(minor_faults() - f0)
                    if (preset, n) + k == TARGET_A:
                        paired[k].append((times[k][-1], sustained_matmul_rate(times[k][-1])))
                sample_matmul(1)  # the matmul rate is sampled between repetitions too
                now = time.perf_counter()
                print(f"  [{preset} N={n}] repeat {r + 1}/{a.repeats} done ({now - t_start:.0f} s elapsed)",
                      flush=True)
                if a.group_seconds and now - t_group + (now - t_rep) > a.group_seconds:
                    break
            for k in keys:
                rows.append(dict(preset=preset, params=params, n=n, prec=k[0], pass_=k[1],
                                 s=median(times[k]), best=min(times[k]), gflop=flops[k], all=times[k],
                                 faults=median(faults[k]), paired=paired[k]))
        del net, meta_net

    rate = {k: max(v) for k, v in mm.items()}
    f32_mm, bf16_mm = max(rate[("f32", s)] for s in MM_SIZES), max(rate[("bf16", s)] for s in MM_SIZES)
    # Like for like: the median step against the median matmul sample, the best step against the best.
    f32_mm_med = max(median(mm[("f32", s)]) for s in MM_SIZES)
    print("\nDense matmul rate of this machine (best over the run, square n x n):")
    for (prec, s), v in rate.items():
        print(f"  {prec:5s} n={s}: {v:7.1f} GFLOP/s   (median of samples {median(mm[(prec, s)]):7.1f})")
    print(f"  reference rates: float32 {f32_mm:.1f} GFLOP/s, bfloat16 {bf16_mm:.1f} GFLOP/s (best); "
          f"float32 {f32_mm_med:.1f} GFLOP/s (median of samples)")

    by_key = {(r["preset"], r["n"], r["prec"], r["pass_"]): r for r in rows}
    print("\n| preset | N | precision | pass | ms (median) | ms (best) | GFLOP | GFLOP/s | / f32 matmul | / bf16 matmul "
          "| bf16 speed-up | minor page faults (median) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        gfs = r["gflop"] / r["s"]
        bf = f"{gfs / bf16_mm:.2f}" if r["prec"] == "bf16" else ""
        su = ""
        if r["prec"] == "bf16":
            su = f"{by_key[(r['preset'], r['n'], 'f32', r['pass_'])]['s'] / r['s']:.2f}x"
        print(f"| {r['preset']} | {r['n']} | {r['prec']} | {r['pass_']} | {r['s'] * 1e3:.0f} | {r['best'] * 1e3:.0f} | {r['gflop']:.1f} | "
              f"{gfs:.1f} | {gfs / f32_mm:.2f} | {bf} | {su} | {r['faults']:.0f} |")
    print("\nall timings (s), in repetition order (the number of values is the number of repetitions):")
    for r in rows:
        print(f"  {r['preset']} N={r['n']} {r['prec']} {r['pass_']}: {', '.join(f'{x:.3f}' for x in r['all'])}")

    print("\nTargets:")
    k = TARGET_A
    if k in by_key:
        print("  (a) paper-joints N=2048 float32 fwd+bwd >= 60% of the float32 matmul rate:")
        for stat, step, ref in (("median step / median matmul sample", "s", f32_mm_med),
                                ("best step / best matmul", "best", f32_mm),
                                ("median step / best matmul (strictest)", "s", f32_mm)):
            ratio = by_key[k]["gflop"] / by_key[k][step] / ref
            print(f"      {stat:38s}: {ratio * 100:.1f}% -> {'PASS' if ratio >= 0.6 else 'FAIL'}")
        pairs = [by_key[k]["gflop"] / t / mm_rate for t, mm_rate in by_key[k]["paired"]]
        ratio = median(pairs)
        print(f"      {'median of paired step / sustained':38s}: {ratio * 100:.1f}% (for reference, not a pass "
              f"criterion: the sustained rate itself swings with the machine's load; each step against a "
              f"same-length block of f32 4096^3 matmuls right after it: "
              + ", ".join(f"{t:.2f} s at {r:.0f} GFLOP/s -> {x * 100:.0f}%" for (t, r), x in zip(by_key[k]["paired"], pairs))
              + ")")
    else:
        print("  (a) paper-joints N=2048 float32 fwd+bwd: not measured in this run")
    print("  (b) bfloat16 autocast >= 1.8x faster than float32 (ratio of medians | ratio of bests):")
    for r in rows:
        if r["prec"] == "bf16":
            f32 = by_key[(r["preset"], r["n"], "f32", r["pass_"])]
            su, sb = f32["s"] / r["s"], f32["best"] / r["best"]
            print(f"      {r['preset']:13s} N={r['n']:5d} {r['pass_']:8s}: {su:.2f}x -> {'PASS' if su >= 1.8 else 'FAIL'}"
                  f" | {sb:.2f}x -> {'PASS' if sb >= 1.8 else 'FAIL'}")
    print(f"\ntotal time {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
