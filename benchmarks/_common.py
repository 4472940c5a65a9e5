"""Shared helpers of the benchmark scripts: run header, random weights, FLOP counting, timing."""
from __future__ import annotations

import os
import platform
import shlex
import statistics
import sys
import time
from contextlib import nullcontext

import torch
from torch.utils.flop_counter import FlopCounterMode, sdpa_backward_flop, sdpa_flop

aten = torch.ops.aten


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def print_header(title: str) -> None:
    print(f"# {title}")
    print(f"command: {shlex.join([sys.executable] + sys.argv)}")
    print(f"torch {torch.__version__} | threads {torch.get_num_threads()} | cpu: {cpu_model()} "
          f"({os.cpu_count()} logical cores) | python {platform.python_version()}")
    try:
        print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    except OSError:
        pass
    print(f"started: {time.strftime('%Y-%m-%d %H:%M:%S')}", flush=True)


def randomize_(net: torch.nn.Module, seed: int = 0) -> torch.nn.Module:
    """Replace the zero-initialised weights (adaLN, head) by small random values, so that every
    branch contributes, as in a trained network. Other parameters keep their default init."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in net.parameters():
            if not p.any():
                p.copy_(torch.randn(p.shape, generator=g) * 0.02)
    return net


# The CPU flash-attention kernels have no formula in torch's FLOP counter: map them to torch's
# own SDPA formulas (same argument layout: q, k, v first; backward: grad_out, q, k, v first).
def _raw(formula):  # torch's registered formulas already take raw args: stop a second shape-wrapping
    def f(*args, **kwargs):
        return formula(*args, **kwargs)
    f._get_raw = True
    return f


FLOP_MAPPING = {
    aten._scaled_dot_product_flash_attention_for_cpu: _raw(sdpa_flop),
    aten._scaled_dot_product_flash_attention_for_cpu_backward: _raw(sdpa_backward_flop),
}


def count_flops(fn) -> int:
    """FLOPs of one call of fn() as counted by torch.utils.flop_counter (matmuls, convolutions,
    attention; elementwise ops are not counted)."""
    with FlopCounterMode(display=False, custom_mapping=FLOP_MAPPING) as fc:
        fn()
    return fc.get_total_flops()


def autocast(precision: str):
    return torch.autocast("cpu", dtype=torch.bfloat16) if precision == "bf16" else nullcontext()


def make_case(net: torch.nn.Module, n: int, precision: str, backward: bool):
    """One denoiser call (encode + forward, and the backward of an MSE when `backward`) on fixed
    inputs of N points, batch 1, in `precision` ("f32" or "bf16" autocast)."""
    dev = next(net.parameters()).device  # "meta" for FLOP counting without computing
    g = torch.Generator().manual_seed(0)
    ref = (torch.rand(1, n, 3, generator=g) - 0.5).to(dev)
    normals = torch.nn.functional.normalize(torch.randn(1, n, 3, generator=g), dim=-1).to(dev)
    x_t = torch.randn(1, n, 3, generator=g).to(dev)
    t = torch.tensor([500], device=dev)

    def fwd():
        with torch.no_grad(), autocast(precision):
            return net(x_t, t, f_ref=net.encode(ref, normals))

    def fwd_bwd():
        net.zero_grad(set_to_none=True)
        with autocast(precision):
            eps = net(x_t, t, f_ref=net.encode(ref, normals))
        eps.float().square().mean().backward()

    return fwd_bwd if backward else fwd


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def median(xs) -> float:
    return statistics.median(xs)


def matmul_rate(dtype: torch.dtype, n: int, tries: int = 3) -> float:
    """Best-of-`tries` GFLOP/s of an n x n by n x n matmul in `dtype`."""
    a, b = torch.randn(n, n).to(dtype), torch.randn(n, n).to(dtype)
    a @ b  # warm-up
    best = min(timed(lambda: a @ b) for _ in range(tries))
    return 2 * n**3 / best / 1e9
