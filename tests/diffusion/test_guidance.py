"""SGA: rho = 0 is exactly unguided sampling; rho > 0 moves points toward (or inside) the surface."""
import numpy as np
import pytest
import torch
import trimesh

from pdt.diffusion.ddpm import Diffusion
from pdt.diffusion.guidance import InwardGuidance, SurfaceGuidance
from pdt.diffusion.samplers import sample
from pdt.diffusion.schedules import get_schedule
from pdt.geometry.proximity import SurfaceQuery

SCALE = 2.0


@pytest.fixture(scope="module")
def cube():
    m = trimesh.creation.box(extents=(0.6, 0.6, 0.6))
    return SurfaceQuery(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64))


def oracle(d, x0, settle=100):
    """Knows x0 for t >= settle; below it predicts x0_hat = x_t (it trusts the current points), so that
    an adjustment made by guidance persists, as with a trained network near convergence."""
    ab = torch.as_tensor(d.alpha_bar, dtype=x0.dtype)

    def eps_fn(x_t, t):
        a = ab[t].view(-1, 1, 1)
        late = (t < settle).view(-1, 1, 1)
        return torch.where(late, x_t * (1 - a.sqrt()), x_t - a.sqrt() * x0) / (1 - a).sqrt()

    return eps_fn


def targets_off_surface(n=200, seed=0):
    """Points 0.08 outside the faces of the cube of side 0.6, in the diffusion frame."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-0.3, 0.3, (n, 3))
    axis = rng.integers(0, 3, n)
    p[np.arange(n), axis] = np.sign(rng.standard_normal(n)) * 0.38
    return torch.as_tensor(p * SCALE, dtype=torch.float64)[None]


def run(d, x0, guidance, seed=0, steps=None, method="ddpm"):
    g = torch.Generator().manual_seed(seed)
    x_T = torch.randn(x0.shape, generator=g, dtype=torch.float64)
    return sample(oracle(d, x0), x_T, d, guidance=guidance, generator=g, steps=steps, method=method).x0


@pytest.mark.parametrize("kind", [SurfaceGuidance, InwardGuidance])
@pytest.mark.parametrize("exact", [False, True])
def test_rho_zero_is_unguided_and_guidance_is_continuous_in_rho(cube, kind, exact):
    """rho = 0 is the unguided sampler exactly; a small rho (which runs the guided branch, exact or
    not) moves the result a little, and a larger rho moves it more."""
    d = Diffusion(get_schedule("exponential", 1000))
    x0 = targets_off_surface()
    plain = run(d, x0, None, steps=50)
    zero = run(d, x0, kind(cube, SCALE, rho=0.0, t_max=1000, exact=exact), steps=50)
    assert torch.equal(plain, zero)
    # against the unguided result passed through the same final step (inward SGA's finalize moves
    # points left outside onto the inside, whatever rho > 0 is)
    moved = {}
    for rho in (1e-5, 1e-2):
        g = kind(cube, SCALE, rho=rho, t_max=1000, exact=exact)
        moved[rho] = (run(d, x0, g, steps=50) - g.finalize(plain)).abs().max()
    assert 0 < moved[1e-5] < 1e-2 * SCALE and moved[1e-5] < moved[1e-2]


@pytest.mark.parametrize("exact", [False, True])
def test_surface_guidance_pulls_to_surface(cube, exact):
    d = Diffusion(get_schedule("exponential", 1000))
    x0 = targets_off_surface()
    dist = lambda x: np.sqrt(cube.closest((x[0] / SCALE).numpy())[1])  # noqa: E731
    plain = dist(run(d, x0, None))
    guided = dist(run(d, x0, SurfaceGuidance(cube, SCALE, rho=0.1, t_max=100, exact=exact)))
    assert plain.mean() == pytest.approx(0.08, abs=1e-3)
    assert guided.mean() < 0.25 * plain.mean()


def test_exact_and_jacobian_free_agree_where_x0_hat_is_x_t(cube):
    # below `settle` x0_hat = x_t: both gradients are 2 (x0_hat - c) up to 1/sqrt(alpha_bar) ~ 1
    d = Diffusion(get_schedule("exponential", 1000))
    x0 = targets_off_surface()
    exact = run(d, x0, SurfaceGuidance(cube, SCALE, rho=0.1, t_max=100, exact=True))
    free = run(d, x0, SurfaceGuidance(cube, SCALE, rho=0.1, t_max=100, exact=False))
    assert torch.allclose(exact, free, atol=1e-3)


def test_exact_gradient_matches_finite_difference(cube):
    """The exact SGA step of the sampler moves x_t by -rho J^T g, J = d x0_hat / d x_t through a
    nonlinear network that couples the points, g = the guidance gradient at x0_hat: checked against
    central finite differences of <x0_hat(x), g>, on the sampler's own first step."""
    d = Diffusion(get_schedule("exponential", 100))
    rho = 1e-3
    w = torch.tensor([[0.3, -0.2, 0.1], [0.05, 0.4, -0.1], [0.2, 0.1, 0.3]], dtype=torch.float64)

    def eps_fn(x_t, t):  # nonlinear, and each point's eps depends on its neighbour
        return torch.tanh(x_t @ w) + 0.2 * torch.roll(x_t, 1, dims=1) ** 2

    x_T = (torch.rand(1, 10, 3, generator=torch.Generator().manual_seed(5), dtype=torch.float64) - 0.5) * 2

    def first_step(guidance):
        states = []
        sample(eps_fn, x_T, d, steps=2, guidance=guidance, generator=torch.Generator().manual_seed(0),
               callback=lambda k, t, x, x0h: states.append((t, x.clone())))
        return states
    plain, guided = first_step(None), first_step(SurfaceGuidance(cube, SCALE, rho=rho, t_max=100, exact=True))
    t = plain[0][0]
    assert t == 99  # the first step, at high noise where J is far from the identity
    moved = (plain[1][1] - guided[1][1]) / rho  # = J^T g (same noise in both runs)
    a = float(d.alpha_bar[t])
    tt = torch.full((1,), t)

    def x0_hat(x):
        return (x - (1 - a) ** 0.5 * eps_fn(x, tt)) / a**0.5
    g = SurfaceGuidance(cube, SCALE, rho=rho, t_max=100, exact=True).grad_x0(x0_hat(x_T))
    h, fd = 1e-6, torch.zeros_like(x_T)
    for j in range(x_T.numel()):
        e = torch.zeros_like(x_T).view(-1)
        e[j] = h
        e = e.view_as(x_T)
        fd.view(-1)[j] = ((x0_hat(x_T + e) * g).sum() - (x0_hat(x_T - e) * g).sum()) / (2 * h)
    assert torch.allclose(moved, fd, rtol=1e-5, atol=1e-7), (moved - fd).abs().max()
    assert not torch.allclose(moved, g / a**0.5, rtol=1e-2)  # the Jacobian-free step differs here


