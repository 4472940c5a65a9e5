"""pdt's fused bfloat16 attention backward (models/fused_attention.py) against float64 autograd."""
from __future__ import annotations

import warnings
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from pdt.models import fused_attention as fa
from pdt.models.dit import Attention


def _cpu_has_amx_bf16() -> bool:
    try:
        return "amx_bf16" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


# Where the CPU has AMX bfloat16 the kernel must build: a failed build fails here, it is not skipped.
needs_kernel = pytest.mark.skipif(not _cpu_has_amx_bf16(), reason="this CPU has no AMX bfloat16 tiles")


@pytest.fixture()
def kernel():
    ext = fa.load_extension()
    assert ext is not None, fa.unavailable_reason()
    return ext


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a.detach().double() - b.detach()).norm() / b.detach().norm())


@needs_kernel
@pytest.mark.parametrize("shape", [(1, 2, 300, 64), (2, 3, 77, 32), (1, 1, 513, 16), (2, 4, 1024, 64)])
def test_gradients_match_float64(kernel, shape):
    torch.manual_seed(sum(shape))
    q, k, v = (torch.randn(shape).bfloat16().requires_grad_() for _ in range(3))
    g = torch.randn(shape).bfloat16()
    out = fa._FusedAttention.apply(q, k, v)
    out.backward(g)
    ref = [x.detach().double().requires_grad_() for x in (q, k, v)]
    out64 = F.scaled_dot_product_attention(*ref)
    out64.backward(g.double())
    assert _rel(out, out64) < 1e-2
    # torch's own bfloat16 backward, the bar to match
    tq, tk, tv = (x.detach().clone().requires_grad_() for x in (q, k, v))
    F.scaled_dot_product_attention(tq, tk, tv).backward(g)
    for mine, theirs, exact in zip((q.grad, k.grad, v.grad), (tq.grad, tk.grad, tv.grad), ref):
        assert mine.dtype == torch.bfloat16 and mine.shape == exact.shape
        err, torch_err = _rel(mine, exact.grad), _rel(theirs, exact.grad)
        assert err < 6e-3, (err, torch_err)
        assert err < 1.5 * torch_err + 1e-4, (err, torch_err)


@needs_kernel
def test_kernel_sees_every_key(kernel):
    """A one-hot value on the last (padded-block) key: its weight must reach dq, dk, dv exactly once."""
    n, d = 300, 64  # 300 keys: the last key block is mostly padding
    q = torch.zeros(1, 1, n, d)
    k = torch.zeros(1, 1, n, d)
    v = torch.zeros(1, 1, n, d)
    v[0, 0, -1, 0] = 1.0  # uniform attention; only the last key carries value
    q, k, v = (x.bfloat16().requires_grad_() for x in (q, k, v))
    out = fa._FusedAttention.apply(q, k, v)
    assert torch.allclose(out[0, 0, :, 0].float(), torch.full((n,), 1.0 / n), rtol=1e-2)
    out[..., 0].sum().backward()
    # d out_i0 / d v_j0 = 1/n for every (i, j): dv[:, 0] = n * (1/n) = 1 for every key j
    assert torch.allclose(v.grad[0, 0, :, 0].float(), torch.ones(n), rtol=1e-2)
    assert float(v.grad[0, 0, :, 1:].abs().max()) == 0.0


@needs_kernel
def test_attention_layer_under_autocast_matches_torch_backward(kernel, monkeypatch):
    torch.manual_seed(0)
    layer = Attention(128, 2)
    x = torch.randn(2, 700, 128)
    grads = {}
    for mode in ("on", "off"):
        monkeypatch.setenv(fa.ENV, mode)
        layer.zero_grad()
        with torch.autocast("cpu", dtype=torch.bfloat16):
            q, k, v = (y.transpose(1, 2) for y in layer.qkv(x).view(2, 700, 3, 2, 64).unbind(2))
            assert fa.uses_fused(q, k, v) == (mode == "on")
            loss = layer(x).float().square().mean()
        loss.backward()
        grads[mode] = [p.grad.clone() for p in layer.parameters()]
    for a, b in zip(grads["on"], grads["off"]):
        assert float((a - b).norm() / b.norm()) < 2e-2


@needs_kernel
def test_strided_inputs_and_outputs(kernel):
    """q, k, v as the model makes them (views of one (B, N, 3, H, D) projection), any stride of dout."""
    torch.manual_seed(3)
    b, n, h, d = 2, 200, 3, 32
    qkv = torch.randn(b, n, 3, h, d).bfloat16()
    q, k, v = (y.transpose(1, 2) for y in qkv.unbind(2))
    assert not q.is_contiguous()
    out_s, lse = torch.ops.aten._scaled_dot_product_flash_attention_for_cpu(q, k, v)[:2]
    lse = lse.contiguous()
    qc, kc, vc = (x.contiguous() for x in (q, k, v))
    out_c = out_s.contiguous()
    assert not out_s.is_contiguous()
    g = torch.randn(b, n, h, d).bfloat16().transpose(1, 2)  # strided like the gradient of merged heads
    grads_s = kernel.attention_backward(q, k, v, out_s, g, lse, d ** -0.5, fa.BLOCK_Q, fa.BLOCK_K)
    grads_c = kernel.attention_backward(qc, kc, vc, out_c, g.contiguous(), lse, d ** -0.5,
                                        fa.BLOCK_Q, fa.BLOCK_K)
    for a, c, x in zip(grads_s, grads_c, (q, k, v)):
        assert a.shape == x.shape and torch.equal(a, c)


