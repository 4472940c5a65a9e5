"""Every checkpoint shipped in pdt/shipped loads into today's modules and gives its pinned output
(for those trained before it, the output at git tag probes-last: the last commit with the removed
probes and with the schedule inside the network): the tensor names map onto the modules, the removed config keys they carry at their defaults
are dropped (another value is refused), and the ref-precond wrapper equals its formula written out."""
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

import pdt
from pdt import api
from pdt.config import REMOVED_KEYS
from pdt.data.procedural import random_polyhedron
from pdt.diffusion.precond import RefPrecond, eps_model
from pdt.diffusion.schedules import get_schedule
from pdt.errors import PdtError
from pdt.geometry.io import Mesh
from pdt.models.denoiser import Denoiser

CHECKPOINTS = Path(pdt.__file__).parent / "shipped"
NAMES = ["joints-realmix-tv", "joints-realmix", "joints-w192", "lines-tiny", "remesh-tiny"]

# api.sample(model, MESH, num_points=128, steps=5, seed=11), CPU float32: points 0, 1 and 77, the mean
# point and sum |points| (input frame). lines-tiny and remesh-tiny: at git tag probes-last (b7020aa);
# rerunning that commit with the same call reproduces them, and the code since gives them bit for bit
# on the same machine. joints-w192 (a wider DiT, trained 2026-12-24 after the probes were removed)
# is pinned from the code of its commit, and so is joints-realmix (joints-w192 continued on more real
# characters, 2026-12-25; joints-w192 stays beside it as the starting point of its recipe), and so is
# joints-realmix-tv (joints-realmix's recipe on the train and val characters, 2026-12-25; joints-realmix stays
# beside it as the last joints model with a clean validation). (The first shipped joints model, at probes-last, gave
# points 0 [0.0044155, 0.039579, -0.1915058] and sum |points| 41.80915; joints-tiny, shipped
# 2026-12-21 to 2026-12-24, [0.0068465, 0.0149554, -0.1856679] and 40.79317.)
# their stored configs were written after the keys were removed: joints-w192 and joints-realmix were trained, lines-tiny
# re-exported (same weights, at N = 2048, 2026-12-23), remesh-tiny re-exported (same weights, 25 steps, 2026-12-24)
WRITTEN_AFTER_REMOVAL = {"joints-realmix-tv", "joints-realmix", "joints-w192", "lines-tiny", "remesh-tiny"}
PINNED = {
    "joints-realmix-tv": ([[0.0011203, 0.0330475, -0.2102591], [0.0027615, 0.0588864, 0.1150607],
                      [0.037187, -0.1869559, -0.0475227]], [0.0258275, 0.0171176, -0.0906847], 39.86382),
    "joints-realmix": ([[-0.01132, 0.0334087, -0.2226314], [0.0003419, 0.0713349, 0.1211136],
                        [0.0365313, -0.1945146, -0.0638071]], [0.0249706, 0.0162494, -0.0907107], 39.87121),
    "joints-w192": ([[0.0079818, 0.0217833, -0.1850215], [0.006838, 0.0814226, 0.1091808],
                     [0.036482, -0.1841504, -0.0647968]], [0.0242657, 0.0274344, -0.0942762], 40.75045),
    "lines-tiny": ([[0.1309103, -0.1064614, -0.23283], [0.1447621, 0.0370348, 0.0988426],
                    [-0.0021807, -0.236257, -0.0377766]], [0.0215117, 0.0228376, -0.0988092], 58.45321),
    "remesh-tiny": ([[0.1443518, -0.1141146, -0.348683], [0.1499791, 0.0911403, 0.1765627],
                     [-0.0197511, -0.1769713, -0.1082956]], [0.0178473, 0.0241759, -0.1200896], 63.53349),
}


def _path(name: str) -> Path:
    return CHECKPOINTS / f"{name}.safetensors"


def _mesh() -> Mesh:
    shape = random_polyhedron(np.random.default_rng(7), "hull")
    return Mesh(shape.vertices, shape.faces)


def test_every_shipped_checkpoint_is_pinned():
    assert sorted(p.name[:-len(".safetensors")] for p in CHECKPOINTS.glob("*.safetensors")) == sorted(PINNED)


