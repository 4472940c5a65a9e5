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


def test_ref_offset_output():
    """model.output=ref-offset: the head is x0 - scale * ref, returned as the equivalent eps."""
    import dataclasses

    from pdt.diffusion.ddpm import Diffusion
    from pdt.diffusion.schedules import get_schedule

    diff = Diffusion(get_schedule("exponential", 1000))
    cfg = dataclasses.replace(CFG, output="ref-offset")
    ref, normals, x_t, t = _inputs()
    t = torch.tensor([0, 999])
    model = Denoiser(cfg, diff.alpha_bar, 2.0)
    # DiT zero init: the untrained network's x0 estimate is exactly its reference points
    x0_hat = diff.predict_x0(x_t, t, model(x_t, t, ref=ref, normals=normals))
    assert torch.allclose(x0_hat, 2.0 * ref, atol=1e-4)
    # trained weights: the eps it returns is the closed form of its own x0 estimate, at any t
    model = _randomise(model).double()
    ref, normals, x_t = ref.double(), normals.double(), x_t.double()
    t = torch.tensor([5, 700])
    eps = model(x_t, t, ref=ref, normals=normals)
    offset = model.final(_tokens(model, x_t, t, ref, normals), model.t_embed(t))
    ab = torch.as_tensor(diff.alpha_bar, dtype=torch.float64)[t].view(-1, 1, 1)
    assert torch.allclose(eps, (x_t - ab.sqrt() * (2.0 * ref + offset)) / (1 - ab).sqrt(), atol=1e-4)
    assert not torch.allclose(offset, torch.zeros_like(offset))
    with pytest.raises(ValueError, match="ref"):
        model(x_t, t, f_ref=model.encode(ref, normals))
    with pytest.raises(ValueError, match="alpha_bar"):
        Denoiser(cfg)


def test_ref_precond_output():
    """model.output=ref-precond: x0 = r + c_skip (x_t / sqrt(abar) - r) + c_out head (EDM, prior at r)."""
    import dataclasses

    from pdt.diffusion.ddpm import Diffusion
    from pdt.diffusion.schedules import get_schedule

    diff = Diffusion(get_schedule("exponential", 1000))
    cfg = dataclasses.replace(CFG, output="ref-precond", sigma_data=0.15)
    model = _randomise(Denoiser(cfg, diff.alpha_bar, 2.0)).double()
    ref, normals, x_t, _ = (a.double() if a.is_floating_point() else a for a in _inputs())
    t = torch.tensor([3, 999])
    eps = model(x_t, t, ref=ref, normals=normals)
    head = model.final(_tokens(model, x_t, t, ref, normals), model.t_embed(t))
    ab = torch.as_tensor(diff.alpha_bar, dtype=torch.float64)[t].view(-1, 1, 1)
    sigma2, sd2 = (1 - ab) / ab, 0.15**2
    r, y = 2.0 * ref, x_t / ab.sqrt()
    x0 = r + sd2 / (sigma2 + sd2) * (y - r) + (sigma2 * sd2 / (sigma2 + sd2)).sqrt() * head
    assert torch.allclose(diff.predict_x0(x_t, t, eps), x0, atol=1e-6)
    # the limits: almost clean (t = 3) the estimate starts at y, at t = T - 1 at the reference point
    zero = Denoiser(cfg, diff.alpha_bar, 2.0).double()
    x0_zero = diff.predict_x0(x_t, t, zero(x_t, t, ref=ref, normals=normals))
    assert torch.allclose(x0_zero[0], y[0], atol=1e-3) and torch.allclose(x0_zero[1], r[1], atol=1e-2)


def _tokens(model, x_t, t, ref, normals):
    tokens = model.encode(ref, normals) + model.pos_embed(x_t)
    c = model.t_embed(t)
    for block in model.blocks:
        tokens = block(tokens, c)
    return tokens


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


