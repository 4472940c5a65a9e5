"""The network: shapes, zero output at initialisation, permutation equivariance, PVCNN ops vs naive loops."""
import itertools

import numpy as np
import pytest
import torch

from pdt.config import ModelConfig, load_config
from pdt.models.denoiser import Denoiser, parameter_count
from pdt.models.pvcnn import devoxelize, voxelize

CFG = ModelConfig(width=32, depth=2, heads=4, pvcnn_channels=(8, 16), pvcnn_resolutions=(6, 4), pos_frequencies=4)


def _inputs(b=2, n=50, seed=0):
    g = torch.Generator().manual_seed(seed)
    ref = torch.rand(b, n, 3, generator=g) - 0.5
    normals = torch.nn.functional.normalize(torch.randn(b, n, 3, generator=g), dim=-1)
    x_t = torch.randn(b, n, 3, generator=g)
    t = torch.randint(0, 1000, (b,), generator=g)
    return ref, normals, x_t, t


def _randomise(model):
    torch.manual_seed(1)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return model


def test_shapes_and_zero_init():
    model = Denoiser(CFG)
    ref, normals, x_t, t = _inputs()
    f_ref = model.encode(ref, normals)
    assert f_ref.shape == (2, 50, 32)
    eps = model(x_t, t, f_ref=f_ref)
    assert eps.shape == (2, 50, 3)
    assert torch.count_nonzero(eps) == 0, "DiT zero init: the untrained network outputs 0"
    assert torch.equal(model(x_t, t, ref=ref, normals=normals), eps)


def test_residual_stream_is_row_major():
    """The encoder's features and every block's tokens are contiguous (B, N, C): a transposed layout
    would make each residual add and layer norm a strided copy (it once cost up to 15% of a step)."""
    model = _randomise(Denoiser(CFG))
    ref, normals, x_t, t = _inputs()
    f_ref = model.encode(ref, normals)
    assert f_ref.is_contiguous()
    seen = []
    hooks = [b.register_forward_hook(lambda m, i, o: seen.append((i[0].is_contiguous(), o.is_contiguous())))
             for b in model.blocks]
    f_bcn = f_ref.transpose(1, 2).contiguous().transpose(1, 2)  # same values, (B, C, N) memory
    assert not f_bcn.is_contiguous()
    eps = model(x_t, t, f_ref=f_bcn)
    for h in hooks:
        h.remove()
    assert seen == [(True, True)] * len(model.blocks)
    assert torch.allclose(eps, model(x_t, t, f_ref=f_ref), atol=1e-6)


def test_any_number_of_points():
    model = _randomise(Denoiser(CFG))
    for n in (1, 7, 300):
        ref, normals, x_t, t = _inputs(n=n)
        assert model(x_t, t, ref=ref, normals=normals).shape == (2, n, 3)


def test_permutation_equivariance():
    model = _randomise(Denoiser(CFG)).double()
    ref, normals, x_t, t = (a.double() if a.is_floating_point() else a for a in _inputs(n=80))
    perm = torch.randperm(80)
    out = model(x_t, t, ref=ref, normals=normals)
    out_p = model(x_t[:, perm], t, ref=ref[:, perm], normals=normals[:, perm])
    assert torch.allclose(out[:, perm], out_p, atol=1e-10)
    # and it is not trivially constant: pairing matters
    shuffled = model(x_t[:, perm], t, ref=ref, normals=normals)
    assert not torch.allclose(out[:, perm], shuffled, atol=1e-4)


def test_depends_on_t_and_x_t():
    model = _randomise(Denoiser(CFG))
    ref, normals, x_t, t = _inputs()
    f = model.encode(ref, normals)
    base = model(x_t, t, f_ref=f)
    assert not torch.allclose(base, model(x_t, (t + 300) % 1000, f_ref=f))
    assert not torch.allclose(base, model(x_t + 0.1, t, f_ref=f))


def test_normals_required_when_configured():
    model = Denoiser(CFG)
    ref, _, _, _ = _inputs()
    with pytest.raises(ValueError, match="normals"):
        model.encode(ref)


