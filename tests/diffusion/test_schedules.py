"""One shared harness over every schedule, plus the closed forms of the forward process and posterior."""
import math

import numpy as np
import pytest
import torch

from pdt.diffusion.ddpm import Diffusion
from pdt.diffusion.schedules import SCHEDULES, exponential, get_schedule, linear, warmup


@pytest.mark.parametrize("name", sorted(SCHEDULES))
@pytest.mark.parametrize("T", [100, 1000])
def test_schedule_harness(name, T):
    b = get_schedule(name, T)
    assert b.shape == (T,) and b.dtype == np.float64
    assert np.all(b > 0) and np.all(b < 1)
    assert np.all(np.diff(b) >= -1e-15), "betas must not decrease"
    ab = np.cumprod(1 - b)
    assert np.all(np.diff(ab) < 0)
    assert get_schedule(name, T) is not b and np.array_equal(get_schedule(name, T), b), "pure function"


def test_exponential_endpoint():
    b = exponential(1000)
    assert b[-1] == pytest.approx(0.1, rel=1e-12)
    assert math.sqrt(1 - np.prod(1 - b)) == pytest.approx(0.9998, abs=1e-9)
    assert b[0] == pytest.approx(1.87e-7, rel=0.02)
    ratios = b[1:] / b[:-1]
    assert np.allclose(ratios, ratios[0]), "geometric"


def test_exponential_tiny_noise_near_zero():
    # the point of the paper's schedule: far smaller betas than linear near t = 0
    assert exponential(1000)[:100].max() < linear(1000)[0] / 10


def test_linear_and_warmup_curves():
    assert linear(1000)[0] == pytest.approx(1e-4) and linear(1000)[-1] == pytest.approx(0.02)
    w = warmup(1000)
    assert np.all(w[:100] == 1e-4) and w[-1] == pytest.approx(0.02)
    assert np.allclose(np.diff(w[100:]), np.diff(w[100:])[0])


def test_exponential_impossible_T():
    with pytest.raises(ValueError, match="no geometric schedule"):
        exponential(10)


def test_unknown_schedule():
    with pytest.raises(ValueError, match="unknown schedule"):
        get_schedule("cosine-ish", 10)


@pytest.mark.parametrize("name", sorted(SCHEDULES))
def test_forward_process_moments(name):
    d = Diffusion(get_schedule(name, 1000))
    x0 = torch.full((20000, 1, 3), 0.7, dtype=torch.float64)
    for ti in [0, 499, 999]:
        t = torch.full((x0.shape[0],), ti)
        x_t = d.q_sample(x0, t, torch.randn_like(x0))
        ab = d.alpha_bar[ti]
        assert x_t.mean().item() == pytest.approx(math.sqrt(ab) * 0.7, abs=4e-2 * math.sqrt(1 - ab) + 1e-9)
        assert x_t.var().item() == pytest.approx(1 - ab, rel=0.05, abs=1e-12)


def test_sampler_ddpm_step_is_the_posterior():
    """With an exact denoiser, every step of the DDPM sampler (no respacing) draws x_{t-1} from
    Diffusion.posterior(x0, x_t, t): its mean plus sqrt(var) times the step's noise."""
    from pdt.diffusion.samplers import sample

    d = Diffusion(linear(50))
    x0 = torch.randn(2, 6, 3, dtype=torch.float64)
    ab = torch.as_tensor(d.alpha_bar, dtype=torch.float64)

    def eps_fn(x_t, t):
        a = ab[t].view(-1, 1, 1)
        return (x_t - a.sqrt() * x0) / (1 - a).sqrt()

    states = []
    x_T = torch.randn(x0.shape, dtype=torch.float64)
    out = sample(eps_fn, x_T, d, generator=torch.Generator().manual_seed(3),
                 callback=lambda k, t, x, x0h: states.append((t, x.clone())))
    replay = torch.Generator().manual_seed(3)  # the sampler draws one noise tensor per step with t > 0
    nxt = [x for _, x in states[1:]] + [out.x0]
    assert [t for t, _ in states] == list(range(49, -1, -1))
    for (t, x), x_next in zip(states, nxt):
        mean, var = d.posterior(x0, x, torch.full((2,), t))
        if t > 0:
            mean = mean + var.sqrt() * torch.randn(x.shape, generator=replay, dtype=x.dtype)
        assert torch.allclose(x_next, mean, atol=1e-9), t


