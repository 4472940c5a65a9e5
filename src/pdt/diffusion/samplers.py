"""Samplers with one signature: `sample(eps_fn, x_T, diffusion, ...)`.

- `ddpm`: ancestral sampling (the paper's; all T steps, or a respaced subset of them);
- `ddim`: deterministic DDIM (eta = 0) on the same respaced subset;
- `dpmpp2m`: DPM-Solver++(2M) (Lu et al. 2022), the multistep second-order solver of the
  probability-flow ODE in its data-prediction form, on the same subset and the same alpha_bar curve.
  With h = lambda_s - lambda_t (lambda = log(sqrt(alpha_bar) / sqrt(1 - alpha_bar))) a step is
  x_s = (sigma_s / sigma_t) x_t - alpha_s (exp(-h) - 1) D, where D is the x0 estimate on the first
  step and (1 + 1/(2r)) x0_k - 1/(2r) x0_{k-1} (r = h_{k-1} / h_k) after it; the last step (to
  alpha_bar = 1) returns the x0 estimate, as DDIM's does.
A respaced run keeps the original alpha_bar curve at the chosen steps, which matters under the
exponential schedule, where almost all the noise is added near t = T.

Guidance (SGA) is a hook, not a fork: after each ordinary step x_{t-1} = x'_{t-1} - rho * grad, where
grad is the gradient of the guidance energy at x0_hat with respect to x_t (exactly, through the
network, or Jacobian-free: d x0_hat / d x_t ~ 1 / sqrt(alpha_bar_t)).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np
import torch

from pdt.diffusion.ddpm import Diffusion

SAMPLERS = ("ddpm", "ddim", "dpmpp2m")
EpsFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


class Guidance(Protocol):
    rho: float
    exact: bool

    def active(self, t: int) -> bool: ...
    def grad_x0(self, x0_hat: torch.Tensor) -> torch.Tensor: ...  # dE/dx0_hat, no autograd
    def finalize(self, x0: torch.Tensor) -> torch.Tensor: ...


@dataclass
class SampleResult:
    x0: torch.Tensor  # (B, N, 3) final points, diffusion frame
    trajectory_t: list[int] = field(default_factory=list)  # paper's t (index + 1) of each record
    trajectory_x: list[torch.Tensor] = field(default_factory=list)  # x_t at each record
    trajectory_x0: list[torch.Tensor] = field(default_factory=list)  # x0 estimate at each record


def respaced_steps(T: int, steps: int | None) -> np.ndarray:
    """Ascending step indices used by a run with `steps` steps (None or >= T: all of them)."""
    if steps is None or steps <= 0 or steps >= T:
        return np.arange(T)
    return np.unique(np.linspace(0, T - 1, steps).round().astype(np.int64))


def sample(eps_fn: EpsFn, x_T: torch.Tensor, diffusion: Diffusion, *, steps: int | None = None,
           method: str = "ddpm", guidance: Guidance | None = None, generator: torch.Generator | None = None,
           callback: Callable[[int, int, torch.Tensor, torch.Tensor], None] | None = None,
           record_every: int = 0) -> SampleResult:
    """Run the reverse process from x_T (B, N, 3).

    eps_fn(x_t, t) -> eps with t a (B,) long tensor of step indices. callback(k, t, x_t, x0_hat) is
    called once per step (k counts steps done). record_every > 0 stores x_t and x0_hat every that
    many steps and at the end.
    """
    if method not in SAMPLERS:
        raise ValueError(f"unknown sampler {method!r}; use {', '.join(SAMPLERS)}")
    ts = respaced_steps(diffusion.T, steps)
    rd = diffusion.respaced(ts)  # its step i is the original step ts[i]
    ab, ab_prev = rd.alpha_bar, rd.alpha_bar_prev
    x = x_T
    result = SampleResult(x0=x_T)
    b = x.shape[0]
    x0_last, h_last = None, None  # dpmpp2m's history: the previous x0 estimate and step in lambda
    for k, i in enumerate(range(len(ts) - 1, -1, -1)):
        t = int(ts[i])
        tt = torch.full((b,), t, dtype=torch.long, device=x.device)
        ti = torch.full((b,), i, dtype=torch.long, device=x.device)
        a_t, a_prev = float(ab[i]), float(ab_prev[i])
        guided = guidance is not None and guidance.rho > 0 and guidance.active(t)
        if guided and guidance.exact:
            x_in = x.detach().requires_grad_(True)
            with torch.enable_grad():
                eps = eps_fn(x_in, tt).to(x.dtype)
                x0_hat = rd.predict_x0(x_in, ti, eps)
                grad = torch.autograd.grad(x0_hat, x_in, grad_outputs=guidance.grad_x0(x0_hat.detach()))[0]
            eps, x0_hat = eps.detach(), x0_hat.detach()
        else:
            with torch.no_grad():
                eps = eps_fn(x, tt).to(x.dtype)
            x0_hat = rd.predict_x0(x, ti, eps)
            grad = guidance.grad_x0(x0_hat) / a_t**0.5 if guided else None
        if method == "ddpm":
            mean, std = rd.posterior_eps(x, ti, eps)  # the posterior at x0_hat, fixed ("small") variance
            if i > 0:
                noise = torch.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
                x_next = mean + std * noise
            else:
                x_next = mean
        elif method == "ddim":
            x_next = a_prev**0.5 * x0_hat + (1 - a_prev) ** 0.5 * eps
        elif i == 0:  # dpmpp2m, last step: sigma_s = 0
            x_next = x0_hat
        else:  # dpmpp2m
            lam_t = 0.5 * np.log(a_t / (1 - a_t))
            h = 0.5 * np.log(a_prev / (1 - a_prev)) - lam_t
            d = x0_hat
            if x0_last is not None:
                r = h_last / h
                d = (1 + 0.5 / r) * x0_hat - (0.5 / r) * x0_last
            x_next = ((1 - a_prev) / (1 - a_t)) ** 0.5 * x - a_prev**0.5 * np.expm1(-h) * d
            x0_last, h_last = x0_hat, h
        if grad is not None:
            x_next = x_next - guidance.rho * grad
        if record_every > 0 and (k % record_every == 0):
            result.trajectory_t.append(t + 1)
            result.trajectory_x.append(x.detach().clone())
            result.trajectory_x0.append(x0_hat.detach().clone())
        if callback is not None:
            callback(k, t, x, x0_hat)
        x = x_next.detach()
    if guidance is not None and guidance.rho > 0:
        x = guidance.finalize(x)
    if record_every > 0:
        result.trajectory_t.append(0)
        result.trajectory_x.append(x.clone())
        result.trajectory_x0.append(x.clone())
    result.x0 = x
    return result
