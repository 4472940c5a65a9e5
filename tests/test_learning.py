"""A test of learning: the tiny preset, trained for at most two minutes on three fixed procedural
polyhedra, must recover their vertices when sampled (all 1000 DDPM steps) and clustered.

SGA alone can put points on vertices: an untrained network lets the points drift far out, and far
outside a convex shape the closest surface point is usually a vertex. So the bar is asserted
without SGA, where an untrained network must fail it; with SGA it is asserted as well."""
import numpy as np
import pytest
import torch

from pdt import api
from pdt.evaluation import keypoint_recovery
from pdt.geometry.io import Mesh
from pdt.models.denoiser import Denoiser
from pdt.training import build_model

MIN_CLUSTER = 5  # drop clumps of fewer than 5 of the 256 points (2%)


@pytest.fixture(scope="module")
def trained(trained_tiny):
    _, model, shapes = trained_tiny
    return model, shapes


def recovery(model, shape, sga, seed):
    res = api.sample(model, Mesh(shape.vertices, shape.faces), sga=sga, seed=seed, min_cluster=MIN_CLUSTER)
    # the shapes are already in the unit box, so input coordinates are the unit-box frame
    return res, keypoint_recovery(res.structure, shape.targets, 0.05)


@pytest.mark.parametrize("index", [0, 1, 2])
def test_recovers_training_shape_vertices(trained, index):
    model, shapes = trained
    shape = shapes[index]
    res, rec = recovery(model, shape, "none", index)
    print(f"shape {index}: {len(shape.targets)} vertices, {len(res.structure)} keypoints, {rec}, step {model.step}")
    assert rec["recall"] >= 0.9, rec
    assert rec["precision"] >= 0.9, rec
    # the exponential schedule makes the clumps tight: most points sit within 0.02 of a vertex
    d = np.linalg.norm(res.points[:, None] - shape.targets[None], axis=-1).min(1)
    assert np.median(d) < 0.02, np.median(d)
    _, rec_sga = recovery(model, shape, "surface", index)
    assert rec_sga["recall"] >= 0.9 and rec_sga["precision"] >= 0.9, rec_sga


def test_untrained_network_fails_the_bar(trained):
    model, shapes = trained
    torch.manual_seed(0)
    untrained = api.PDTModel(model.config, Denoiser(model.config.model).eval(), model.diffusion, 0, model.device)
    for shape in shapes:
        _, rec = recovery(untrained, shape, "none", 0)
        assert min(rec["recall"], rec["precision"]) < 0.9, rec


@pytest.mark.parametrize("index", [0, 1, 2])
def test_ref_precond_recovers_training_shape_vertices(trained_tiny_precond, index):
    """model.output=ref-precond (with its loss weighting) meets the same bar in the same 1000 steps."""
    _, model, shapes = trained_tiny_precond
    assert model.config.model.output == "ref-precond"
    shape = shapes[index]
    res, rec = recovery(model, shape, "none", index)
    print(f"ref-precond shape {index}: {len(shape.targets)} vertices, {len(res.structure)} keypoints, {rec}, "
          f"step {model.step}")
    assert rec["recall"] >= 0.9 and rec["precision"] >= 0.9, rec
    untrained = api.PDTModel(model.config, build_model(model.config).eval(), model.diffusion, 0, model.device)
    _, rec0 = recovery(untrained, shape, "none", index)
    assert min(rec0["recall"], rec0["precision"]) < 0.9, rec0


@pytest.mark.parametrize("index", [0, 1, 2])
def test_bfloat16_training_recovers_training_shape_vertices(trained_tiny_bf16, index):
    """bfloat16 autocast training, through pdt's fused attention backward on CPUs with AMX, meets
    the same bar (without SGA) within two minutes."""
    from pathlib import Path

    from pdt.models import fused_attention

    _, model, shapes = trained_tiny_bf16
    assert model.config.train.precision == "bfloat16"
    if "amx_bf16" in Path("/proc/cpuinfo").read_text():
        assert fused_attention.load_extension() is not None, fused_attention.unavailable_reason()
    shape = shapes[index]
    res, rec = recovery(model, shape, "none", index)
    print(f"shape {index}: {len(shape.targets)} vertices, {len(res.structure)} keypoints, {rec}, step {model.step}")
    assert rec["recall"] >= 0.9 and rec["precision"] >= 0.9, rec
