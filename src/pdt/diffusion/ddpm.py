"""The DDPM forward process, its posterior and the training loss (epsilon prediction, MSE).

`Diffusion` holds the schedule's derived curves; it is handed a network, it does not own one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Diffusion:
    betas: np.ndarray  # (T,) float64

    def __post_init__(self) -> None:
        b = np.asarray(self.betas, dtype=np.float64)
        if b.ndim != 1 or not np.all((b > 0) & (b < 1)):
            raise ValueError("betas must be a 1-D array in (0, 1)")
        self.betas = b
        self.alphas = 1.0 - b
        self.alpha_bar = np.cumprod(self.alphas)
        self.alpha_bar_prev = np.concatenate([[1.0], self.alpha_bar[:-1]])
        # Posterior q(x_{t-1} | x_t, x_0) = N(c0 * x0 + ct * x_t, var)
        self.posterior_var = b * (1.0 - self.alpha_bar_prev) / (1.0 - self.alpha_bar)
        self.posterior_c0 = b * np.sqrt(self.alpha_bar_prev) / (1.0 - self.alpha_bar)
        self.posterior_ct = (1.0 - self.alpha_bar_prev) * np.sqrt(self.alphas) / (1.0 - self.alpha_bar)

    @property
    def T(self) -> int:
        return len(self.betas)

    def _at(self, curve: np.ndarray, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        """curve[t] for (B,) indices, shaped (B, 1, ..., 1) to broadcast against `like`."""
        v = torch.as_tensor(curve, dtype=torch.float64, device=t.device)[t].to(like.dtype)
        return v.view(-1, *([1] * (like.dim() - 1)))

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(alpha_bar_t) x0 + sqrt(1 - alpha_bar_t) eps (paper Eq. 1)."""
        return self._at(np.sqrt(self.alpha_bar), t, x0) * x0 + self._at(np.sqrt(1 - self.alpha_bar), t, x0) * noise

    def predict_x0(self, x_t: torch.Tensor, t: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
        return (x_t - self._at(np.sqrt(1 - self.alpha_bar), t, x_t) * eps) / self._at(np.sqrt(self.alpha_bar), t, x_t)

    def posterior(self, x0: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean = self._at(self.posterior_c0, t, x_t) * x0 + self._at(self.posterior_ct, t, x_t) * x_t
        return mean, self._at(self.posterior_var, t, x_t)

    def snr(self, t: torch.Tensor) -> torch.Tensor:
        """Signal-to-noise ratio alpha_bar_t / (1 - alpha_bar_t) at (B,) step indices, float64."""
        ab = torch.as_tensor(self.alpha_bar, dtype=torch.float64, device=t.device)[t]
        return ab / (1.0 - ab)

    def loss(self, eps_fn, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor,
             weighting: str = "uniform", snr_gamma: float = 5.0, sigma_data: float = 0.15,
             perturbation: torch.Tensor | None = None) -> torch.Tensor:
        """MSE between the true noise and eps_fn(x_t, t).

        perturbation: input perturbation (Ning et al. 2023): x_t is built from noise + perturbation
        while the target stays `noise`, so that the network learns not to take x_t at its word. At
        sampling time x_t comes from the network's own earlier steps, not from the true x0, and a
        network that reads its answer off x_t commits to its own early errors (exposure bias).

        weighting "uniform": the plain mean over every example (the paper, and DDPM's L_simple).
        "min-snr": example b weighted by min(SNR_t, gamma) / SNR_t (Hang et al. 2023, for epsilon
        prediction): the steps where x_t is almost clean (SNR >> gamma), whose noise can only be
        read off to the precision of x0 itself, stop dominating the gradient, and the high-noise
        steps, where the structure is decided, get their full share.
        "precond": weight (sigma_t^2 + sigma_data^2) / sigma_data^2 with sigma_t^2 = 1 / SNR_t: for
        the denoiser's "ref-precond" output, whose head error is sigma_data / sqrt(sigma_t^2 +
        sigma_data^2) times smaller in eps, this is the plain MSE of the head's target (EDM's weighting).
        """
        x_t = self.q_sample(x0, t, noise if perturbation is None else noise + perturbation)
        err = (eps_fn(x_t, t).float() - noise) ** 2
        if weighting == "uniform":
            return torch.mean(err)
        snr = self.snr(t)
        if weighting == "min-snr":
            w = (torch.clamp(snr, max=snr_gamma) / snr).to(err.dtype)
        elif weighting == "precond":
            w = ((1.0 / snr + sigma_data**2) / sigma_data**2).to(err.dtype)
        else:
            raise ValueError(f"unknown loss weighting {weighting!r}; use uniform, min-snr or precond")
        return torch.mean(err.flatten(1).mean(dim=1) * w)