def test_posterior_closed_form():
    d = Diffusion(linear(50))
    # the posterior mean written with x0 equals the eps form used by the sampler
    x0 = torch.randn(4, 5, 3, dtype=torch.float64)
    eps = torch.randn_like(x0)
    for ti in [1, 10, 49]:
        t = torch.full((4,), ti)
        x_t = d.q_sample(x0, t, eps)
        mean, var = d.posterior(x0, x_t, t)
        a, ab = d.alphas[ti], d.alpha_bar[ti]
        eps_form = (x_t - (1 - a) / math.sqrt(1 - ab) * eps) / math.sqrt(a)
        assert torch.allclose(mean, eps_form, atol=1e-10)
        assert var.flatten()[0].item() == pytest.approx(d.betas[ti] * (1 - d.alpha_bar[ti - 1]) / (1 - ab))
        assert torch.allclose(d.predict_x0(x_t, t, eps), x0, atol=1e-8)
        assert torch.allclose(d.predict_eps(x_t, t, x0), eps, atol=1e-8)
        mean_eps, std = d.posterior_eps(x_t, t, eps)  # the same posterior, written in eps
        assert torch.allclose(mean_eps, mean, atol=1e-10) and torch.allclose(std**2, var, rtol=1e-12)
    # at t index 0 the posterior variance is zero
    assert d.posterior_var[0] == 0.0


@pytest.mark.parametrize("name", sorted(SCHEDULES))
def test_respaced_diffusion_keeps_alpha_bar_and_its_posterior(name):
    """Diffusion.respaced(steps): step k has alpha_bar[steps[k]] exactly and alpha_k =
    alpha_bar[steps[k]] / alpha_bar[steps[k-1]]; on all the steps it is the process itself; its
    posterior is q(x_{s} | x_t, x0) between consecutive chosen steps s < t (the Gaussian algebra
    done directly: mean and variance of x_s given x_t and x0 under the forward process)."""
    d = Diffusion(get_schedule(name, 1000))
    steps = np.array([0, 3, 10, 200, 640, 999])
    r = d.respaced(steps)
    assert r.T == 6 and np.array_equal(r.alpha_bar, d.alpha_bar[steps])
    assert np.array_equal(r.alphas[1:], d.alpha_bar[steps[1:]] / d.alpha_bar[steps[:-1]])
    full = d.respaced(np.arange(1000))
    assert np.array_equal(full.alpha_bar, d.alpha_bar)
    assert np.allclose(full.posterior_var, d.posterior_var, rtol=1e-9, atol=0)
    x0 = torch.randn(1, 4, 3, dtype=torch.float64)
    x_t = torch.randn_like(x0)
    for k in (1, 3, 5):
        a_t, a_s = d.alpha_bar[steps[k]], d.alpha_bar[steps[k - 1]]
        alpha = a_t / a_s  # x_t = sqrt(alpha) x_s + sqrt(1 - alpha) z, x_s = sqrt(a_s) x0 + sqrt(1 - a_s) z'
        var = (1 - alpha) * (1 - a_s) / (1 - a_t)
        mean_want = (math.sqrt(a_s) * (1 - alpha) * x0 + math.sqrt(alpha) * (1 - a_s) * x_t) / (1 - a_t)
        mean, v = r.posterior(x0, x_t, torch.tensor([k]))
        assert torch.allclose(mean, mean_want, atol=1e-12) and float(v.flatten()[0]) == pytest.approx(var, rel=1e-12)
