"""DiT blocks (Peebles & Xie 2023) over point tokens, with adaLN-Zero timestep conditioning.

Reads in the order of the paper's Fig. 2: timestep embedding -> N DiT blocks (self-attention and
FFN, each modulated by scale/shift/gate from the timestep) -> final adaLN layer -> linear head.
Attention uses scaled_dot_product_attention, so no N x N matrix is held (flash / memory-efficient
kernels where available); bfloat16 training on the CPU takes pdt's fused backward
(fused_attention.py).
"""
from __future__ import annotations

import math

import torch
from torch import nn

from .fused_attention import attention


def timestep_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding of (B,) timesteps -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = t.float()[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[:, :1])], dim=-1)
    return emb


class TimestepEmbedder(nn.Module):
    def __init__(self, width: int, frequency_dim: int = 256):
        super().__init__()
        self.frequency_dim = frequency_dim
        self.mlp = nn.Sequential(nn.Linear(frequency_dim, width), nn.SiLU(), nn.Linear(width, width))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        return self.mlp(timestep_embedding(t, self.frequency_dim).to(self.mlp[0].weight.dtype))  # (B, C)


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    return x * (1 + scale[:, None]) + shift[:, None]


def distance_lambdas(heads: int, largest: float) -> torch.Tensor:
    """Initial per-head lambdas of the distance bias: ~0 (a global head), then geometric up to largest."""
    if heads == 1:
        return torch.tensor([largest])
    return torch.tensor([1e-2] + [largest ** (k / (heads - 1)) for k in range(1, heads)])