def test_ref_precond_wrapper():
    """model.output=ref-precond: the bare network's head becomes eps outside it (diffusion/precond.py),
    x0 = r + c_skip (x_t / sqrt(abar) - r) + c_out head (EDM, prior at r); the network holds no schedule."""
    import dataclasses

    from pdt.config import Config
    from pdt.diffusion.ddpm import Diffusion
    from pdt.diffusion.precond import RefPrecond, eps_model
    from pdt.diffusion.schedules import get_schedule

    diff = Diffusion(get_schedule("exponential", 1000))
    cfg = dataclasses.replace(CFG, output="ref-precond", sigma_data=0.15)
    net = _randomise(Denoiser(cfg)).double()
    assert not any("ab" in name for name, _ in net.named_buffers()), "the network must not know alpha_bar"
    model = RefPrecond(net, diff, 2.0, 0.15)
    ref, normals, x_t, _ = (a.double() if a.is_floating_point() else a for a in _inputs())
    t = torch.tensor([3, 999])
    eps = model(x_t, t, ref=ref, normals=normals)
    head = net(x_t, t, ref=ref, normals=normals)
    ab = torch.as_tensor(diff.alpha_bar, dtype=torch.float64)[t].view(-1, 1, 1)
    sigma2, sd2 = (1 - ab) / ab, 0.15**2
    r, y = 2.0 * ref, x_t / ab.sqrt()
    x0 = r + sd2 / (sigma2 + sd2) * (y - r) + (sigma2 * sd2 / (sigma2 + sd2)).sqrt() * head
    assert torch.allclose(diff.predict_x0(x_t, t, eps), x0, atol=1e-6)
    assert torch.allclose(eps, (x_t - ab.sqrt() * x0) / (1 - ab).sqrt(), atol=1e-6)
    f_ref = model.encode(ref, normals)
    assert torch.equal(model(x_t, t, f_ref=f_ref, ref=ref), eps)
    with pytest.raises(ValueError, match="ref"):
        model(x_t, t, f_ref=f_ref)
    # the limits: almost clean (t = 3) the estimate starts at y, at t = T - 1 at the reference point
    zero = RefPrecond(Denoiser(cfg).double(), diff, 2.0, 0.15)
    x0_zero = diff.predict_x0(x_t, t, zero(x_t, t, ref=ref, normals=normals))
    assert torch.allclose(x0_zero[0], y[0], atol=1e-3) and torch.allclose(x0_zero[1], r[1], atol=1e-2)
    # eps_model picks the wrapper from the config; model.output=eps is the bare network
    full = Config(model=cfg)
    assert isinstance(eps_model(net, diff, full), RefPrecond)
    assert eps_model(net, diff, Config(model=CFG)) is net


def test_attention_equals_the_explicit_softmax():
    """Attention through the fused kernel is softmax(q k^T / sqrt(d)) v per head, then the output projection."""
    import math

    from pdt.models.dit import Attention
    torch.manual_seed(0)
    attn = Attention(32, 4).double()
    x = torch.randn(2, 50, 32, dtype=torch.float64)
    q, k, v = (y.transpose(1, 2) for y in attn.qkv(x).view(2, 50, 3, 4, 8).unbind(2))
    w = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(8), dim=-1)
    assert torch.allclose(attn(x), attn.proj((w @ v).transpose(1, 2).reshape(2, 50, 32)), atol=1e-10)


def voxelize_naive(features, points, r):
    b, c, n = features.shape
    grid = torch.zeros(b, c, r, r, r, dtype=features.dtype)
    count = torch.zeros(b, r, r, r, dtype=features.dtype)
    for bi in range(b):
        for i in range(n):
            ix, iy, iz = [int(round(float(min(max(points[bi, i, k] + 0.5, 0.0), 1.0)) * (r - 1))) for k in range(3)]
            grid[bi, :, ix, iy, iz] += features[bi, :, i]
            count[bi, ix, iy, iz] += 1
    return grid / count.clamp(min=1)[:, None]


