import numpy as np
import pytest

from pdt.config import load_config
from pdt.data.repose import parents_first, pose_transforms, reposed, reposed_variants
from pdt.data.rigged import MERGE_TOL, rigged_characters
from pdt.data.shape import Shape
from pdt.data.sources import load_shapes
from pdt.errors import PdtError
from pdt.rigging.rig import Rig

from real_data import FIXTURES


def _arm():
    """A rod along x from 0 to 0.4: the root at 0, an elbow at 0.2, a hand at 0.4; the first half of the
    vertices skinned to the root, the second half to the elbow."""
    x = np.linspace(0.0, 0.4, 21)
    v = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    w = np.zeros((21, 3))
    w[x <= 0.2, 0] = 1.0
    w[x > 0.2, 1] = 1.0
    rig = Rig(["root", "elbow", "hand"], [[0, 0, 0], [0.2, 0, 0], [0.4, 0, 0]], [-1, 0, 1], [True, True, False], w)
    return v, rig


def test_parents_first_orders_every_joint_after_its_parent():
    parents = np.array([2, 2, -1, 1, 1, 0])
    order = parents_first(parents)
    assert sorted(order) == list(range(6))
    pos = {j: i for i, j in enumerate(order)}
    assert all(p < 0 or pos[p] < pos[j] for j, p in enumerate(parents))
    with pytest.raises(PdtError):
        parents_first(np.array([1, 0, -1]))


def test_pose_transforms_turn_each_joint_about_its_rest_position_and_carry_its_children():
    _, rig = _arm()
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 degrees about z
    g = pose_transforms(rig, np.stack([np.eye(3), quarter, np.eye(3)]))
    posed = np.einsum("jab,jb->ja", g[:, :3, :3], rig.joints) + g[:, :3, 3]
    np.testing.assert_allclose(posed, [[0, 0, 0], [0.2, 0, 0], [0.2, 0.2, 0]], atol=1e-12)


def test_reposed_moves_the_skinned_vertices_rigidly_with_their_bones():
    v, rig = _arm()
    shape = Shape(v, np.array([[0, 1, 2]]), rig.joints[:2], "arm")
    out = reposed(shape, rig, np.random.default_rng(0), 60.0, MERGE_TOL)
    # the forearm's vertices keep their distances to each other and to the elbow; the upper arm is unmoved
    # (up to the one similarity transform of the renormalisation, which scales every distance alike)
    d_in = np.linalg.norm(v[:, None] - v[None], axis=-1)
    d_out = np.linalg.norm(out.vertices[:, None] - out.vertices[None], axis=-1)
    upper, fore = v[:, 0] <= 0.2, v[:, 0] > 0.2
    scale = d_out[0, 10] / d_in[0, 10]
    np.testing.assert_allclose(d_out[np.ix_(upper, upper)], scale * d_in[np.ix_(upper, upper)], atol=1e-9)
    np.testing.assert_allclose(d_out[np.ix_(fore, fore)], scale * d_in[np.ix_(fore, fore)], atol=1e-9)
    elbow = out.targets[1]
    np.testing.assert_allclose(np.linalg.norm(out.vertices[fore] - elbow, axis=1),
                               scale * np.linalg.norm(v[fore] - rig.joints[1], axis=1), atol=1e-9)
    assert not np.allclose(out.vertices, (v - v.mean(0)) * scale + out.vertices.mean(0))  # the arm did bend


def test_reposed_needs_skin_weights():
    v, rig = _arm()
    rig.weights = None
    with pytest.raises(PdtError, match="skin weights"):
        reposed(Shape(v, np.array([[0, 1, 2]]), rig.joints, "arm"), rig, np.random.default_rng(0), 15.0, MERGE_TOL)


@pytest.fixture(scope="module")
def fixture_characters():
    return rigged_characters(FIXTURES / "rigs", split="train", test_fraction=0.0)


def test_reposed_real_characters_keep_their_anatomy(fixture_characters):
    for shape, rig in fixture_characters:
        same = reposed(shape, rig, np.random.default_rng(1), 0.0, MERGE_TOL)
        np.testing.assert_allclose(same.vertices, shape.vertices, atol=1e-9)
        np.testing.assert_allclose(same.targets, shape.targets, atol=1e-9)
        a, b = reposed_variants([(shape, rig)], 2, 15.0, 0, MERGE_TOL)
        again = reposed_variants([(shape, rig)], 1, 15.0, 0, MERGE_TOL)[0]
        np.testing.assert_array_equal(a.vertices, again.vertices)  # the same seed gives the same pose
        for out in (a, b):
            assert out.vertices.shape == shape.vertices.shape and np.isfinite(out.vertices).all()
            assert np.abs(out.vertices).max() <= 0.5 + 1e-9
            assert len(out.targets) == len(shape.targets)
            assert np.array_equal(out.faces, shape.faces)
        assert np.abs(a.vertices - b.vertices).max() > 1e-3  # two variants, two poses


def test_data_repose_adds_posed_copies_of_each_rig(tmp_path):
    base = ["data.source=rigs", f"data.path={FIXTURES / 'rigs'}", "data.test_fraction=0"]
    plain = load_shapes(load_config("tiny-joints", base))
    more = load_shapes(load_config("tiny-joints", base + ["data.repose=2", "data.path_repeat=2"]))
    assert len(more) == 2 * 3 * len(plain)
    assert [s.name for s in more[:len(plain)]] == [s.name for s in plain]
    assert sum(s.name.endswith("#pose1") for s in more) == 2 * len(plain)
    with pytest.raises(PdtError, match="data.repose"):
        load_config("tiny-joints", ["data.source=characters", "data.repose=2"])
    for bad in (["data.repose=-1"], ["data.repose=1", "data.repose_angle=200"], ["data.repose=1", "data.repose_angle=nan"]):
        with pytest.raises(PdtError, match="data.repose"):
            load_config("tiny-joints", base + bad)
