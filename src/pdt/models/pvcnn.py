"""PVCNN (Liu et al. 2019) in plain PyTorch: per-point features of the reference points.

Each PVConv block has a voxel branch (average point features into an r^3 grid, 3D convolutions,
trilinear devoxelisation back to the points) and a point branch (a per-point MLP); their sum is the
block's output. Voxelisation works in the fixed unit-box frame: coordinates in [-0.5, 0.5] map to
voxel centres 0..r-1 (points outside are clamped), so absolute position is kept.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def voxel_coords(points: torch.Tensor, resolution: int) -> torch.Tensor:
    """(B, N, 3) unit-box points -> (B, N, 3) continuous voxel coordinates in [0, r-1]."""
    return ((points + 0.5).clamp(0.0, 1.0)) * (resolution - 1)


def voxelize(features: torch.Tensor, points: torch.Tensor, resolution: int) -> torch.Tensor:
    """Average point features into the grid cell nearest to each point.

    features: (B, C, N), points: (B, N, 3) in the unit box -> grid (B, C, r, r, r) indexed [x, y, z].
    """
    b, c, n = features.shape
    r = resolution
    idx3 = voxel_coords(points, r).round().long()  # (B, N, 3)
    flat = (idx3[..., 0] * r + idx3[..., 1]) * r + idx3[..., 2]  # (B, N)
    sums = features.new_zeros(b, c, r * r * r)
    sums.scatter_add_(2, flat.unsqueeze(1).expand(b, c, n), features)
    counts = features.new_zeros(b, 1, r * r * r)
    counts.scatter_add_(2, flat.unsqueeze(1), features.new_ones(b, 1, n))
    return (sums / counts.clamp(min=1.0)).view(b, c, r, r, r)


def devoxelize(grid: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Trilinear interpolation of grid (B, C, r, r, r) [x, y, z] at points (B, N, 3) -> (B, C, N)."""
    r = grid.shape[-1]
    norm = voxel_coords(points, r) / (r - 1) * 2.0 - 1.0  # align_corners=True: -1/1 = first/last centre
    # grid_sample reads the last axis of `grid` as (W, H, D) = our (z, y, x).
    sample_at = norm.flip(-1)[:, :, None, None, :]  # (B, N, 1, 1, 3)
    out = F.grid_sample(grid, sample_at, mode="bilinear", padding_mode="border", align_corners=True)
    return out[:, :, :, 0, 0]


class PVConv(nn.Module):
    def __init__(self, in_channels: int, out_channels: int, resolution: int):
        super().__init__()
        self.resolution = resolution
        groups = _groups(out_channels)
        self.voxel_branch = nn.Sequential(
            nn.Conv3d(in_channels, out_channels, 3, padding=1),
            nn.GroupNorm(groups, out_channels),
            nn.SiLU(),
            nn.Conv3d(out_channels, out_channels, 3, padding=1),
            nn.GroupNorm(groups, out_channels),
            nn.SiLU(),
        )
        self.point_branch = nn.Sequential(
            nn.Conv1d(in_channels, out_channels, 1),
            nn.GroupNorm(groups, out_channels),
            nn.SiLU(),
        )

    def forward(self, features: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        # features: (B, C_in, N), points: (B, N, 3) -> (B, C_out, N)
        grid = self.voxel_branch(voxelize(features, points, self.resolution))
        return devoxelize(grid, points) + self.point_branch(features)


class PVCNN(nn.Module):
    """Reference points (B, N, 3) [+ normals] -> per-point features F_ref (B, N, out_channels)."""

    def __init__(self, channels: tuple[int, ...], resolutions: tuple[int, ...], out_channels: int,
                 use_normals: bool = True):
        super().__init__()
        self.use_normals = use_normals
        in_ch = 6 if use_normals else 3
        blocks, c = [], in_ch
        for ch, r in zip(channels, resolutions):
            blocks.append(PVConv(c, ch, r))
            c = ch
        self.blocks = nn.ModuleList(blocks)
        # Skip connections of every block's output (multi-scale), then a projection to the token width.
        self.head = nn.Sequential(nn.Conv1d(in_ch + sum(channels), out_channels, 1), nn.SiLU(),
                                  nn.Conv1d(out_channels, out_channels, 1))

    def forward(self, ref: torch.Tensor, normals: torch.Tensor | None = None) -> torch.Tensor:
        x = torch.cat([ref, normals], dim=-1) if self.use_normals else ref  # (B, N, 3|6)
        x = x.transpose(1, 2)  # (B, C, N)
        outs = [x]
        for block in self.blocks:
            x = block(x, ref)
            outs.append(x)
        # Row-major (B, N, C_out): a transposed view here would make every elementwise op of the DiT's
        # residual stream (the tokens, then x + gate * f(x) in each block) inherit the (B, C, N) layout,
        # and each residual add and layer norm would then run as a strided copy, 10x slower.
        return self.head(torch.cat(outs, dim=1)).transpose(1, 2).contiguous()


def _groups(channels: int) -> int:
    for g in (8, 4, 2, 1):
        if channels % g == 0:
            return g
    return 1
