"""The paper's feed-forward baseline (6.4, "diffusion vs. regression"): the same PVCNN encoder of
the reference points, followed by a per-point MLP that regresses F(p) directly (no noise, no
timestep, one forward pass). It is trained on the same data with the same MSE, in the same
diffusion frame, and its outputs are clustered the same way, so the comparison isolates what the
diffusion adds.
"""
from __future__ import annotations

import torch
from torch import nn

from pdt.config import ModelConfig
from pdt.models.denoiser import encode_reference
from pdt.models.pvcnn import PVCNN


class Regressor(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.reference_encoder = PVCNN(cfg.pvcnn_channels, cfg.pvcnn_resolutions, cfg.width, cfg.use_normals)
        hidden = int(cfg.width * cfg.mlp_ratio)
        layers: list[nn.Module] = []
        for _ in range(max(1, cfg.depth)):
            layers += [nn.LayerNorm(cfg.width), nn.Linear(cfg.width, hidden), nn.GELU(approximate="tanh"),
                       nn.Linear(hidden, cfg.width)]
        self.blocks = nn.ModuleList(nn.Sequential(*layers[i:i + 4]) for i in range(0, len(layers), 4))
        self.head = nn.Linear(cfg.width, 3)

    def encode(self, ref: torch.Tensor, normals: torch.Tensor | None = None) -> torch.Tensor:
        return encode_reference(self.reference_encoder, self.cfg, ref, normals)

    def forward(self, ref: torch.Tensor, normals: torch.Tensor | None = None) -> torch.Tensor:
        """ref (B, N, 3) unit-box reference points [+ normals] -> (B, N, 3) predicted F(ref) in the
        diffusion frame (the frame the Trainer scales targets into)."""
        h = self.encode(ref, normals)
        for block in self.blocks:
            h = h + block(h)  # residual per-point MLP blocks
        return self.head(h)