def devoxelize_naive(grid, points):
    b, c, r = grid.shape[0], grid.shape[1], grid.shape[-1]
    out = torch.zeros(b, c, points.shape[1], dtype=grid.dtype)
    for bi in range(b):
        for i in range(points.shape[1]):
            u = [float(min(max(points[bi, i, k] + 0.5, 0.0), 1.0)) * (r - 1) for k in range(3)]
            lo = [min(int(np.floor(v)), r - 2) for v in u]
            fr = [v - l for v, l in zip(u, lo)]
            for dx, dy, dz in itertools.product((0, 1), repeat=3):
                w = (fr[0] if dx else 1 - fr[0]) * (fr[1] if dy else 1 - fr[1]) * (fr[2] if dz else 1 - fr[2])
                out[bi, :, i] += w * grid[bi, :, lo[0] + dx, lo[1] + dy, lo[2] + dz]
    return out


@pytest.mark.parametrize("r", [2, 5, 8])
def test_voxelize_devoxelize_match_naive(r):
    g = torch.Generator().manual_seed(r)
    pts = (torch.rand(2, 60, 3, generator=g, dtype=torch.float64) - 0.5) * 1.1  # some outside: clamped
    feats = torch.randn(2, 4, 60, generator=g, dtype=torch.float64)
    grid = voxelize(feats, pts, r)
    assert torch.allclose(grid, voxelize_naive(feats, pts, r), atol=1e-12)
    assert torch.allclose(devoxelize(grid, pts), devoxelize_naive(grid, pts), atol=1e-10)


def test_devoxelize_axis_order():
    # a grid that varies along x only must give values varying with the points' x only
    r = 4
    grid = torch.arange(r, dtype=torch.float64).view(1, 1, r, 1, 1).expand(1, 1, r, r, r).contiguous()
    pts = torch.tensor([[[-0.5, 0.3, -0.2], [0.5, -0.5, 0.1], [0.0, 0.0, 0.0]]], dtype=torch.float64)
    vals = devoxelize(grid, pts)[0, 0]
    assert torch.allclose(vals, torch.tensor([0.0, 3.0, 1.5], dtype=torch.float64))


@pytest.mark.parametrize("preset,expected_min,expected_max", [("tiny", 0.2e6, 3e6), ("paper-joints", 20e6, 60e6),
                                                              ("paper-remesh", 200e6, 300e6)])
def test_preset_sizes(preset, expected_min, expected_max):
    cfg = load_config(preset)
    with torch.device("meta"):
        n = parameter_count(Denoiser(cfg.model))
    assert expected_min < n < expected_max, n


def test_bfloat16_autocast_keeps_embeddings_and_final_layer_float32():
    """Under bfloat16 autocast the DiT blocks run in bfloat16, but the timestep and positional
    embeddings and the final layer see and return float32, and the output is float32; without
    autocast nothing changes."""
    model = _randomise(Denoiser(CFG))
    ref, normals, x_t, t = _inputs()
    seen = {}

    def hook(name):
        def fn(module, inputs, output):
            seen[name] = (inputs[0].dtype, output.dtype)
        return fn

    for name, module in [("t", model.t_embed.mlp[0]), ("pos", model.pos_embed.mlp[0]), ("final", model.final.linear),
                         ("block", model.blocks[0].attn.qkv)]:
        module.register_forward_hook(hook(name))
    plain = model(x_t, t, ref=ref, normals=normals)
    assert all(dtypes == (torch.float32, torch.float32) for dtypes in seen.values()), seen
    with torch.autocast("cpu", dtype=torch.bfloat16):
        mixed = model(x_t, t, ref=ref, normals=normals)
    assert seen["block"][1] == torch.bfloat16, "the blocks should run in bfloat16"
    for name in ("t", "pos", "final"):
        assert seen[name] == (torch.float32, torch.float32), (name, seen[name])
    assert mixed.dtype == torch.float32
    assert float((mixed - plain).norm() / plain.norm()) < 0.05