def test_distance_biased_attention_is_exact():
    """model.attention_bias=distance: each head's logits get -lambda_h |r_i - r_j|^2, computed through
    four extra q/k dimensions; it must equal the explicit N x N softmax, and lambda must learn."""
    import math

    from pdt.models.dit import Attention
    torch.manual_seed(0)
    attn = Attention(32, 4, distance_max=1000.0)
    x, r = torch.randn(2, 50, 32), torch.rand(2, 50, 3) - 0.5
    out = attn(x, r)
    q, k, v = (y.transpose(1, 2) for y in attn.qkv(x).view(2, 50, 3, 4, 8).unbind(2))
    lam = attn.log_lambda.exp().view(1, 4, 1, 1)
    d2 = ((r[:, :, None] - r[:, None]) ** 2).sum(-1)[:, None]
    w = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(8) - lam * d2, dim=-1)
    expected = attn.proj((w @ v).transpose(1, 2).reshape(2, 50, 32))
    assert torch.allclose(out, expected, atol=1e-5)
    assert not torch.allclose(out, attn(x, r.flip(1)), atol=1e-3), "the bias must depend on geometry"
    out.square().sum().backward()
    assert attn.log_lambda.grad is not None and attn.log_lambda.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="reference points"):
        attn(x)


def test_distance_bias_denoiser_is_equivariant_and_needs_ref():
    import dataclasses
    cfg = dataclasses.replace(CFG, attention_bias="distance")
    model = _randomise(Denoiser(cfg)).double()
    ref, normals, x_t, t = (a.double() if a.is_floating_point() else a for a in _inputs(n=80))
    perm = torch.randperm(80)
    out = model(x_t, t, ref=ref, normals=normals)
    assert torch.allclose(out[:, perm], model(x_t[:, perm], t, ref=ref[:, perm], normals=normals[:, perm]),
                          atol=1e-10)
    plain = Denoiser(CFG).double()
    plain.load_state_dict({k: v for k, v in model.state_dict().items() if "log_lambda" not in k})
    assert not torch.allclose(out, plain(x_t, t, ref=ref, normals=normals), atol=1e-4)
    with pytest.raises(ValueError, match="ref"):
        model(x_t, t, f_ref=model.encode(ref, normals))


def _explicit_pair_softmax(attn, x, p, r):
    """The attention weights of Attention(32, 4) with the bias -lambda_h |p_i - r_j|^2, as an
    explicit N x N softmax, and its values: (w (B, H, N, N), v (B, H, N, 8))."""
    import math
    b, n, _ = x.shape
    q, k, v = (y.transpose(1, 2) for y in attn.qkv(x).view(b, n, 3, 4, 8).unbind(2))
    lam = attn.log_lambda.exp().view(1, 4, 1, 1)
    d2 = ((p[:, :, None] - r[:, None]) ** 2).sum(-1)[:, None]
    return torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(8) - lam * d2, dim=-1), v


