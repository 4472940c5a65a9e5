"""Noise schedules: each a named pure function T -> betas (float64 numpy array of length T).

Index i = 0..T-1 stands for the paper's t = i + 1. The names are part of the checkpoint format:
a released name never changes meaning.
"""
from __future__ import annotations

import math

import numpy as np


def linear(T: int, beta_start: float = 1e-4, beta_end: float = 0.02) -> np.ndarray:
    """Original DDPM: beta linear from 1e-4 to 0.02 (the endpoints are for T = 1000)."""
    return np.linspace(beta_start, beta_end, T, dtype=np.float64)


def warmup(T: int, beta_start: float = 1e-4, beta_end: float = 0.02, warmup_frac: float = 0.1) -> np.ndarray:
    """Starts slowly, then grows linearly: beta = beta_start for the first warmup_frac * T steps,
    then linear from beta_start to beta_end over the remaining steps."""
    hold = int(round(warmup_frac * T))
    return np.concatenate([np.full(hold, beta_start), np.linspace(beta_start, beta_end, T - hold)])


def _geometric(beta_1: float, beta_T: float, T: int) -> np.ndarray:
    return np.exp(np.linspace(math.log(beta_1), math.log(beta_T), T))


def exponential(T: int, beta_T: float = 0.1, terminal_std: float = 0.9998) -> np.ndarray:
    """The paper's schedule: beta geometric from beta_1 to beta_T = 0.1, with beta_1 solved (bisection
    in log space) so that sqrt(1 - alpha_bar_T) = terminal_std. For T = 1000, beta_1 is about 1.87e-7."""
    target = math.log(1.0 - terminal_std**2)  # log alpha_bar_T

    def log_alpha_bar_T(log_b1: float) -> float:
        return float(np.sum(np.log1p(-_geometric(math.exp(log_b1), beta_T, T))))

    lo, hi = math.log(1e-30), math.log(beta_T)  # larger beta_1 -> smaller alpha_bar_T
    if not (log_alpha_bar_T(hi) <= target <= log_alpha_bar_T(lo)):
        raise ValueError(f"no geometric schedule with beta_T={beta_T} reaches sqrt(1-alpha_bar_T)={terminal_std} in T={T}")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if log_alpha_bar_T(mid) > target:
            lo = mid
        else:
            hi = mid
    return _geometric(math.exp(0.5 * (lo + hi)), beta_T, T)


SCHEDULES = {"linear": linear, "warmup": warmup, "exponential": exponential}


def get_schedule(name: str, T: int) -> np.ndarray:
    if name not in SCHEDULES:
        raise ValueError(f"unknown schedule {name!r}; known: {sorted(SCHEDULES)}")
    return SCHEDULES[name](T)