def test_float32_and_inference_keep_torch_attention(monkeypatch):
    monkeypatch.setenv(fa.ENV, "on")
    q = torch.randn(1, 2, 64, 32, requires_grad=True)
    assert not fa.uses_fused(q, q, q)  # float32
    qb = q.detach().bfloat16()
    assert not fa.uses_fused(qb, qb, qb)  # no gradient needed
    with torch.no_grad():
        qg = qb.clone().requires_grad_()
        assert not fa.uses_fused(qg, qg, qg)
    out = fa.attention(q, q, q)
    assert torch.equal(out, F.scaled_dot_product_attention(q, q, q))
    if _cpu_has_amx_bf16():
        qg = qb.clone().requires_grad_()
        assert fa.uses_fused(qg, qg, qg)
        monkeypatch.setenv(fa.ENV, "off")
        assert not fa.uses_fused(qg, qg, qg)


def test_unavailable_kernel_warns_once_or_fails_when_required(monkeypatch):
    monkeypatch.setattr(fa, "_state", {"ext": None, "error": "RuntimeError: no compiler", "warned": False})
    q = torch.randn(1, 2, 64, 32).bfloat16().requires_grad_()
    monkeypatch.setenv(fa.ENV, "auto")
    with pytest.warns(UserWarning, match="no compiler"):
        out = fa.attention(q, q, q)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fa.attention(q, q, q)  # warned once only
    # the fallback: float32 attention, cast back
    assert out.dtype == torch.bfloat16
    assert torch.equal(out, F.scaled_dot_product_attention(q.float(), q.float(), q.float()).bfloat16())
    monkeypatch.setenv(fa.ENV, "on")
    with pytest.raises(RuntimeError, match="no compiler"):
        fa.attention(q, q, q)
    monkeypatch.setenv(fa.ENV, "sometimes")
    with pytest.raises(ValueError, match="auto, on or off"):
        fa.mode()



def test_native_bfloat16_reads_the_cpu_flags():
    from pdt.models.fused_attention import native_bfloat16

    assert native_bfloat16("processor : 0\nflags : fpu sse avx2 amx_bf16 amx_tile\n") is True
    assert native_bfloat16("flags\t\t: fpu avx512f avx512_bf16\nflags : fpu\n") is True
    assert native_bfloat16("model name : AMD EPYC\nflags : fpu sse avx2 fma\n") is False
    assert native_bfloat16("no flags line here\n") is None
    assert native_bfloat16() in (True, False, None)


def test_fallback_computes_bfloat16_attention_in_float32(monkeypatch):
    """Without pdt's kernel, bfloat16 attention with gradients (training under autocast) runs in
    float32: its gradients are those of float32 attention on the same bfloat16 inputs, closer to
    float64 than torch's bfloat16 backward; without gradients it stays torch's bfloat16 attention."""
    monkeypatch.setenv(fa.ENV, "off")
    torch.manual_seed(1)
    shape = (2, 3, 300, 32)
    q, k, v = (torch.randn(shape).bfloat16().requires_grad_() for _ in range(3))
    g = torch.randn(shape).bfloat16()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = fa.attention(q, k, v)
    assert out.dtype == torch.bfloat16
    out.backward(g)
    ref = [x.detach().double().requires_grad_() for x in (q, k, v)]
    F.scaled_dot_product_attention(*ref).backward(g.double())
    f32 = [x.detach().float().requires_grad_() for x in (q, k, v)]
    F.scaled_dot_product_attention(*f32).backward(g.float())
    tq, tk, tv = (x.detach().clone().requires_grad_() for x in (q, k, v))
    F.scaled_dot_product_attention(tq, tk, tv).backward(g)
    for mine, f, theirs, exact in zip((q.grad, k.grad, v.grad), f32, (tq.grad, tk.grad, tv.grad), ref):
        assert mine.dtype == torch.bfloat16
        assert torch.equal(mine, f.grad.bfloat16())
        assert _rel(mine, exact.grad) <= _rel(theirs, exact.grad) + 1e-4
    with torch.no_grad():
        qb, kb, vb = (x.detach() for x in (q, k, v))
        assert torch.equal(fa.attention(qb, kb, vb), F.scaled_dot_product_attention(qb, kb, vb))
