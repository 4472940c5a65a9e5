"""Shared fixtures: small models trained once per test session.

Each trains for a fixed number of steps, not a wall-clock budget, so that what the learning tests
see does not depend on how fast (or how busy) the machine is: a slow CI runner takes longer, it
does not get a weaker model. About 2-4 minutes each on a 2-core CPU."""
import pytest

from pdt import api
from pdt.config import load_config
from pdt.data.procedural import procedural_shapes


@pytest.fixture(scope="session")
def trained_tiny(tmp_path_factory):
    """(checkpoint path, loaded model, its training shapes): the tiny preset, its 1000 steps."""
    cfg = load_config("tiny", ["train.steps=1000"])
    path = api.train(cfg, tmp_path_factory.mktemp("tiny"), progress=False)
    return path, api.load(path), procedural_shapes(cfg.data.num_shapes, cfg.data.seed)


@pytest.fixture(scope="session")
def trained_tiny_precond(tmp_path_factory):
    """The same as trained_tiny with model.output=ref-precond and train.loss_weighting=precond."""
    cfg = load_config("tiny", ["train.steps=1000", "model.output=ref-precond", "train.loss_weighting=precond"])
    path = api.train(cfg, tmp_path_factory.mktemp("tiny-precond"), progress=False)
    return path, api.load(path), procedural_shapes(cfg.data.num_shapes, cfg.data.seed)


@pytest.fixture(scope="session")
def trained_tiny_bf16(tmp_path_factory):
    """The tiny preset in bfloat16 autocast (pdt's fused attention backward where it runs), capped
    at two minutes of wall time: the one time-budgeted fixture, because its claim is about speed
    (bfloat16 reaches the float32 bar within two minutes), which holds only where bfloat16 is hardware."""
    from pdt.models.fused_attention import native_bfloat16

    if native_bfloat16() is False:
        pytest.skip("this CPU has no bfloat16 hardware (AMX or AVX512-BF16): torch emulates it, so a bfloat16 "
                    "run cannot match float32 in the same time")
    cfg = load_config("tiny", ["train.max_minutes=2", "train.precision=bfloat16"])
    path = api.train(cfg, tmp_path_factory.mktemp("tiny-bf16"), progress=False)
    return path, api.load(path), procedural_shapes(cfg.data.num_shapes, cfg.data.seed)


@pytest.fixture(scope="session")
def trained_joints(tmp_path_factory):
    """(checkpoint path, loaded model, its training characters as (Shape, Rig)): the tiny-joints
    preset on three fixed procedural characters, 450 steps."""
    from pdt.data.characters import characters

    cfg = load_config("tiny-joints", ["train.steps=450"])
    path = api.train(cfg, tmp_path_factory.mktemp("joints"), progress=False)
    return path, api.load(path), characters(cfg.data.num_shapes, cfg.data.seed)


@pytest.fixture(scope="session")
def trained_lines(tmp_path_factory):
    """(checkpoint path, loaded model, its training garments): the tiny-lines preset on three fixed
    procedural garments, 400 steps."""
    from pdt.data.procedural_garments import garment_shapes_procedural

    cfg = load_config("tiny-lines", ["train.steps=400"])
    path = api.train(cfg, tmp_path_factory.mktemp("lines"), progress=False)
    return path, api.load(path), garment_shapes_procedural(cfg.data.num_shapes, cfg.data.seed)