def test_cross_bias_queries_from_the_skip_estimate():
    """model.attention_bias=cross: the logits get -lambda_h |p_i - r_j|^2 with p_i the no-network
    estimate of x0 (ref-precond's skip term, in the unit box): ~r_i at high noise, ~y_i at low noise.
    The pair form of Attention must equal the explicit softmax, and the denoiser must pass p."""
    import dataclasses

    from pdt.diffusion.ddpm import Diffusion
    from pdt.diffusion.schedules import get_schedule
    from pdt.models.dit import Attention
    torch.manual_seed(0)
    attn = Attention(32, 4, distance_max=1000.0).double()
    x, p, r = (torch.randn(2, 50, 32).double(), torch.rand(2, 50, 3).double() - 0.5,
               torch.rand(2, 50, 3).double() - 0.5)
    w, v = _explicit_pair_softmax(attn, x, p, r)
    expected = attn.proj((w @ v).transpose(1, 2).reshape(2, 50, 32))
    assert torch.allclose(attn(x, (p, r)), expected, atol=1e-10)
    assert torch.allclose(attn.float()(x.float(), (p.float(), r.float())), expected.float(), atol=1e-4)
    attn.double()
    assert not torch.allclose(attn(x, (p, r)), attn(x, r), atol=1e-3)

    diff = Diffusion(get_schedule("exponential", 1000))
    cfg = dataclasses.replace(CFG, attention_bias="cross", sigma_data=0.15)
    model = _randomise(Denoiser(cfg, diff.alpha_bar, 2.0)).double()
    ref, normals, x_t, _ = (a.double() if a.is_floating_point() else a for a in _inputs())
    t = torch.tensor([3, 999])
    est = model.skip_estimate(x_t, t, ref)
    ab = torch.as_tensor(diff.alpha_bar, dtype=torch.float64)[t].view(-1, 1, 1)
    y = x_t / ab.sqrt() / 2.0
    assert torch.allclose(est[0], y[0], atol=1e-3) and torch.allclose(est[1], ref[1], atol=1e-2)
    seen = []
    hook = model.blocks[0].attn.register_forward_hook(lambda m, args, out: seen.append(args[1]))
    out = model(x_t, t, ref=ref, normals=normals)
    hook.remove()
    assert torch.allclose(seen[0][0], est) and seen[0][1] is ref
    perm = torch.randperm(50)
    assert torch.allclose(out[:, perm], model(x_t[:, perm], t, ref=ref[:, perm], normals=normals[:, perm]),
                          atol=1e-10)
    with pytest.raises(ValueError, match="ref"):
        model(x_t, t, f_ref=model.encode(ref, normals))
    with pytest.raises(ValueError, match="alpha_bar"):
        Denoiser(cfg)


def test_surface_bias_reads_the_reference_features_not_the_other_tokens():
    """model.attention_bias=surface: keys and values come from F_ref, so a token's output depends on
    its own x_t and on the shape, never on another token's x_t (no neighbour averaging of noise)."""
    import dataclasses

    from pdt.diffusion.ddpm import Diffusion
    from pdt.diffusion.schedules import get_schedule
    diff = Diffusion(get_schedule("exponential", 1000))
    cfg = dataclasses.replace(CFG, attention_bias="surface", output="ref-precond")
    model = _randomise(Denoiser(cfg, diff.alpha_bar, 2.0)).double()
    ref, normals, x_t, _ = (a.double() if a.is_floating_point() else a for a in _inputs())
    t = torch.tensor([40, 700])
    out = model(x_t, t, ref=ref, normals=normals)
    moved = x_t.clone()
    moved[:, 1:] += torch.randn_like(moved[:, 1:])
    again = model(moved, t, ref=ref, normals=normals)
    assert torch.allclose(again[:, 0], out[:, 0], atol=1e-10)
    assert not torch.allclose(again[:, 1:], out[:, 1:], atol=1e-4)
    other = ref.clone()
    other[:, 1:] += 0.05
    assert not torch.allclose(model(x_t, t, ref=other, normals=normals)[:, 0], out[:, 0], atol=1e-6)
    cross = Denoiser(dataclasses.replace(cfg, attention_bias="cross"), diff.alpha_bar, 2.0).double()
    cross.load_state_dict(model.state_dict())
    assert not torch.allclose(cross(moved, t, ref=ref, normals=normals)[:, 0],
                              cross(x_t, t, ref=ref, normals=normals)[:, 0], atol=1e-6)


