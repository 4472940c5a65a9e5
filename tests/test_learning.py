"""A test of learning: the tiny preset, trained for at most two minutes on three fixed procedural
polyhedra, must recover their vertices when sampled (all 1000 DDPM steps, surface SGA) and clustered."""
import numpy as np
import pytest

from pdt import api
from pdt.config import load_config
from pdt.data.procedural import procedural_shapes
from pdt.evaluation import keypoint_recovery
from pdt.geometry.io import Mesh


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    cfg = load_config("tiny", ["train.max_minutes=2"])
    path = api.train(cfg, tmp_path_factory.mktemp("learn"), progress=False)
    return api.load(path), procedural_shapes(cfg.data.num_shapes, cfg.data.seed)


@pytest.mark.parametrize("index", [0, 1, 2])
def test_recovers_training_shape_vertices(trained, index):
    model, shapes = trained
    shape = shapes[index]
    res = api.sample(model, Mesh(shape.vertices, shape.faces), seed=index)
    # the shapes are already in the unit box, so input coordinates are the unit-box frame
    rec = keypoint_recovery(res.structure, shape.targets, 0.05)
    print(f"shape {index}: {len(shape.targets)} vertices, {len(res.structure)} keypoints, {rec}, step {model.step}")
    assert rec["recall"] >= 0.9, rec
    assert rec["precision"] >= 0.9, rec
    # the exponential schedule makes the clumps tight: most points sit within 0.02 of a vertex
    d = np.linalg.norm(res.points[:, None] - shape.targets[None], axis=-1).min(1)
    assert np.median(d) < 0.02, np.median(d)
