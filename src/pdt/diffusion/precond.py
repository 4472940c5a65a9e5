"""The network's head output -> eps, outside the network (in the manner of k-diffusion's wrappers).

The network (models/denoiser.py) knows nothing of the noise schedule: it maps (x_t, t, P_ref) to a
(B, N, 3) head output. What that output means is model.output, and `eps_model` turns it into the
eps that the loss, the samplers and SGA work with:

- "eps" (the paper): the head is eps; the network is used as it is.
- "ref-precond": EDM's preconditioning (Karras et al. 2022) with the prior x0 ~ N(r, sigma_d^2)
  around the token's own reference point r = scale * ref. With y = x_t / sqrt(abar_t) =
  x0 + sigma_t eps, sigma_t^2 = (1 - abar_t) / abar_t,
      x0 = r + c_skip (y - r) + c_out head,  c_skip = sigma_d^2 / (sigma_t^2 + sigma_d^2),
      c_out = sigma_t sigma_d / sqrt(sigma_t^2 + sigma_d^2),
  returned as Diffusion.predict_eps(x_t, t, x0). At high noise x0 starts at r, at low noise at y,
  and the head's target has unit scale at every t (train it with train.loss_weighting=precond).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn

from pdt.diffusion.ddpm import Diffusion

if TYPE_CHECKING:
    from pdt.config import Config


class RefPrecond(nn.Module):
    """eps(x_t, t, f_ref=, ref=, normals=) from a network whose head is ref-precond's target.

    `ref` (unit box, (B, N, 3)) is needed in every call, also when f_ref is given."""

    def __init__(self, net: nn.Module, diffusion: Diffusion, scale: float, sigma_data: float):
        super().__init__()
        self.net, self.diffusion = net, diffusion
        self.scale, self.sigma_data = float(scale), float(sigma_data)

    def encode(self, ref: torch.Tensor, normals: torch.Tensor | None = None) -> torch.Tensor:
        return self.net.encode(ref, normals)

    def skip_estimate(self, x_t: torch.Tensor, t: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """r + c_skip (y - r) in the unit box: the posterior mean of x0 under the prior N(scale ref,
        sigma_data^2) with no network; ~ref at high noise, ~x_t / sqrt(alpha_bar) at low noise."""
        dt = torch.float64 if x_t.dtype == torch.float64 else torch.float32
        r, x = ref.to(dt) * self.scale, x_t.to(dt)
        sa, s1 = self.diffusion.signal_noise(t, x)
        sigma, sd = s1 / sa, self.sigma_data
        return (r + (sd**2 / (sigma**2 + sd**2)) * (x / sa - r)) / self.scale

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, f_ref: torch.Tensor | None = None,
                ref: torch.Tensor | None = None, normals: torch.Tensor | None = None) -> torch.Tensor:
        if ref is None:
            raise ValueError("model.output=ref-precond: pass the reference points (ref=...)")
        head = self.net(x_t, t, f_ref=f_ref, ref=ref, normals=normals)
        x_t = x_t.to(head.dtype)
        sa, s1 = self.diffusion.signal_noise(t, head)
        sigma, sd = s1 / sa, self.sigma_data
        c_out = sigma * sd / (sigma**2 + sd**2).sqrt()
        x0 = (self.skip_estimate(x_t, t, ref) * self.scale).to(head.dtype) + c_out * head
        return self.diffusion.predict_eps(x_t, t, x0)


def eps_model(net: nn.Module, diffusion: Diffusion, cfg: "Config") -> nn.Module:
    """eps(x_t, t, f_ref=, ref=, normals=) of the diffusion network `net` built from cfg (cfg.model.output)."""
    output = cfg.model.output
    if output == "eps":
        return net
    if output == "ref-precond":
        return RefPrecond(net, diffusion, cfg.diffusion.scale, cfg.model.sigma_data)
    raise ValueError(f"unknown model.output {output!r}; use eps or ref-precond")
