"""Snapped reference points (data.reference=snapped): samples near a corner start on it, the
dataset and `pdt.sample` place them alike, and a point cloud is refused."""
import numpy as np
import pytest
import torch
import trimesh

from pdt import api
from pdt.config import load_config
from pdt.data.dataset import ShapeDataset
from pdt.data.shape import Shape
from pdt.errors import PdtError
from pdt.geometry.io import Mesh
from pdt.geometry.references import place_references
from pdt.geometry.sampling import sample_surface
from pdt.training import build_diffusion, build_model


def dense_box() -> tuple[np.ndarray, np.ndarray]:
    """The cube [-0.5, 0.5]^3 split into 768 triangles: corners as sharp as an artist's."""
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    v, f = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.13)
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)


def test_snapped_references_start_on_the_corners():
    v, f = dense_box()
    corners = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    shapes = [Shape(v, f, corners, "box")]
    surface = ShapeDataset(shapes, 2048, reference="surface").draw(0, np.random.default_rng(0))
    snapped = ShapeDataset(shapes, 2048, reference="snapped").draw(0, np.random.default_rng(0))
    np.testing.assert_array_equal(surface["normals"], snapped["normals"])  # same samples, surface normals
    a, b = surface["ref"].double().numpy(), snapped["ref"].double().numpy()
    assert np.abs(np.abs(b).max(axis=1) - 0.5).max() < 1e-4  # still on the box's surface
    near_corner = np.linalg.norm(a[:, None] - corners[None], axis=-1).min(axis=1) < 0.03
    at_corner = np.linalg.norm(b[:, None] - corners[None], axis=-1).min(axis=1) < 1e-3
    assert near_corner.sum() >= 5 and at_corner[near_corner].all()
    assert at_corner.mean() > 2 * near_corner.mean()  # the feature radius reaches further than 0.03
    # a sample near an edge but away from the corners moves onto the edge line (two coordinates at 0.5)
    on_edge = (np.sort(np.abs(b), axis=1)[:, 1] > 0.5 - 1e-4) & ~at_corner
    assert on_edge.sum() > 50
    zero_move = lambda d: float((torch.linalg.norm(d["x0"] - d["ref"], dim=1) < 1e-3).double().mean())  # noqa: E731
    assert zero_move(snapped) > 2 * zero_move(surface)  # F(ref) = 0 for every reference on a corner
    np.testing.assert_allclose(snapped["x0"].numpy(), corners[np.linalg.norm(
        b[:, None] - corners[None], axis=-1).argmin(axis=1)], atol=1e-6)  # x0 is still the nearest target


def test_sampling_places_them_as_training_does_and_refuses_a_point_cloud():
    cfg = load_config("tiny", ["data.reference=snapped", "model.output=ref-precond", "data.num_points=256"])
    model = api.PDTModel(cfg, build_model(cfg).eval(), build_diffusion(cfg), 0, torch.device("cpu"))
    v, f = dense_box()
    v = v * 3.0 + 1.0  # any frame: the reference points are placed in the unit box
    out = api.sample(model, Mesh(v, f), steps=2, seed=4)
    unit = out.normalization.apply(v)
    samples, normals, _ = sample_surface(unit, f, 256, np.random.default_rng(4))
    np.testing.assert_allclose(out.normalization.apply(out.reference),
                               place_references("snapped", unit, f, samples, normals), atol=1e-9)
    with pytest.raises(PdtError, match="point cloud"):
        api.sample(model, v, steps=2)
    with pytest.raises(PdtError, match="surface, medial or snapped"):
        load_config("tiny", ["data.reference=corners"])
