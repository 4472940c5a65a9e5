"""Medial reference points (data.reference=medial): inside the body, near a tube's axis, invariant to
the winding and to similarity transforms, used alike by training and sampling."""

import numpy as np
import pytest
import trimesh

from pdt.config import load_config
from pdt.data.characters import character_shapes
from pdt.data.dataset import ShapeDataset
from pdt.errors import PdtError
from pdt.geometry.medial import medial_points
from pdt.geometry.proximity import SurfaceQuery
from pdt.geometry.sampling import sample_surface


@pytest.fixture(scope="module")
def tube():
    m = trimesh.creation.cylinder(radius=0.1, height=0.8, sections=48)
    p, n, _ = sample_surface(m.vertices, m.faces, 1500, np.random.default_rng(0))
    return m, p, n


def test_tube_points_go_to_its_axis(tube):
    m, p, n = tube
    q, moved = medial_points(m.vertices, m.faces, p, n)
    assert moved.all()
    side = np.abs(p[:, 2]) < 0.3  # on the side wall, away from the caps
    assert side.sum() > 500
    assert np.linalg.norm(q[side, :2], axis=1).max() < 0.01  # the radius is 0.1
    assert SurfaceQuery(m.vertices, m.faces).inside(q).all()


def test_inside_out_winding_and_similarity_give_the_same_points(tube):
    m, p, n = tube
    q, _ = medial_points(m.vertices, m.faces, p, n)
    q_flipped, moved = medial_points(m.vertices, m.faces[:, ::-1], p, -n)
    assert moved.all()
    np.testing.assert_allclose(q_flipped, q, atol=1e-5)
    a = 0.7
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    t = np.array([0.2, -0.1, 0.3])
    q_moved, _ = medial_points(2.0 * m.vertices @ rot.T + t, m.faces, 2.0 * p @ rot.T + t, n @ rot.T)
    np.testing.assert_allclose(q_moved, 2.0 * q @ rot.T + t, atol=1e-4)


def test_an_open_sheet_keeps_its_surface_points():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    p, n, _ = sample_surface(v, f, 50, np.random.default_rng(1))
    q, moved = medial_points(v, f, p, n)
    assert not moved.any()
    np.testing.assert_array_equal(q, p)
    with pytest.raises(PdtError):
        medial_points(v, np.zeros((0, 3), dtype=int), p, n)


def test_dataset_medial_references_are_inside_and_closer_to_the_joints():
    shapes = character_shapes(3, seed=5)
    surface = ShapeDataset(shapes, 512, reference="surface")
    medial = ShapeDataset(shapes, 512, reference="medial")
    for i, shape in enumerate(shapes):
        a = surface.draw(i, np.random.default_rng(i))
        b = medial.draw(i, np.random.default_rng(i))
        np.testing.assert_array_equal(a["normals"], b["normals"])  # same samples, surface normals kept
        ref = b["ref"].double().numpy()
        assert SurfaceQuery(shape.vertices, shape.faces).inside(ref).mean() > 0.95
        move_surface = np.linalg.norm(a["x0"] - a["ref"], axis=1).mean()
        move_medial = np.linalg.norm(b["x0"] - b["ref"], axis=1).mean()
        assert move_medial < 0.8 * move_surface
        # x0 is still each reference point's nearest joint
        d = ((ref[:, None] - shape.targets[None]) ** 2).sum(-1)
        np.testing.assert_allclose(b["x0"].numpy(), shape.targets[d.argmin(1)], atol=1e-6)
    with pytest.raises(PdtError):
        ShapeDataset(shapes, 8, reference="axis")


def test_config_names_the_reference():
    assert load_config("tiny-joints", ["data.reference=medial"]).data.reference == "medial"
    with pytest.raises(PdtError):
        load_config("tiny-joints", ["data.reference=skeleton"])


def test_sampling_uses_medial_references_and_refuses_a_point_cloud():
    from pdt import api
    from pdt.training import build_diffusion, build_model

    cfg = load_config("tiny-joints", ["data.reference=medial", "model.output=ref-precond", "data.num_points=256"])
    model = api.PDTModel(cfg, build_model(cfg).eval(), build_diffusion(cfg), 0, __import__("torch").device("cpu"))
    shape = character_shapes(1, seed=9)[0]
    from pdt.geometry.io import Mesh

    out = api.sample(model, Mesh(shape.vertices, shape.faces), steps=2, seed=0)
    ref_unit = out.normalization.apply(out.reference)
    verts_unit = out.normalization.apply(shape.vertices)
    assert SurfaceQuery(verts_unit, shape.faces).inside(ref_unit).mean() > 0.95  # not on the surface
    with pytest.raises(PdtError, match="point cloud"):
        api.sample(model, shape.vertices, steps=2)
