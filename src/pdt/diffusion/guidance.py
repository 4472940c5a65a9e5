"""Sampling gradient adjustment (SGA, paper Algorithm 1) as guidance hooks for `samplers.sample`.

Both hooks work on the diffusion frame (unit-box coordinates times `scale`) and query the input
surface in the unit-box frame. The closest point c is treated as a constant, so the energy
E = ||x0_hat - c||^2 has dE/dx0_hat = 2 (x0_hat - c).

- `SurfaceGuidance` pulls x0_hat toward the surface (mesh keypoints, feature lines).
- `InwardGuidance` pushes along the reverse normal of the closest surface point (toward the medial
  axis) and pulls points that are outside back in; `finalize` moves any point still outside to just
  inside the surface, so joints never end outside the mesh.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pdt.geometry.proximity import SurfaceQuery


@dataclass
class _Base:
    surface: SurfaceQuery
    scale: float  # diffusion frame = unit-box frame * scale
    rho: float = 0.05
    t_max: int = 300  # active for step indices t < t_max (0-based)
    exact: bool = False

    def active(self, t: int) -> bool:
        return t < self.t_max

    def _unit(self, x: torch.Tensor) -> np.ndarray:
        return (x.detach().reshape(-1, 3).double() / self.scale).cpu().numpy()

    def _back(self, a: np.ndarray, like: torch.Tensor) -> torch.Tensor:
        return torch.as_tensor(a * self.scale, dtype=like.dtype, device=like.device).view(like.shape)

    def finalize(self, x0: torch.Tensor) -> torch.Tensor:
        return x0


@dataclass
class SurfaceGuidance(_Base):
    def grad_x0(self, x0_hat: torch.Tensor) -> torch.Tensor:
        c, _, _ = self.surface.closest(self._unit(x0_hat))
        return 2.0 * (x0_hat - self._back(c, x0_hat))


@dataclass
class InwardGuidance(_Base):
    push: float = 0.01  # inward step length (unit-box frame) per unit of rho, for points inside
    margin: float = 0.005  # depth below the surface that outside points are pulled to
    # only inside points shallower than this are pushed (None: every inside point). Pushing deep
    # points too drags every joint toward the medial axis by ~t_max * rho * push and merges
    # neighbouring joints (measured on procedural characters: recall 0.30 vs 0.70 on a bird).
    band: float | None = 0.02

    def grad_x0(self, x0_hat: torch.Tensor) -> torch.Tensor:
        p = self._unit(x0_hat)
        c, n = self.surface.closest_with_normals(p)
        inside = self.surface.inside(p)[:, None]
        if self.band is not None:
            shallow = (np.linalg.norm(p - c, axis=1) < self.band)[:, None]
            n = np.where(shallow, n, 0.0)
        # inside (and shallow): move along -n (the gradient of E = push * <n, x> is push * n);
        # outside: pull to the point `margin` below the surface.
        g_unit = np.where(inside, self.push * n, 2.0 * (p - (c - self.margin * n)))
        return self._back(g_unit, x0_hat)  # diffusion frame: 2 (x - target) there is s * (unit-frame value)

    def finalize(self, x0: torch.Tensor) -> torch.Tensor:
        p = self._unit(x0)
        inside = self.surface.inside(p)
        if inside.all():
            return x0
        c, n = self.surface.closest_with_normals(p[~inside])
        p[~inside] = c - self.margin * n
        return self._back(p, x0)
