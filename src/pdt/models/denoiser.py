"""The PDT denoiser eps_theta(x_t, t, P_ref) (paper Fig. 2).

tokens F_in = F_ref + F_pos, where F_ref = PVCNN(P_ref) are per-point features of the reference
points and F_pos = E_pos(x_t) is a learnable positional embedding of the noisy points. Token i is
the noisy point paired with reference point i. F_ref does not depend on t or x_t: `encode` it once
per shape and pass it to `forward` at every sampling step.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from pdt.config import ModelConfig
from pdt.models.dit import DiTBlock, FinalLayer, TimestepEmbedder, encode_reference, encoder_blocks
from pdt.models.pvcnn import PVCNN


class FourierEmbedding(nn.Module):
    """E_pos: (B, N, 3) -> (B, N, C): sin/cos of 2^k * pi * x for k < L, concatenated with x, then an MLP."""

    def __init__(self, width: int, frequencies: int):
        super().__init__()
        self.register_buffer("freqs", (2.0 ** torch.arange(frequencies)) * math.pi, persistent=False)
        self.mlp = nn.Sequential(nn.Linear(3 + 6 * frequencies, width), nn.SiLU(), nn.Linear(width, width))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        args = (x[..., None] * self.freqs).flatten(-2)  # (B, N, 3L)
        return self.mlp(torch.cat([x, torch.sin(args), torch.cos(args)], dim=-1))


class Denoiser(nn.Module):
    """What the head predicts (cfg.output); forward always returns eps.

    "eps" (the paper): the head is eps. The other two build the network's x0 estimate around the
    token's own reference point r = scale * ref and return the equivalent eps,
    (x_t - sqrt(abar_t) x0) / sqrt(1 - abar_t); they need the schedule's alpha_bar (T,), the
    diffusion scale, and `ref` in every call.
    - "ref-offset": x0 = r + head.
    - "ref-precond": EDM's preconditioning (Karras et al. 2022) with the prior x0 ~ N(r, sigma_d^2):
      with y = x_t / sqrt(abar_t) = x0 + sigma_t eps, sigma_t^2 = (1 - abar_t) / abar_t,
      x0 = r + c_skip (y - r) + c_out head, c_skip = sigma_d^2 / (sigma_t^2 + sigma_d^2),
      c_out = sigma_t sigma_d / sqrt(sigma_t^2 + sigma_d^2). At high noise x0 starts at r, at low
      noise at y, and the head's target has unit scale at every t.
    """

    def __init__(self, cfg: ModelConfig, alpha_bar=None, scale: float | None = None):
        super().__init__()
        self.cfg = cfg
        if cfg.output != "eps" or cfg.attention_bias in ("cross", "surface"):
            if alpha_bar is None or scale is None:
                raise ValueError(f"model.output={cfg.output} with model.attention_bias={cfg.attention_bias} needs "
                                 "the schedule's alpha_bar and the diffusion scale")
            ab = torch.as_tensor(alpha_bar, dtype=torch.float64)
            self.register_buffer("sqrt_ab", ab.sqrt(), persistent=False)  # float64, cast at use
            self.register_buffer("sqrt_1m_ab", (1.0 - ab).sqrt(), persistent=False)
            self.scale = float(scale)
        self.reference_encoder = PVCNN(cfg.pvcnn_channels, cfg.pvcnn_resolutions, cfg.width, cfg.use_normals,
                                       cfg.local_normals)
        self.encoder_blocks = encoder_blocks(cfg)
        self.pos_embed = FourierEmbedding(cfg.width, cfg.pos_frequencies)
        self.t_embed = TimestepEmbedder(cfg.width)
        self.pos_gate = nn.Sequential(nn.SiLU(), nn.Linear(cfg.width, cfg.width)) if cfg.pos_gate else None
        dmax = cfg.distance_max if cfg.attention_bias != "none" else None
        self.blocks = nn.ModuleList([DiTBlock(cfg.width, cfg.heads, cfg.mlp_ratio, dmax, cfg.attention_offsets)
                                     for _ in range(cfg.depth)])
        self.final = FinalLayer(cfg.width, 3)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """DiT's initialisation: Xavier linears, N(0, 0.02) timestep MLP, zero adaLN and zero head."""
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        for m in self.t_embed.mlp:
            if isinstance(m, nn.Linear):
                nn.init.normal_(m.weight, std=0.02)
        for block in self.blocks:
            nn.init.zeros_(block.adaLN_modulation[-1].weight)
            nn.init.zeros_(block.adaLN_modulation[-1].bias)
        nn.init.zeros_(self.final.adaLN_modulation[-1].weight)
        nn.init.zeros_(self.final.adaLN_modulation[-1].bias)
        nn.init.zeros_(self.final.linear.weight)
        nn.init.zeros_(self.final.linear.bias)
        if self.pos_gate is not None:  # starts as the paper's F_ref + F_pos
            nn.init.zeros_(self.pos_gate[-1].weight)
            nn.init.zeros_(self.pos_gate[-1].bias)

    def encode(self, ref: torch.Tensor, normals: torch.Tensor | None = None) -> torch.Tensor:
        """F_ref: reference points (B, N, 3) in the unit box [+ normals (B, N, 3)] -> (B, N, C)."""
        return encode_reference(self, ref, normals)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, f_ref: torch.Tensor | None = None,
                ref: torch.Tensor | None = None, normals: torch.Tensor | None = None) -> torch.Tensor:
        """x_t: (B, N, 3) noisy points (diffusion frame), t: (B,) step indices -> eps (B, N, 3).

        Pass f_ref = encode(ref, normals) (B, N, C) when sampling; in training pass ref/normals.
        With cfg.output other than "eps" or a cfg.attention_bias, pass ref (unit box) as well, also
        when f_ref is given.
        """
        if f_ref is None:
            f_ref = self.encode(ref, normals)
        # F_in = F_ref + F_pos, (B, N, C). Row-major whatever layout f_ref comes in (free when it is):
        # every elementwise op of the residual stream follows this tensor's layout (see PVCNN.forward).
        c = self.t_embed(t)  # (B, C)
        pos = self.pos_embed(x_t)
        if self.pos_gate is not None:
            pos = pos * (1 + self.pos_gate(c)[:, None])
        tokens = (f_ref + pos).contiguous()
        geo = skip = None
        if self.cfg.attention_bias != "none":
            if ref is None:
                raise ValueError(f"model.attention_bias={self.cfg.attention_bias}: pass the reference points (ref=...)")
            if self.cfg.attention_bias != "distance":
                skip = self.skip_estimate(x_t, t, ref)
            geo = ref if skip is None else (skip, ref)
        source = f_ref if self.cfg.attention_bias == "surface" else None
        for block in self.blocks:
            tokens = block(tokens, c, geo, source)
        head = self.final(tokens, c)  # (B, N, 3)
        if self.cfg.output == "eps":
            return head
        if ref is None:
            raise ValueError(f"model.output={self.cfg.output}: pass the reference points (ref=...)")
        r, x_t = ref.to(head.dtype) * self.scale, x_t.to(head.dtype)
        sa = self.sqrt_ab[t].to(head.dtype).view(-1, 1, 1)
        s1 = self.sqrt_1m_ab[t].to(head.dtype).view(-1, 1, 1)
        if self.cfg.output == "ref-offset":
            x0 = r + head
        else:  # x0 = r + c_skip (y - r) + c_out head; the first two terms are skip_estimate's
            if skip is None:
                skip = self.skip_estimate(x_t, t, ref)
            sigma, sd = s1 / sa, self.cfg.sigma_data
            x0 = (skip * self.scale).to(head.dtype) + (sigma * sd / (sigma**2 + sd**2).sqrt()) * head
        return (x_t - sa * x0) / s1

    def skip_estimate(self, x_t: torch.Tensor, t: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """The estimate of x0 with no network, in the unit box: the posterior mean under the prior
        x0 ~ N(scale ref, sigma_data^2) (ref-precond's skip term). It is ~ref at high noise and
        ~x_t / sqrt(alpha_bar) at low noise. ref-precond's x0 starts from it, and attention_bias=cross
        and surface use it as the query position."""
        dt = torch.float64 if x_t.dtype == torch.float64 else torch.float32
        r, x = ref.to(dt) * self.scale, x_t.to(dt)
        sa, s1 = self.sqrt_ab[t].to(dt).view(-1, 1, 1), self.sqrt_1m_ab[t].to(dt).view(-1, 1, 1)
        sigma, sd = s1 / sa, self.cfg.sigma_data
        return (r + (sd**2 / (sigma**2 + sd**2)) * (x / sa - r)) / self.scale


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