def test_attention_offsets_return_where_each_head_looked():
    """model.attention_offsets: each head also returns sum_j w_ij r_j - p_i (three more value
    dimensions in the same fused call); it must equal the explicit softmax, reach the denoiser's
    output, keep it permutation-equivariant, and be refused without a distance bias."""
    import dataclasses

    from pdt.config import load_config
    from pdt.errors import PdtError
    from pdt.diffusion.ddpm import Diffusion
    from pdt.diffusion.schedules import get_schedule
    from pdt.models.dit import Attention
    torch.manual_seed(0)
    attn = Attention(32, 4, distance_max=1000.0, offsets=True).double()
    x, p, r = (torch.randn(2, 50, 32).double(), torch.rand(2, 50, 3).double() - 0.5,
               torch.rand(2, 50, 3).double() - 0.5)
    w, v = _explicit_pair_softmax(attn, x, p, r)
    offsets = w @ r[:, None] - p[:, None]  # (B, H, N, 3)
    expected = (attn.proj((w @ v).transpose(1, 2).reshape(2, 50, 32))
                + attn.offset_proj(Attention.OFFSET_SCALE * offsets.transpose(1, 2).reshape(2, 50, 12)))
    assert torch.allclose(attn(x, (p, r)), expected, atol=1e-10)
    # a head that attends (almost) only to the nearest reference point hands over the exact vector
    sharp = Attention(32, 1, distance_max=1e6, offsets=True).double()
    with torch.no_grad():
        sharp.qkv.weight.zero_()
        sharp.offset_proj.weight.zero_()
        sharp.offset_proj.weight[:3].copy_(torch.eye(3) / Attention.OFFSET_SCALE)
        sharp.offset_proj.bias.zero_()
        sharp.proj.weight.zero_()
        sharp.proj.bias.zero_()
    out = sharp(x, (p, r))
    d2 = ((p[0, :, None] - r[0, None]) ** 2).sum(-1)
    nearest = r[0, d2.argmin(-1)] - p[0]
    assert torch.allclose(out[0, :, :3], nearest, atol=1e-6)
    with pytest.raises(ValueError, match="distance bias"):
        Attention(32, 4, offsets=True)
    with pytest.raises(PdtError, match="model.attention_offsets needs model.attention_bias"):
        load_config("tiny", ["model.attention_offsets=true"])

    diff = Diffusion(get_schedule("exponential", 1000))
    cfg = dataclasses.replace(CFG, attention_bias="surface", output="ref-precond", attention_offsets=True)
    model = _randomise(Denoiser(cfg, diff.alpha_bar, 2.0)).double()
    ref, normals, x_t, _ = (a.double() if a.is_floating_point() else a for a in _inputs())
    t = torch.tensor([40, 700])
    out = model(x_t, t, ref=ref, normals=normals)
    perm = torch.randperm(ref.shape[1])
    assert torch.allclose(out[:, perm], model(x_t[:, perm], t, ref=ref[:, perm], normals=normals[:, perm]),
                          atol=1e-10)
    plain = Denoiser(dataclasses.replace(cfg, attention_offsets=False), diff.alpha_bar, 2.0).double()
    plain.load_state_dict({k: v for k, v in model.state_dict().items() if "offset_proj" not in k})
    assert not torch.allclose(out, plain(x_t, t, ref=ref, normals=normals), atol=1e-4)
    out.square().sum().backward()
    assert model.blocks[0].attn.offset_proj.weight.grad.abs().sum() > 0


def test_normal_spread_tells_flat_crease_and_corner_apart():
    """model.local_normals: the eigenvalues of the normals' second moment over the k nearest points
    are (0, 0, 1) on a flat patch, two non-zero along a crease, all three at a corner; the PVCNN
    input gains three channels, and the option needs the normals."""
    import dataclasses

    from pdt.config import load_config
    from pdt.errors import PdtError
    from pdt.models.pvcnn import PVCNN, normal_spread
    torch.manual_seed(0)
    pts, nrm = [], []
    for ax in range(3):  # three faces of a cube meeting at the origin
        p = torch.rand(300, 3) * 0.2
        p[:, ax] = 0.0
        n = torch.zeros(300, 3)
        n[:, ax] = -1.0
        pts.append(p)
        nrm.append(n)
    p, n = torch.cat(pts)[None], torch.cat(nrm)[None]
    ev = normal_spread(p, n, 16)[0]
    assert torch.allclose(ev.sum(-1), torch.ones(900), atol=1e-5)  # unit normals: trace 1
    r = p[0].norm(dim=-1)
    on_axis = [(p[0][:, i] < 0.01) & (p[0][:, j] < 0.01) for i, j in ((0, 1), (0, 2), (1, 2))]
    flat = (p[0] > 0.05).sum(-1) == 2  # inside a face, away from both creases
    crease = (on_axis[0] | on_axis[1] | on_axis[2]) & (r > 0.08)
    corner = r < 0.02
    assert flat.any() and crease.any() and corner.any()
    assert torch.allclose(ev[flat], torch.tensor([0.0, 0.0, 1.0]).expand(int(flat.sum()), 3), atol=1e-6)
    assert (ev[crease][:, 0] < 1e-6).all() and (ev[crease][:, 1] > 0.1).all()
    assert (ev[corner][:, 0] > 0.05).all()
    enc = PVCNN((8,), (4,), 16, True, local_k=16)
    assert enc.blocks[0].point_branch[0].in_channels == 9 and enc(p, n).shape == (1, 900, 16)
    with pytest.raises(ValueError, match="normals"):
        PVCNN((8,), (4,), 16, False, local_k=16)
    with pytest.raises(PdtError, match="model.local_normals needs model.use_normals"):
        load_config("tiny", ["model.local_normals=16", "model.use_normals=false"])
    model = _randomise(Denoiser(dataclasses.replace(CFG, local_normals=8))).double()
    ref, normals, x_t, t = (a.double() if a.is_floating_point() else a for a in _inputs(n=80))
    perm = torch.randperm(80)
    out = model(x_t, t, ref=ref, normals=normals)
    assert torch.allclose(out[:, perm], model(x_t[:, perm], t, ref=ref[:, perm], normals=normals[:, perm]),
                          atol=1e-8)


