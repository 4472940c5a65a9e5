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
        self._curves(1.0 - b, np.cumprod(1.0 - b))

    def _curves(self, alphas: np.ndarray, alpha_bar: np.ndarray) -> None:
        self.alphas = alphas
        self.alpha_bar = alpha_bar
        self.alpha_bar_prev = np.concatenate([[1.0], self.alpha_bar[:-1]])
        b = self.betas
        # Posterior q(x_{t-1} | x_t, x_0) = N(c0 * x0 + ct * x_t, var)
        self.posterior_var = b * (1.0 - self.alpha_bar_prev) / (1.0 - self.alpha_bar)
        self.posterior_c0 = b * np.sqrt(self.alpha_bar_prev) / (1.0 - self.alpha_bar)
        self.posterior_ct = (1.0 - self.alpha_bar_prev) * np.sqrt(self.alphas) / (1.0 - self.alpha_bar)

    def respaced(self, steps: np.ndarray) -> "Diffusion":
        """The process on the ascending subset `steps` of these step indices, with the same alpha_bar
        there: step k of it has alpha_k = alpha_bar[steps[k]] / alpha_bar[steps[k-1]]. A respaced
        sampler runs on it (index k) and hands the network the original index steps[k]."""
        ab = self.alpha_bar[np.asarray(steps)]
        alphas = ab / np.concatenate([[1.0], ab[:-1]])
        d = Diffusion(1.0 - alphas)
        d._curves(alphas, ab)  # alpha_bar exactly, not the cumprod of the new betas
        return d

    @property
    def T(self) -> int:
        return len(self.betas)

    def _at(self, curve: np.ndarray, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        """curve[t] for (B,) indices, shaped (B, 1, ..., 1) to broadcast against `like`."""
        v = torch.as_tensor(curve, dtype=torch.float64, device=t.device)[t].to(like.dtype)
        return v.view(-1, *([1] * (like.dim() - 1)))

    def signal_noise(self, t: torch.Tensor, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(sqrt(alpha_bar_t), sqrt(1 - alpha_bar_t)) at (B,) indices, shaped to broadcast against `like`."""
        return self._at(np.sqrt(self.alpha_bar), t, like), self._at(np.sqrt(1 - self.alpha_bar), t, like)

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(alpha_bar_t) x0 + sqrt(1 - alpha_bar_t) eps (paper Eq. 1)."""
        sa, s1 = self.signal_noise(t, x0)
        return sa * x0 + s1 * noise

    def predict_x0(self, x_t: torch.Tensor, t: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
        """The x0 estimate (x_t - sqrt(1 - alpha_bar_t) eps) / sqrt(alpha_bar_t), Eq. 1 solved for x0."""
        sa, s1 = self.signal_noise(t, x_t)
        return (x_t - s1 * eps) / sa

    def predict_eps(self, x_t: torch.Tensor, t: torch.Tensor, x0: torch.Tensor) -> torch.Tensor:
        """The eps that x0 implies, (x_t - sqrt(alpha_bar_t) x0) / sqrt(1 - alpha_bar_t) (predict_x0 inverted)."""
        sa, s1 = self.signal_noise(t, x_t)
        return (x_t - sa * x0) / s1

    def posterior(self, x0: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and variance of q(x_{t-1} | x_t, x0)."""
        mean = self._at(self.posterior_c0, t, x_t) * x0 + self._at(self.posterior_ct, t, x_t) * x_t
        return mean, self._at(self.posterior_var, t, x_t)

    def posterior_eps(self, x_t: torch.Tensor, t: torch.Tensor, eps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """`posterior` at x0 = predict_x0(x_t, t, eps), written in eps, (x_t - beta_t / sqrt(1 - alpha_bar_t)
        eps) / sqrt(alpha_t), so that nothing is divided by a small sqrt(alpha_bar_t); and its standard
        deviation (not the variance). The DDPM sampler's step: mean + std * z."""
        c = self._at(self.betas / np.sqrt(1 - self.alpha_bar), t, x_t)
        mean = (x_t - c * eps) / self._at(np.sqrt(self.alphas), t, x_t)
        return mean, self._at(np.sqrt(self.posterior_var), t, x_t)

    def snr(self, t: torch.Tensor) -> torch.Tensor:
        """Signal-to-noise ratio alpha_bar_t / (1 - alpha_bar_t) at (B,) step indices, float64."""
        ab = torch.as_tensor(self.alpha_bar, dtype=torch.float64, device=t.device)[t]
        return ab / (1.0 - ab)

    def loss(self, eps_fn, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor,
             weighting: str = "uniform", snr_gamma: float = 5.0, sigma_data: float = 0.15) -> torch.Tensor:
        """MSE between the true noise and eps_fn(x_t, t).

        weighting "uniform": the plain mean over every example (the paper, and DDPM's L_simple).
        "min-snr": example b weighted by min(SNR_t, gamma) / SNR_t (Hang et al. 2023, for epsilon
        prediction): the steps where x_t is almost clean (SNR >> gamma), whose noise can only be
        read off to the precision of x0 itself, stop dominating the gradient, and the high-noise
        steps, where the structure is decided, get their full share.
        "precond": weight (sigma_t^2 + sigma_data^2) / sigma_data^2 with sigma_t^2 = 1 / SNR_t: for
        model.output=ref-precond (diffusion/precond.py), whose head error is sigma_data / sqrt(sigma_t^2 +
        sigma_data^2) times smaller in eps, this is the plain MSE of the head's target (EDM's weighting).
        """
        x_t = self.q_sample(x0, t, noise)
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