class Attention(nn.Module):
    """Multi-head self-attention; with distance_max set, each head h adds -lambda_h |p_i - r_j|^2 to
    its logits (r: the tokens' reference points, lambda_h = exp(log_lambda_h) learnable; p: the
    query tokens' positions, r itself unless geo is a pair (p, r)).

    The bias is exact and keeps the fused kernels: with D = d + 4, q' = [q sqrt(D/d), sqrt(D) (p_i, 1)],
    k' = [k, 2 lambda r_j, -lambda |r_j|^2], v' = [v, 0], so q'.k'/sqrt(D) = q.k/sqrt(d) - lambda
    |p_i - r_j|^2 + lambda |p_i|^2, and the last term is constant along each softmax row. It runs in
    float32 (bfloat16 would round lambda r_i.r_j to whole logits).

    With offsets=True each head also returns where it looked: o_h,i = sum_j w_h,ij r_j - p_i, the
    offset from the query position to the attention-weighted mean of the reference points (three
    more value dimensions, v' = [v, r_j, 0], in the same fused call). A linear map of the offsets of
    all heads (times OFFSET_SCALE, so that they have about unit scale) joins the output. A head that
    picks out a vertex-like reference point then hands the token the exact vector to it, instead of
    making the network rebuild positions from features.
    """

    OFFSET_SCALE = 10.0

    def __init__(self, width: int, heads: int, distance_max: float | None = None, offsets: bool = False):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(width, 3 * width)
        self.proj = nn.Linear(width, width)
        if distance_max is not None:
            self.log_lambda = nn.Parameter(distance_lambdas(heads, distance_max).log())
        else:
            self.log_lambda = None
        if offsets and distance_max is None:
            raise ValueError("attention offsets need the distance bias (distance_max)")
        self.offset_proj = nn.Linear(3 * heads, width) if offsets else None

    def forward(self, x: torch.Tensor, geo: torch.Tensor | tuple[torch.Tensor, torch.Tensor] | None = None,
                source: torch.Tensor | None = None) -> torch.Tensor:
        """x: (B, N, C) tokens; source: (B, N, C) tokens to take keys and values from (default x)."""
        b, n, c = x.shape
        # unbind (not qkv[0], qkv[1], qkv[2]): its backward is one stack into the fused qkv gradient,
        # not three zero-filled full-size buffers summed; q, k, v stay strided views of one matmul.
        if source is None:
            q, k, v = (y.transpose(1, 2) for y in self.qkv(x).view(b, n, 3, self.heads, c // self.heads).unbind(2))
        else:  # queries from x, keys and values from source, through the same projection
            w, bias = self.qkv.weight, self.qkv.bias
            q = nn.functional.linear(x, w[:c], bias[:c]).view(b, n, self.heads, c // self.heads).transpose(1, 2)
            kv = nn.functional.linear(source, w[c:], bias[c:]).view(b, n, 2, self.heads, c // self.heads)
            k, v = (y.transpose(1, 2) for y in kv.unbind(2))
        extra = None
        if self.log_lambda is None:
            out = attention(q, k, v)  # (B, H, N, C/H)
        else:
            if geo is None:
                raise ValueError("distance-biased attention needs the reference points (geo)")
            out = self._biased(q, k, v, geo)
            if self.offset_proj is not None:
                out, offsets = out
                extra = self.offset_proj((offsets * self.OFFSET_SCALE).to(x.dtype).transpose(1, 2).reshape(b, n, -1))
            out = out.to(v.dtype)
        y = self.proj(out.transpose(1, 2).reshape(b, n, c))
        return y if extra is None else y + extra

    def _biased(self, q, k, v, geo) -> torch.Tensor:
        b, h, n, d = q.shape
        big = d + 4
        dt = torch.float64 if q.dtype == torch.float64 else torch.float32
        p, r = geo if isinstance(geo, tuple) else (geo, geo)
        p, r = p.to(dt)[:, None], r.to(dt)[:, None]  # (B, 1, N, 3)
        lam = self.log_lambda.to(dt).exp().view(1, h, 1, 1)
        ones = torch.ones_like(p[..., :1])
        q_ext = (math.sqrt(big) * torch.cat([p, ones], dim=-1)).expand(b, h, n, 4)
        k_ext = torch.cat([2.0 * lam * r, -lam * (r * r).sum(-1, keepdim=True)], dim=-1)  # (B, H, N, 4)
        qf = torch.cat([q.to(dt) * math.sqrt(big / d), q_ext], dim=-1)
        kf = torch.cat([k.to(dt), k_ext], dim=-1)
        if self.offset_proj is None:
            vf = torch.cat([v.to(dt), v.new_zeros(b, h, n, 4, dtype=dt)], dim=-1)
        else:  # + (sum_j w_ij r_j, 0): the weighted mean position each head looked at
            vf = torch.cat([v.to(dt), r.expand(b, h, n, 3), v.new_zeros(b, h, n, 1, dtype=dt)], dim=-1)
        with torch.autocast(q.device.type, enabled=False):
            out = attention(qf, kf, vf)
        if self.offset_proj is None:
            return out[..., :d]
        return out[..., :d], out[..., d:d + 3] - p  # (B, H, N, d), (B, H, N, 3)


class DiTBlock(nn.Module):
    def __init__(self, width: int, heads: int, mlp_ratio: float, distance_max: float | None = None,
                 offsets: bool = False):
        super().__init__()
        self.norm1 = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.attn = Attention(width, heads, distance_max, offsets)
        self.norm2 = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        hidden = int(width * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(width, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, width))
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(width, 6 * width))

    def forward(self, x: torch.Tensor, c: torch.Tensor, geo=None, source: torch.Tensor | None = None
                ) -> torch.Tensor:
        # x: (B, N, C) tokens, c: (B, C) timestep conditioning, geo: None, (B, N, 3) reference points,
        # or a pair (query positions, reference points) (see Attention); source: None, or (B, N, C)
        # features to attend to instead of the tokens (F_ref, for attention_bias=surface)
        shift1, scale1, gate1, shift2, scale2, gate2 = self.adaLN_modulation(c).chunk(6, dim=-1)
        src = None if source is None else self.norm1(source)
        x = x + gate1[:, None] * self.attn(modulate(self.norm1(x), shift1, scale1), geo, src)
        x = x + gate2[:, None] * self.mlp(modulate(self.norm2(x), shift2, scale2))
        return x


class EncoderBlock(nn.Module):
    """A pre-norm transformer block over reference-point features with distance-biased attention
    (no timestep): model.encoder_depth of these refine F_ref."""

    def __init__(self, width: int, heads: int, mlp_ratio: float, distance_max: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(width, eps=1e-6)
        self.attn = Attention(width, heads, distance_max)
        self.norm2 = nn.LayerNorm(width, eps=1e-6)
        hidden = int(width * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(width, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, width))

    def forward(self, x: torch.Tensor, geo: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x), geo)
        return x + self.mlp(self.norm2(x))


def encoder_blocks(cfg) -> nn.ModuleList:
    """model.encoder_depth EncoderBlocks (empty for the paper's F_ref = PVCNN(P_ref))."""
    return nn.ModuleList(EncoderBlock(cfg.width, cfg.heads, cfg.mlp_ratio, cfg.distance_max)
                         for _ in range(cfg.encoder_depth))


def encode_reference(model: nn.Module, ref: torch.Tensor, normals: torch.Tensor | None) -> torch.Tensor:
    """F_ref of a Denoiser or Regressor: its PVCNN, then its encoder blocks; (B, N, 3) -> (B, N, C)."""
    if model.cfg.use_normals and normals is None:
        raise ValueError("this model was configured with use_normals=True: pass the reference normals")
    f = model.reference_encoder(ref, normals)
    for block in model.encoder_blocks:
        f = block(f, ref)
    return f


class FinalLayer(nn.Module):
    def __init__(self, width: int, out_dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.linear = nn.Linear(width, out_dim)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(width, 2 * width))

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        shift, scale = self.adaLN_modulation(c).chunk(2, dim=-1)
        return self.linear(modulate(self.norm(x), shift, scale))