def test_encoder_blocks_refine_f_ref_from_the_reference_points_only():
    """model.encoder_depth: distance-biased transformer blocks over F_ref, before F_pos is added."""
    import dataclasses

    from pdt.models.regressor import Regressor
    cfg = dataclasses.replace(CFG, encoder_depth=2)
    model = _randomise(Denoiser(cfg)).double()
    ref, normals, x_t, t = (a.double() if a.is_floating_point() else a for a in _inputs(n=80))
    f = model.encode(ref, normals)
    assert len(model.encoder_blocks) == 2 and f.shape == (2, 80, 32)
    plain = Denoiser(CFG).double()
    plain.load_state_dict({k: v for k, v in model.state_dict().items() if not k.startswith("encoder_blocks.")})
    assert not torch.allclose(f, plain.encode(ref, normals), atol=1e-4)
    perm = torch.randperm(80)
    assert torch.allclose(model.encode(ref[:, perm], normals[:, perm]), f[:, perm], atol=1e-10)
    assert torch.allclose(model(x_t, t, f_ref=f), model(x_t, t, ref=ref, normals=normals), atol=1e-10)
    reg = Regressor(dataclasses.replace(CFG, kind="regression", encoder_depth=1))
    assert len(reg.encoder_blocks) == 1 and reg(ref.float(), normals.float()).shape == (2, 80, 3)


def test_pos_gate_starts_as_the_paper_and_gates_by_t():
    """model.pos_gate: F_in = F_ref + (1 + g(t)) F_pos with g zero at initialisation, so an untrained
    gated model equals the ungated one; once g is not zero, the positional term depends on t."""
    import dataclasses
    plain = _randomise(Denoiser(CFG))
    gated = Denoiser(dataclasses.replace(CFG, pos_gate=True))
    missing, unexpected = gated.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and all(k.startswith("pos_gate.") for k in missing) and missing
    ref, normals, x_t, t = _inputs()
    assert torch.allclose(gated(x_t, t, ref=ref, normals=normals), plain(x_t, t, ref=ref, normals=normals))
    with torch.no_grad():
        gated.pos_gate[-1].bias.fill_(-1.0)  # (1 + g) = 0: the positional embedding is switched off
    f = gated.encode(ref, normals)
    assert torch.allclose(gated(x_t, t, f_ref=f), gated(x_t + 0.5, t, f_ref=f), atol=1e-6)
    with torch.no_grad():
        gated.pos_gate[-1].weight.normal_(0, 0.05)
    assert not torch.allclose(gated(x_t, t, f_ref=f), gated(x_t + 0.5, t, f_ref=f), atol=1e-4)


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
