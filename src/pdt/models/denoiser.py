"""The PDT denoiser eps_theta(x_t, t, P_ref) (paper Fig. 2).

tokens F_in = F_ref + F_pos, where F_ref = PVCNN(P_ref) are per-point features of the reference
points and F_pos = E_pos(x_t) is a learnable positional embedding of the noisy points. Token i is
the noisy point paired with reference point i. F_ref does not depend on t or x_t: `encode` it once
per shape and pass it to `forward` at every sampling step.

The network does not know the noise schedule. Its head is eps under model.output=eps (the paper);
under model.output=ref-precond it is the preconditioned x0 target, and the wrapper in
diffusion/precond.py turns it into eps.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from pdt.config import ModelConfig
from pdt.models.dit import DiTBlock, FinalLayer, TimestepEmbedder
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
    """The network of Fig. 2: tokens F_ref + F_pos -> DiT blocks -> final adaLN layer -> (B, N, 3) head."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.reference_encoder = PVCNN(cfg.pvcnn_channels, cfg.pvcnn_resolutions, cfg.width, cfg.use_normals)
        self.pos_embed = FourierEmbedding(cfg.width, cfg.pos_frequencies)
        self.t_embed = TimestepEmbedder(cfg.width)
        self.blocks = nn.ModuleList([DiTBlock(cfg.width, cfg.heads, cfg.mlp_ratio) for _ in range(cfg.depth)])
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

    def encode(self, ref: torch.Tensor, normals: torch.Tensor | None = None) -> torch.Tensor:
        """F_ref: reference points (B, N, 3) in the unit box [+ normals (B, N, 3)] -> (B, N, C)."""
        return encode_reference(self.reference_encoder, self.cfg, ref, normals)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, f_ref: torch.Tensor | None = None,
                ref: torch.Tensor | None = None, normals: torch.Tensor | None = None) -> torch.Tensor:
        """x_t: (B, N, 3) noisy points (diffusion frame), t: (B,) step indices -> head (B, N, 3).

        Pass f_ref = encode(ref, normals) (B, N, C) when sampling; in training pass ref/normals.
        """
        if f_ref is None:
            f_ref = self.encode(ref, normals)
        # Under autocast the embeddings and the final layer stay float32 (a no-op without autocast):
        # they are a small share of the FLOPs, and in bfloat16 they cost the most precision.
        # joints-w192 (shipped 2026-12-24 to 12-25), trained in float32 and run under bfloat16
        # autocast, scores a 6.5 times higher loss at t = T - 1 and 2.1-3.2 times at t <= 10; with
        # these three in float32, 1.00 and 1.17-1.33 times (benchmarks/bf16_precision.py,
        # results/bf16_precision_joints-w192.txt).
        with torch.autocast(x_t.device.type, enabled=False):
            c = self.t_embed(t)  # (B, C)
            pos = self.pos_embed(x_t.float())
        # F_in = F_ref + F_pos, (B, N, C). Row-major whatever layout f_ref comes in (free when it is):
        # every elementwise op of the residual stream follows this tensor's layout (see PVCNN.forward).
        tokens = (f_ref + pos).contiguous()
        for block in self.blocks:
            tokens = block(tokens, c)
        with torch.autocast(x_t.device.type, enabled=False):
            return self.final(tokens.float(), c)


def encode_reference(encoder: PVCNN, cfg: ModelConfig, ref: torch.Tensor, normals: torch.Tensor | None) -> torch.Tensor:
    """F_ref = PVCNN(P_ref [, normals]) of a Denoiser or Regressor; (B, N, 3) -> (B, N, C)."""
    if cfg.use_normals and normals is None:
        raise ValueError("this model was configured with use_normals=True: pass the reference normals")
    return encoder(ref, normals)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
