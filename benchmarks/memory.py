"""Peak host memory of PDT inference (encode + one denoiser step, no_grad), float32 and bfloat16
autocast. Each measurement runs in a fresh subprocess; the figure is its peak RSS (ru_maxrss) minus
its RSS right after `import torch` (before anything is built), and the total peak is shown too.

Run from the repository root:  PYTHONPATH=src .venv/bin/python benchmarks/memory.py [--quick]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
GB = 1024**3


def rss_now() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def child(a: argparse.Namespace) -> None:
    import resource

    import torch

    base_rss, base_peak = rss_now(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    sys.path.insert(0, HERE)
    from _common import autocast, randomize_
    from pdt.config import load_config
    from pdt.models.denoiser import Denoiser

    t0 = time.perf_counter()
    cfg = load_config(a.preset)
    torch.manual_seed(0)
    net = randomize_(Denoiser(cfg.model)).eval()
    weights = sum(t.numel() * t.element_size() for t in list(net.parameters()) + list(net.buffers()))
    after_build = rss_now()
    n = a.points
    ref = torch.rand(1, n, 3) - 0.5
    normals = torch.nn.functional.normalize(torch.randn(1, n, 3), dim=-1)
    x_t, t = torch.randn(1, n, 3), torch.tensor([500])
    with torch.no_grad(), autocast(a.precision):
        eps = net(x_t, t, f_ref=net.encode(ref, normals))
    assert eps.shape == (1, n, 3)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    print(json.dumps(dict(precision=a.precision, base_rss=base_rss, base_peak=base_peak, after_build=after_build,
                          peak=peak, weights=weights, params=sum(p.numel() for p in net.parameters()),
                          seconds=time.perf_counter() - t0)))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="paper-remesh")
    p.add_argument("--points", type=int, default=8192)
    p.add_argument("--target-gb", type=float, default=4.0, help="target for peak minus baseline (GiB)")
    p.add_argument("--quick", action="store_true", help="smoke run: small preset, N=2048")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--precision", default="f32", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.quick:
        a.preset, a.points = "small", 2048
    if a.child:
        return child(a)
    sys.path.insert(0, HERE)
    from _common import print_header

    print_header(f"memory: peak RSS of {a.preset} inference (encode + one forward, no_grad), N={a.points}, batch 1")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(x for x in [os.path.join(os.path.dirname(HERE), "src"),
                                                    env.get("PYTHONPATH", "")] if x)
    results = []
    for prec in ("f32", "bf16"):
        print(f"  running {prec} in a fresh subprocess ...", flush=True)
        cmd = [sys.executable, os.path.abspath(__file__), "--child", "--preset", a.preset,
               "--points", str(a.points), "--precision", prec]
        out = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if out.returncode != 0:
            print(out.stderr)
            raise SystemExit(f"child {prec} failed with exit code {out.returncode}")
        results.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(f"  {prec} done in {results[-1]['seconds']:.0f} s", flush=True)
    w = results[0]
    print(f"\nweights: {w['params'] / 1e6:.1f}M parameters, {w['weights'] / GB:.3f} GiB in float32 "
          f"(parameters + buffers); a bfloat16 copy would be {w['params'] * 2 / GB:.3f} GiB")
    print("\n| precision | RSS after import torch | RSS after build | peak RSS (total) | peak - baseline | "
          f"target < {a.target_gb:g} GiB |")
    print("|---|---|---|---|---|---|")
    verdicts = []
    for r in results:
        inc = r["peak"] - r["base_rss"]
        ok = inc < a.target_gb * GB
        verdicts.append((r["precision"], inc, r["peak"], ok))
        print(f"| {r['precision']} | {r['base_rss'] / GB:.3f} GiB | {r['after_build'] / GB:.3f} GiB | "
              f"{r['peak'] / GB:.3f} GiB | {inc / GB:.3f} GiB | {'PASS' if ok else 'FAIL'} |")
    print("\nTarget: peak memory of inference under "
          f"{a.target_gb:g} GiB (peak RSS minus the RSS after importing torch):")
    for prec, inc, peak, ok in verdicts:
        print(f"  {prec:5s}: {inc / GB:.3f} GiB (total peak {peak / GB:.3f} GiB) -> {'PASS' if ok else 'FAIL'}")


if __name__ == "__main__":
    main()
