"""An oracle denoiser recovers x0 with every sampler; respacing keeps the alpha_bar curve."""
import numpy as np
import pytest
import torch

from pdt.diffusion.ddpm import Diffusion
from pdt.diffusion.samplers import respaced_steps, sample
from pdt.diffusion.schedules import SCHEDULES, get_schedule


def oracle(d: Diffusion, x0: torch.Tensor):
    ab = torch.as_tensor(d.alpha_bar, dtype=x0.dtype)

    def eps_fn(x_t, t):
        a = ab[t].view(-1, 1, 1)
        return (x_t - a.sqrt() * x0) / (1 - a).sqrt()

    return eps_fn


@pytest.mark.parametrize("name", sorted(SCHEDULES))
@pytest.mark.parametrize("method,steps", [("ddpm", None), ("ddpm", 50), ("ddim", 50), ("ddim", 7),
                                          ("dpmpp2m", 50), ("dpmpp2m", 7)])
def test_oracle_recovers_x0(name, method, steps):
    d = Diffusion(get_schedule(name, 1000))
    g = torch.Generator().manual_seed(0)
    x0 = torch.rand(2, 64, 3, generator=g, dtype=torch.float64) - 0.5
    x_T = torch.randn(x0.shape, generator=g, dtype=torch.float64)
    out = sample(oracle(d, x0), x_T, d, steps=steps, method=method, generator=g)
    assert torch.allclose(out.x0, x0, atol=1e-6), (out.x0 - x0).abs().max()


def test_dpmpp2m_solves_the_probability_flow_ode_to_second_order():
    """For Gaussian data x0 ~ N(0, s^2 I) the ideal denoiser is known in closed form and the
    probability-flow ODE maps x_T to s x_T / sqrt(abar_T s^2 + 1 - abar_T). On the exponential
    schedule, DPM-Solver++(2M) at 10 evaluations lands 50 times closer than DDIM (its first-order
    special case), and its error falls faster than linearly in the step count."""
    d = Diffusion(get_schedule("exponential", 1000))
    ab = torch.as_tensor(d.alpha_bar)
    s = 0.3

    def eps_fn(x, t):
        a = ab[t].view(-1, 1, 1)
        x0 = a.sqrt() * s**2 / (a * s**2 + 1 - a) * x
        return (x - a.sqrt() * x0) / (1 - a).sqrt()

    x_T = torch.randn(1, 256, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    exact = s * x_T / torch.sqrt(ab[-1] * s**2 + 1 - ab[-1])

    def err(method, n):
        return float((sample(eps_fn, x_T, d, steps=n, method=method).x0 - exact).abs().max() / exact.abs().max())

    e10, e40 = err("dpmpp2m", 10), err("dpmpp2m", 40)
    assert e10 * 50 < err("ddim", 10), (e10, err("ddim", 10))
    assert e40 < e10 / 4 and e40 < 1e-3, (e10, e40)


def test_unknown_sampler_is_refused():
    d = Diffusion(get_schedule("linear", 10))
    with pytest.raises(ValueError, match="dpmpp2m"):
        sample(lambda x, t: x, torch.zeros(1, 2, 3), d, method="euler")


def test_callback_and_trajectory():
    d = Diffusion(get_schedule("exponential", 100))
    x0 = torch.zeros(1, 8, 3, dtype=torch.float64)
    seen = []
    out = sample(oracle(d, x0), torch.randn(1, 8, 3, dtype=torch.float64), d, steps=20,
                 callback=lambda k, t, x, x0h: seen.append((k, t)), record_every=5)
    assert [k for k, _ in seen] == list(range(20))
    assert seen[0][1] == 99 and seen[-1][1] == 0, "from t = T down to t = 1"
    # a record every 5 steps (the paper's t = step index + 1, before the step) and one at the end (t = 0)
    assert out.trajectory_t == [t + 1 for k, t in seen if k % 5 == 0] + [0]
    assert len(out.trajectory_t) == 5 and len(out.trajectory_x) == len(out.trajectory_x0) == 5
    assert torch.equal(out.trajectory_x[-1], out.x0)


def test_respaced_steps():
    assert np.array_equal(respaced_steps(1000, None), np.arange(1000))
    s = respaced_steps(1000, 50)
    assert len(s) == 50 and s[0] == 0 and s[-1] == 999 and np.all(np.diff(s) > 0)


def test_ddpm_is_stochastic_ddim_is_not():
    d = Diffusion(get_schedule("linear", 100))
    eps_fn = lambda x, t: torch.zeros_like(x)  # noqa: E731
    x_T = torch.randn(1, 16, 3, dtype=torch.float64)
    a = sample(eps_fn, x_T, d, method="ddim", steps=10).x0
    b = sample(eps_fn, x_T, d, method="ddim", steps=10).x0
    assert torch.equal(a, b)
    c = sample(eps_fn, x_T, d, method="ddpm", generator=torch.Generator().manual_seed(1)).x0
    e = sample(eps_fn, x_T, d, method="ddpm", generator=torch.Generator().manual_seed(2)).x0
    assert not torch.allclose(c, e)


def test_loss_weightings():
    """uniform is the plain MSE; min-snr weights each example by min(SNR, gamma) / SNR, so it equals
    uniform where SNR <= gamma and is gamma / SNR times it where the input is almost clean."""
    d = Diffusion(get_schedule("exponential", 1000))
    torch.manual_seed(0)
    x0, noise = torch.randn(4, 64, 3), torch.randn(4, 64, 3)
    zero = lambda x_t, t: torch.zeros_like(x_t)  # noqa: E731: error = noise^2 exactly
    per_example = (noise ** 2).flatten(1).mean(dim=1)
    t = torch.tensor([0, 300, 990, 999])
    assert torch.allclose(d.loss(zero, x0, t, noise), per_example.mean())
    snr = d.snr(t)
    assert snr[0] > 1e5 and snr[3] < 1e-3  # the exponential schedule spans both regimes
    w = torch.clamp(snr, max=5.0) / snr
    got = d.loss(zero, x0, t, noise, weighting="min-snr", snr_gamma=5.0)
    assert torch.allclose(got, (per_example * w.float()).mean())
    hi = torch.tensor([990, 995, 999, 999])  # all SNR < 5: identical to uniform
    assert torch.allclose(d.loss(zero, x0, hi, noise, weighting="min-snr"), d.loss(zero, x0, hi, noise))
    # precond: weight (1/SNR + sd^2) / sd^2, i.e. 1 where x_t is clean, growing with the noise
    sd = 0.15
    wp = (1.0 / snr + sd**2) / sd**2
    got = d.loss(zero, x0, t, noise, weighting="precond", sigma_data=sd)
    assert torch.allclose(got, (per_example * wp.float()).mean())
    assert abs(float(wp[0]) - 1.0) < 1e-3 and float(wp[3]) > 1e4
    with pytest.raises(ValueError, match="weighting"):
        d.loss(zero, x0, t, noise, weighting="snr")


def test_cli_and_config_offer_every_sampler():
    from pdt.cli import build_parser
    from pdt.config import SampleConfig
    from pdt.diffusion.samplers import SAMPLERS

    sub = next(a for a in build_parser()._actions if a.dest == "verb" or getattr(a, "choices", None) and "sample" in a.choices)
    assert tuple(sub.choices["sample"]._option_string_actions["--sampler"].choices) == SAMPLERS
    for name in SAMPLERS:
        SampleConfig(sampler=name).validate()