@pytest.mark.parametrize("name", NAMES)
def test_shipped_checkpoint_loads_into_the_plain_modules(name):
    """Its stored config carries the removed keys at their defaults (so loading exercises the drop),
    unless it was written after their removal, and its EMA tensor names are exactly the bare network's state dict (load_weights is strict)."""
    with safe_open(str(_path(name)), framework="pt") as f:
        stored = json.loads(f.metadata()["config"])
    for section, keys in REMOVED_KEYS.items():
        for key, default in keys.items():
            if name in WRITTEN_AFTER_REMOVAL:
                assert key not in stored[section]
            else:
                assert stored[section][key] == default
    model = api.load(_path(name))
    assert type(model.denoiser) is Denoiser and model.config.model.output == "ref-precond"
    ema = {k[len("ema."):] for k in load_file(str(_path(name))) if k.startswith("ema.")}
    assert ema == set(model.denoiser.state_dict())


@pytest.mark.parametrize("name", NAMES)
def test_shipped_output_is_pinned(name):
    out = api.sample(api.load(_path(name)), _mesh(), num_points=128, steps=5, seed=11)
    rows, mean, abs_sum = PINNED[name]
    assert np.allclose(out.points[[0, 1, 77]], rows, atol=2e-5), out.points[[0, 1, 77]]
    assert np.allclose(out.points.mean(0), mean, atol=2e-5)
    assert abs(float(np.abs(out.points).sum()) - abs_sum) < 2e-3


@pytest.mark.parametrize("name", NAMES)
def test_precond_wrapper_of_a_shipped_model_against_its_formula(name):
    """eps from the wrapper = (x_t - sqrt(abar) x0) / sqrt(1 - abar), x0 = r + c_skip (x_t / sqrt(abar)
    - r) + c_out head, computed here in float64 from the schedule's betas and the bare network's head."""
    model = api.load(_path(name))
    cfg = model.config
    eps_fn = eps_model(model.denoiser, model.diffusion, cfg)
    assert isinstance(eps_fn, RefPrecond)
    g = torch.Generator().manual_seed(0)
    ref = torch.rand(1, 200, 3, generator=g) - 0.5
    nrm = torch.nn.functional.normalize(torch.randn(1, 200, 3, generator=g), dim=-1)
    t = torch.tensor([80, 500, 990])
    ref, nrm = ref.expand(3, -1, -1), nrm.expand(3, -1, -1)
    x_t = torch.randn(3, 200, 3, generator=g)
    with torch.no_grad():
        eps = eps_fn(x_t, t, ref=ref, normals=nrm).double()
        head = model.denoiser(x_t, t, ref=ref, normals=nrm).double()
    ab = np.cumprod(1.0 - get_schedule(cfg.diffusion.schedule, cfg.diffusion.timesteps))[t.numpy()]
    ab = torch.as_tensor(ab, dtype=torch.float64).view(-1, 1, 1)
    s, sd = cfg.diffusion.scale, cfg.model.sigma_data
    sigma = ((1 - ab) / ab).sqrt()
    r, y = s * ref.double(), x_t.double() / ab.sqrt()
    x0 = r + sd**2 / (sigma**2 + sd**2) * (y - r) + sigma * sd / (sigma**2 + sd**2).sqrt() * head
    want = (x_t.double() - ab.sqrt() * x0) / (1 - ab).sqrt()
    assert float((eps - want).abs().max()) < 1e-3 * math.sqrt(float((want**2).mean()))
    assert not torch.allclose(eps, head, atol=1e-2), "the wrapper is not the identity"


@pytest.mark.parametrize("key,value", [("model.pos_gate", True), ("model.attention_bias", "surface"),
                                       ("train.input_perturbation", 0.1)])
def test_checkpoint_with_a_removed_key_set_is_refused(tmp_path, key, value):
    """The same file with a removed key at another value (a model the current code cannot build) is a
    PdtError naming the key, not a silently different network."""
    src = _path("remesh-tiny")
    with safe_open(str(src), framework="pt") as f:
        meta = dict(f.metadata())
    section, name = key.split(".")
    config = json.loads(meta["config"])
    config[section][name] = value
    meta["config"] = json.dumps(config)
    bad = tmp_path / "bad.safetensors"
    save_file(load_file(str(src)), str(bad), metadata=meta)
    with pytest.raises(PdtError, match=rf"{key.replace('.', '[.]')}=.* was removed"):
        api.load(bad)
