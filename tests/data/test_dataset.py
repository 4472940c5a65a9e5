import numpy as np
import pytest
import torch

from pdt.data.dataset import ShapeDataset, cached_shapes
from pdt.data.procedural import procedural_shapes
from pdt.errors import PdtError
from pdt.geometry.proximity import SurfaceQuery


@pytest.fixture(scope="module")
def shapes():
    return procedural_shapes(5, seed=0)


def _nearest(ref, targets):
    return targets[np.argmin(((ref[:, None] - targets[None]) ** 2).sum(-1), axis=1)]


def test_items(shapes):
    ds = ShapeDataset(shapes, num_points=256, length=12)
    assert len(ds) == 12
    for i in (0, 7):
        item = ds[i]
        assert set(item) == {"ref", "x0", "normals"}
        for v in item.values():
            assert v.dtype == torch.float32 and v.shape == (256, 3)
        shape = shapes[i % 5]
        ref = item["ref"].double().numpy()
        _, sq, _ = SurfaceQuery(shape.vertices, shape.faces).closest(ref)
        assert sq.max() < 1e-12  # on the surface
        np.testing.assert_allclose(item["x0"].numpy(), _nearest(ref, shape.targets), atol=1e-6)
        np.testing.assert_allclose(item["normals"].norm(dim=1).numpy(), 1.0, atol=1e-6)


def test_fresh_points_and_determinism(shapes):
    a = ShapeDataset(shapes, num_points=64, seed=3)
    first, second = a[0]["ref"], a[0]["ref"]
    assert not torch.equal(first, second)
    b = ShapeDataset(shapes, num_points=64, seed=3)
    assert torch.equal(b[0]["ref"], first) and torch.equal(b[0]["ref"], second)
    c = ShapeDataset(shapes, num_points=64, seed=4)
    assert not torch.equal(c[0]["ref"], first)
    # through a single-process DataLoader too
    run = [torch.cat([bt["ref"] for bt in torch.utils.data.DataLoader(ShapeDataset(shapes, 32, seed=1), batch_size=2)]) for _ in range(2)]
    assert torch.equal(run[0], run[1])


def test_augmentation_keeps_pairs_consistent(shapes):
    ds = ShapeDataset(shapes, num_points=512, seed=0, rotate_up=True, scale_range=(0.6, 1.4), length=20)
    heights = set()
    for i in range(20):
        item = ds[i]
        ref, x0 = item["ref"].double().numpy(), item["x0"].numpy()
        assert np.abs(ref).max() <= 0.5 + 1e-6 and np.abs(x0).max() <= 0.5 + 1e-6
        # x0 are targets of the *augmented* shape: every x0 is one of few distinct points, the
        # nearest of them to ref, and the distinct x0 set is congruent-ish to the targets count
        distinct = np.unique(x0, axis=0)
        assert len(distinct) <= len(shapes[i % 5].targets)
        np.testing.assert_allclose(x0, _nearest(ref, distinct), atol=1e-6)
        heights.add(round(float(np.ptp(ref[:, 1])), 4))
    assert len(heights) > 5  # scales vary between draws


def test_bad_arguments(shapes):
    with pytest.raises(PdtError):
        ShapeDataset([], 10)
    with pytest.raises(PdtError):
        ShapeDataset(shapes, 0)
    with pytest.raises(PdtError):
        ShapeDataset(shapes, 10, scale_range=(2.0, 1.0))


def test_cache_round_trip(tmp_path, shapes):
    path = tmp_path / "shapes.npz"
    calls = []

    def build():
        calls.append(1)
        return shapes

    first = cached_shapes(path, build)
    again = cached_shapes(path, build)
    assert len(calls) == 1 and path.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["shapes.npz"]
    assert len(again) == len(shapes)
    for x, y in zip(again, shapes):
        assert x.name == y.name
        np.testing.assert_array_equal(x.vertices, y.vertices)
        np.testing.assert_array_equal(x.faces, y.faces)
        np.testing.assert_array_equal(x.targets, y.targets)
    assert first is shapes
    with np.load(path, allow_pickle=False) as z:  # no pickled objects inside
        assert {"vertices", "faces", "targets", "names"} <= set(z.files)


def test_corrupt_cache(tmp_path):
    path = tmp_path / "bad.npz"
    path.write_bytes(b"not a zip")
    with pytest.raises(PdtError, match="delete it"):
        cached_shapes(path, lambda: [])


def _signed_volume(v, f):
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_stretch_and_mirror_move_the_mesh_and_its_joints_together():
    """data.stretch / data.mirror: the targets follow the mesh through the same affine map, a mirror
    reverses the faces (normals stay outward, which the medial references rely on), and both vary."""
    from pdt.data.characters import characters

    shape = characters(1, 5)[0][0]
    ds = ShapeDataset([shape], 256, stretch=0.3, mirror=True, rotate_up=True)
    homog = np.c_[shape.vertices, np.ones(len(shape.vertices))]
    vol = _signed_volume(shape.vertices, shape.faces)
    mirrored, ratios = 0, set()
    for k in range(16):
        v, t, f = ds._augment(shape, np.random.default_rng(k))
        a = np.linalg.lstsq(homog, v, rcond=None)[0]  # the affine map the mesh went through
        np.testing.assert_allclose(homog @ a, v, atol=1e-9)
        np.testing.assert_allclose(np.c_[shape.targets, np.ones(len(shape.targets))] @ a, t, atol=1e-9)
        flip = np.linalg.det(a[:3]) < 0
        mirrored += flip
        assert np.array_equal(f, shape.faces[:, ::-1] if flip else shape.faces)
        assert np.sign(_signed_volume(v, f)) == np.sign(vol) != 0
        assert np.abs(v).max() <= 0.5 + 1e-9
        ratios.add(round(float(np.ptp(v[:, 1]) / np.ptp(v, axis=0).max()), 3))
    assert 0 < mirrored < 16 and len(ratios) > 8
    with pytest.raises(PdtError):
        ShapeDataset([shape], 16, stretch=-0.1)


def test_stretch_changes_the_draws_of_a_seeded_dataset(shapes):
    a = ShapeDataset(shapes, num_points=64, seed=2, rotate_up=True)
    c = ShapeDataset(shapes, num_points=64, seed=2, rotate_up=True, stretch=0.2)
    assert not torch.equal(a[1]["ref"], c[1]["ref"])
