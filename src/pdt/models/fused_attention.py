"""Self-attention for bfloat16 training on the CPU, with pdt's own fused backward kernel.

torch's CPU flash-attention backward reaches only 0.14-0.29 of this CPU's bfloat16 matmul rate
(`benchmarks/attention.py`), and at N = 8192 it is most of a `small` training step. pdt's kernel
(`csrc/attention.cpp`) computes the same gradients on AMX tiles through ATen's brgemm, in the
FlashAttention-2 order, and no N x N matrix is held. The forward stays torch's flash kernel
(`_scaled_dot_product_flash_attention_for_cpu`): it is good (a brgemm forward written like the
backward measured 15-30% slower), and it returns the log-sum-exp the backward needs.

The kernel is C++ built on first use with `torch.utils.cpp_extension` (ninja, the system C++
compiler and OpenMP; about 30 s, cached under `TORCH_EXTENSIONS_DIR`, default
`~/.cache/torch_extensions`). It serves bfloat16 CPU attention that needs gradients (training,
exact SGA under autocast); float32, inference and CUDA go to `F.scaled_dot_product_attention` as
before. The environment variable `PDT_FUSED_ATTENTION` chooses:
- `auto` (default): use the kernel where it builds and the CPU has AMX bfloat16; otherwise warn
  once, saying why, and fall back (below);
- `on`: fail with that reason instead of falling back;
- `off`: never the kernel, always the fallback.

The fallback for bfloat16 CPU attention that needs gradients computes it in float32 (inputs upcast,
output cast back to bfloat16), not with torch's bfloat16 flash backward. On a 2-core Zen 5 EPYC
with AVX512-BF16 and no AMX, a whole bfloat16 training step of the width-192 and width-256 joints
DiTs takes 0.98-1.02 times as long that way, `small`'s 1.15 times
(`benchmarks/results/joints_network_cost_bf16_zen5.txt`), and a bfloat16 run of the width-256
network with torch's backward stopped learning after 450 steps, as two bfloat16 `tiny` remeshing
runs had before (docs/performance.md).
"""
from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

import torch
import torch.nn.functional as F

ENV = "PDT_FUSED_ATTENTION"
SOURCE = Path(__file__).resolve().parent / "csrc" / "attention.cpp"
# Query and key/value block sizes of the kernel (chosen by sweeping 32-256 x 64-512 at N = 512-8192).
BLOCK_Q, BLOCK_K = 128, 256

_state: dict = {"ext": None, "error": None, "warned": False}


def mode() -> str:
    value = os.environ.get(ENV, "auto").strip().lower() or "auto"
    if value not in ("auto", "on", "off"):
        raise ValueError(f"{ENV} must be auto, on or off, not {value!r}")
    return value


def load_extension(verbose: bool = False):
    """Build (once) and return the kernel's module, or None with the reason kept in `unavailable_reason()`."""
    if _state["ext"] is not None or _state["error"] is not None:
        return _state["ext"]
    try:
        from torch.utils.cpp_extension import load
        # OpenMP: ATen's parallel_for is inline and runs serially without it. The module links the
        # libgomp torch already loaded (same soname), so there is one OpenMP runtime.
        ext = load(name="pdt_fused_attention", sources=[str(SOURCE)], extra_cflags=["-O3", "-fopenmp"],
                   extra_ldflags=["-fopenmp"], verbose=verbose)
        if not ext.available():
            raise RuntimeError("this CPU has no AMX bfloat16 tiles (or torch's brgemm cannot pack for them)")
        _state["ext"] = ext
    except Exception as err:  # a missing compiler or ninja, a failed build, an older CPU
        lines = [ln.strip() for ln in str(err).strip().splitlines() if ln.strip()]
        _state["error"] = f"{type(err).__name__}: {lines[0] if lines else 'no message'}"
    return _state["ext"]


def native_bfloat16(cpuinfo: str | None = None) -> bool | None:
    """Whether this CPU multiplies bfloat16 in hardware (AMX or AVX512-BF16), read from the flags of
    /proc/cpuinfo (or the given text); None where that cannot be read. Without it torch emulates
    bfloat16, and on the 2-core AMD EPYC without AVX-512 that we measured, a bfloat16 training step
    of `tiny` took 11 times as long as a float32 one."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return None
    flags = set()
    for line in cpuinfo.splitlines():
        if line.startswith("flags"):
            flags.update(line.split(":", 1)[-1].split())
    if not flags:
        return None
    return bool(flags & {"amx_bf16", "avx512_bf16"})


def unavailable_reason() -> str | None:
    return _state["error"]


def prepare() -> bool:
    """Build the kernel now (e.g. before a bfloat16 training run) rather than inside the first step.

    Returns whether it will be used; in `on` mode a failure raises."""
    if mode() == "off":
        return False
    ok = load_extension() is not None
    if not ok:
        _fallback()
    return ok


def _fallback() -> None:
    reason = unavailable_reason()
    if mode() == "on":
        raise RuntimeError(f"{ENV}=on but pdt's fused attention backward is unavailable: {reason}")
    if not _state["warned"]:
        _state["warned"] = True
        warnings.warn(f"pdt's fused bfloat16 attention backward is unavailable ({reason}); "
                      f"computing bfloat16 attention in float32 instead. Set {ENV}=off to silence this.", stacklevel=3)


def _unit_stride(t: torch.Tensor) -> torch.Tensor:
    return t if t.stride(-1) == 1 else t.contiguous()


class _FusedAttention(torch.autograd.Function):
    @staticmethod
    def forward(ctx, q, k, v):
        with torch.autocast("cpu", enabled=False):  # the inputs are bfloat16 already
            out, lse = torch.ops.aten._scaled_dot_product_flash_attention_for_cpu(q, k, v)[:2]
        ctx.save_for_backward(q, k, v, out, lse.contiguous())
        return out

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, dout):
        q, k, v, out, lse = ctx.saved_tensors
        dq, dk, dv = _state["ext"].attention_backward(q, k, v, out, _unit_stride(dout), lse,
                                                      1.0 / math.sqrt(q.shape[-1]), BLOCK_Q, BLOCK_K)
        return dq, dk, dv


def uses_fused(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> bool:
    """Whether `attention(q, k, v)` takes pdt's backward (loading it if needed)."""
    if not _cpu_bfloat16_with_grad(q, k, v):
        return False
    if q.dim() != 4 or q.shape[-1] % 2 or k.shape[-2] == 0 or mode() == "off":
        return False
    if load_extension() is None:
        _fallback()
        return False
    return True


def _cpu_bfloat16_with_grad(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> bool:
    return (torch.is_grad_enabled() and (q.requires_grad or k.requires_grad or v.requires_grad)
            and q.device.type == "cpu" and q.dtype == k.dtype == v.dtype == torch.bfloat16)


def attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """softmax(q k^T / sqrt(d)) v for (B, H, N, d) tensors; the value of F.scaled_dot_product_attention."""
    if uses_fused(q, k, v):
        return _FusedAttention.apply(_unit_stride(q), _unit_stride(k), _unit_stride(v))
    if _cpu_bfloat16_with_grad(q, k, v):
        with torch.autocast("cpu", enabled=False):  # the float32 fallback (module docstring)
            return F.scaled_dot_product_attention(q.float(), k.float(), v.float()).to(q.dtype)
    return F.scaled_dot_product_attention(q, k, v)