def test_inward_guidance_ends_inside(cube):
    d = Diffusion(get_schedule("exponential", 1000))
    x0 = targets_off_surface()
    plain = run(d, x0, None)
    guided = run(d, x0, InwardGuidance(cube, SCALE, rho=0.1, t_max=100))
    assert not cube.inside((plain[0] / SCALE).numpy()).any()
    inside = cube.inside((guided[0] / SCALE).numpy())
    assert inside.all()


def test_inward_push_moves_toward_medial_axis(cube):
    # targets already inside, near the faces: the inward push moves them deeper
    d = Diffusion(get_schedule("exponential", 1000))
    rng = np.random.default_rng(3)
    p = rng.uniform(-0.2, 0.2, (100, 3))
    p[:, 0] = 0.25
    x0 = torch.as_tensor(p * SCALE, dtype=torch.float64)[None]
    depth = lambda x: np.sqrt(cube.closest((x[0] / SCALE).numpy())[1])  # noqa: E731
    plain = depth(run(d, x0, None)).mean()
    guided = depth(run(d, x0, InwardGuidance(cube, SCALE, rho=0.1, t_max=100, push=0.01, band=None))).mean()
    assert guided > plain + 0.01


def test_inward_band_leaves_deep_points_alone(cube):
    # targets 0.05 deep: outside the default 0.02 band nothing pushes them; with a wider band they move
    d = Diffusion(get_schedule("exponential", 1000))
    rng = np.random.default_rng(3)
    p = rng.uniform(-0.2, 0.2, (100, 3))
    p[:, 0] = 0.25
    x0 = torch.as_tensor(p * SCALE, dtype=torch.float64)[None]
    plain = run(d, x0, None)
    banded = run(d, x0, InwardGuidance(cube, SCALE, rho=0.1, t_max=100, push=0.01, band=0.02))
    wide = run(d, x0, InwardGuidance(cube, SCALE, rho=0.1, t_max=100, push=0.01, band=0.1))
    assert torch.allclose(banded, plain)
    assert (wide - plain).abs().max() > 0.01
