"""Sampling time per shape (pdt.api.sample) against the number of steps, and the per-step overhead
of SGA (Jacobian-free and exact) relative to an unguided step, measured side by side.

The model has random weights (timing only). The per-step cost of a mode is the slope between two
step counts (S and 2S), so the per-shape constant work (surface sampling, encode, AABB tree,
clustering) cancels out. SGA is active on every step (sample.sga_start=1.0, rho > 0).

The slope compares separate runs, so drift of this shared machine between runs enters it. The
Jacobian-free target is therefore judged by a direct measurement inside single runs: the time
spent in the guidance hook (closest-point query and gradient) on each guided step against the rest
of the same step, median over steps, with SGA on every step and over the preset's default range.

Run from the repository root:  PYTHONPATH=src .venv/bin/python benchmarks/sampling.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from contextlib import contextmanager

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import torch  # noqa: E402

from _common import median, print_header, randomize_, timed  # noqa: E402
from pdt.api import PDTModel, sample  # noqa: E402
from pdt.config import load_config  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from pdt.diffusion.guidance import SurfaceGuidance  # noqa: E402
from pdt.geometry.io import Mesh, load_mesh  # noqa: E402
from pdt.models.denoiser import Denoiser, parameter_count  # noqa: E402
from pdt.training import build_diffusion  # noqa: E402

MODES = {"none": dict(sga="none"), "surface (Jacobian-free)": dict(sga="surface", exact_sga=False),
         "surface exact": dict(sga="surface", exact_sga=True)}


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="small")
    p.add_argument("--points", type=int, default=2048)
    p.add_argument("--steps", nargs="+", type=int, default=[10, 50, 200],
                   help="step counts of the time-per-shape curve (preset's own SGA settings; one run each); "
                        "the all-T-steps figure is extrapolated unless T is listed")
    p.add_argument("--sga-steps", type=int, default=5, help="S: SGA overhead from runs of S and 2S steps")
    p.add_argument("--repeats", type=int, default=3, help="interleaved repetitions of the SGA comparison")
    p.add_argument("--direct-steps", type=int, default=40,
                   help="respaced steps of each run of the direct (in-run) SGA overhead measurement")
    p.add_argument("--rho", type=float, default=0.05, help="SGA step size (> 0)")
    p.add_argument("--mesh", default=None,
                   help="input mesh (default: a dense 20,480-face icosphere, so SGA's closest-point queries cost what they cost on real inputs)")
    p.add_argument("--threads", type=int, default=0, help="torch.set_num_threads (0: torch's default)")
    p.add_argument("--quick", action="store_true", help="smoke run: N=512, steps 5 10, S=3, 2 repeats")
    a = p.parse_args()
    if a.quick:
        a.points, a.steps, a.sga_steps, a.repeats, a.direct_steps = 512, [5, 10], 3, 2, 10
    if a.rho <= 0:
        p.error("--rho must be > 0")
    return a


@contextmanager
def hook_timer():
    """Record the duration of every SurfaceGuidance.grad_x0 call (the Jacobian-free SGA hook)."""
    durations: list[tuple[float, float]] = []  # (end time, duration)
    original = SurfaceGuidance.grad_x0

    def timed_hook(self, x0_hat):
        t = time.perf_counter()
        out = original(self, x0_hat)
        end = time.perf_counter()
        durations.append((end, end - t))
        return out

    SurfaceGuidance.grad_x0 = timed_hook
    try:
        yield durations
    finally:
        SurfaceGuidance.grad_x0 = original


def direct_overhead(model, mesh, points: int, steps: int) -> tuple[float, float, int, float]:
    """One respaced DDPM run of `steps` steps with Jacobian-free surface SGA: per guided step, the
    hook's time over the rest of the step. Returns (median ratio, median hook ms, guided steps,
    median ms of the rest of a guided step)."""
    stamps: list[float] = []
    with hook_timer() as hooks:
        t_start = time.perf_counter()
        sample(model, mesh, num_points=points, steps=steps, sga="surface", exact_sga=False,
               callback=lambda k, t, x, x0: stamps.append(time.perf_counter()))
    ratios, hook_ms, rest_ms = [], [], []
    bounds = [t_start] + stamps
    for end, dur in hooks:
        # the step that contains this hook call: the first callback stamp after it
        k = next((i for i, s in enumerate(stamps) if s >= end), None)
        if k is None or k == 0:
            continue  # the first step also carries per-shape setup (surface sampling, encode)
        step = bounds[k + 1] - bounds[k]
        ratios.append(dur / (step - dur))
        hook_ms.append(dur * 1e3)
        rest_ms.append((step - dur) * 1e3)
    return median(ratios), median(hook_ms), len(ratios), median(rest_ms)


def main() -> None:
    a = parse_args()
    if a.threads:
        torch.set_num_threads(a.threads)
    print_header(f"sampling: time per shape and SGA overhead, preset {a.preset}, N={a.points}, random weights")
    cfg = load_config(a.preset)
    cfg_all = cfg.override(["sample.sga_start=1.0"])  # SGA active on every step
    torch.manual_seed(0)
    net = randomize_(Denoiser(cfg.model)).eval()
    dev = torch.device("cpu")
    model = PDTModel(cfg, net, build_diffusion(cfg), 0, dev)
    model_all = PDTModel(cfg_all, net, build_diffusion(cfg_all), 0, dev)
    if a.mesh:
        mesh, name = load_mesh(a.mesh, require_faces=True), a.mesh
    else:
        ico = trimesh.creation.icosphere(subdivisions=5)
        mesh, name = Mesh(np.asarray(ico.vertices, dtype=np.float64), np.asarray(ico.faces, dtype=np.int64)), "icosphere-5"
    sc = cfg.sample
    print(f"{parameter_count(net) / 1e6:.1f}M params | shape {name}: {len(mesh.vertices)} vertices, "
          f"{len(mesh.faces)} faces | T={model.diffusion.T} | sampler {sc.sampler}")
    sample(model, mesh, num_points=a.points, steps=2, sga="none")  # warm-up

    t0 = time.perf_counter()
    print(f"\n## Time per shape vs steps (preset's sample config: sga={sc.sga}, rho={sc.sga_rho}, "
          f"sga_start={sc.sga_start}, exact={sc.sga_exact}; one run each)", flush=True)
    curve = []
    for k in a.steps:
        dt = timed(lambda: sample(model, mesh, num_points=a.points, steps=k))
        curve.append((k, dt))
        print(f"  steps={k}: {dt:.2f} s ({time.perf_counter() - t0:.0f} s elapsed)", flush=True)
    print("\n| steps | s per shape | ms per step |\n|---|---|---|")
    for k, dt in curve:
        print(f"| {k} | {dt:.2f} | {dt / k * 1e3:.0f} |")
    T = model.diffusion.T
    if len(curve) >= 2 and T not in a.steps:  # least-squares line time = c + k * per_step
        ks, ts = torch.tensor([float(k) for k, _ in curve]), torch.tensor([dt for _, dt in curve])
        per = float(((ks - ks.mean()) * (ts - ts.mean())).sum() / ((ks - ks.mean()) ** 2).sum())
        c = float(ts.mean()) - per * float(ks.mean())
        print(f"| {T} (all steps, the paper; EXTRAPOLATED from the line fit, not measured) | "
              f"{c + per * T:.1f} | {per * 1e3:.0f} |")

    S = a.sga_steps
    print(f"\n## SGA overhead: steps {S} and {2 * S}, SGA on every step (sample.sga_start=1.0, rho={a.rho}), "
          f"{a.repeats} interleaved repetitions", flush=True)
    runs = [(m, k) for m in MODES for k in (S, 2 * S)]
    times = {r: [] for r in runs}
    for rep in range(a.repeats):
        order = runs[rep % len(runs):] + runs[:rep % len(runs)]
        for m, k in order:
            times[(m, k)].append(timed(lambda: sample(model_all, mesh, num_points=a.points, steps=k,
                                                      rho=a.rho, **MODES[m])))
        print(f"  repeat {rep + 1}/{a.repeats} done ({time.perf_counter() - t0:.0f} s elapsed)", flush=True)
    # per-step cost per repetition (slope between S and 2S), then the median over repetitions
    slope = {m: [(times[(m, 2 * S)][i] - times[(m, S)][i]) / S for i in range(a.repeats)] for m in MODES}
    base = median(slope["none"])
    print("\n| mode | s per shape, S steps | s per shape, 2S steps | ms per step | overhead vs unguided step |")
    print("|---|---|---|---|---|")
    over = {}
    for m in MODES:
        ms = median(slope[m])
        # ratio per repetition (side by side), then the median
        over[m] = median([slope[m][i] / slope["none"][i] - 1 for i in range(a.repeats)])
        print(f"| {m} | {median(times[(m, S)]):.2f} | {median(times[(m, 2 * S)]):.2f} | {ms * 1e3:.0f} | "
              f"{'-' if m == 'none' else f'{over[m] * 100:+.0f}%'} |")
    print("\nall timings (s), in repetition order:")
    for r in runs:
        print(f"  {r[0]}, {r[1]} steps: {', '.join(f'{x:.3f}' for x in times[r])}")
    print(f"unguided step (median slope): {base * 1e3:.1f} ms")
    jf = over["surface (Jacobian-free)"]

    K = a.direct_steps
    print(f"\n## SGA overhead measured inside each run: {K} respaced DDPM steps, Jacobian-free surface SGA, "
          f"hook time / rest of the same step (median over guided steps, first step excluded)", flush=True)
    print("\n| SGA range | guided steps | hook ms | rest of step ms | overhead |\n|---|---|---|---|---|")
    direct = {}
    for label, m in (("every step (sga_start=1.0)", model_all),
                     (f"preset default (sga_start={cfg.sample.sga_start})", model)):
        r, h, n, rest = direct_overhead(m, mesh, a.points, K)
        direct[label] = r
        print(f"| {label} | {n} | {h:.1f} | {rest:.0f} | {r * 100:+.1f}% |", flush=True)
    worst = max(direct.values())
    print("\nTargets:")
    print(f"  Jacobian-free SGA overhead <= 25% of an unguided step (direct, worst range): {worst * 100:+.1f}% -> "
          f"{'PASS' if worst <= 0.25 else 'FAIL'}")
    print(f"  (slope between separate runs, for reference: {jf * 100:+.1f}%)")
    print(f"  exact SGA overhead (reported, no target): {over['surface exact'] * 100:+.1f}%")
    print(f"\ntotal time {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
