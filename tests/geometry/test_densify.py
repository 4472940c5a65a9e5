"""Densifying artist meshes into scan-like inputs."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from pdt.data.artist import load_artist_mesh
from pdt.errors import PdtError
from pdt.geometry.densify import densify
from pdt.geometry.proximity import SurfaceQuery
from pdt.geometry.sampling import sample_surface
from real_data import FIXTURES


def _check_valid(v, f):
    assert v.ndim == 2 and v.shape[1] == 3 and np.isfinite(v).all()
    assert f.ndim == 2 and f.shape[1] == 3 and f.dtype == np.int64
    assert f.min() == 0 and f.max() == len(v) - 1 and len(np.unique(f)) == len(v)  # all used
    assert ((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])).all()


def _distances(src_v, src_f, v, f, n=4000):
    """Largest distance of output vertices to the source surface, and of source surface
    samples to the output surface."""
    to_src = np.sqrt(SurfaceQuery(src_v, src_f).closest(v)[1].max())
    samples, _, _ = sample_surface(src_v, src_f, n, np.random.default_rng(0))
    to_out = np.sqrt(SurfaceQuery(v, f).closest(samples)[1].max())
    return to_src, to_out


def _kept(src_v, v, extent):
    """Share of source vertices with an output vertex within 1e-4 x extent."""
    return float(np.mean(cKDTree(v).query(src_v)[0] < 1e-4 * extent))


@pytest.mark.parametrize("resolution", [64, 128])
def test_winding_cube(resolution):
    cube = trimesh.creation.box(extents=(2.0, 1.0, 1.0))
    v, f = densify(cube.vertices, cube.faces, resolution=resolution)
    _check_valid(v, f)
    assert len(v) > 1000 * len(cube.vertices) * (resolution / 128) ** 2
    h = 2.0 / resolution
    to_src, to_out = _distances(cube.vertices, cube.faces, v, f)
    assert to_src < 0.5 * h and to_out < 1.0 * h  # only the sharp edges are rounded
    assert trimesh.Trimesh(v, f, process=False).is_watertight
    assert _kept(cube.vertices, v, 2.0) < 0.05


def test_subdivide_keeps_surface_and_vertices():
    cube = trimesh.creation.box()
    v, f = densify(cube.vertices, cube.faces, resolution=16, method="subdivide")
    _check_valid(v, f)
    edges = v[f[:, [1, 2, 0]]] - v[f]
    assert np.linalg.norm(edges, axis=2).max() <= 1 / 16 + 1e-12
    assert SurfaceQuery(cube.vertices, cube.faces).closest(v)[1].max() < 1e-24
    tm = trimesh.Trimesh(v, f, process=False)
    assert tm.is_watertight and tm.area == pytest.approx(6.0) and tm.volume == pytest.approx(1.0)
    assert _kept(cube.vertices, v, 1.0) == 1.0  # by design: not for evaluation


def test_winding_shipped_mesh():
    # Kenney's CC0 castle door, committed under tests/fixtures (the same file as ../shared/data/lowpoly's)
    shape = load_artist_mesh(FIXTURES / "lowpoly" / "kenney" / "Castle_Kit_1.0" / "door.glb")  # unit box, 114 vertices
    v, f = densify(shape.vertices, shape.faces, resolution=64)
    _check_valid(v, f)
    assert len(v) > 20 * len(shape.vertices)
    to_src, to_out = _distances(shape.vertices, shape.faces, v, f)
    h = 1.0 / 64
    assert to_src < 0.5 * h and to_out < 1.0 * h
    assert _kept(shape.vertices, v, 1.0) < 0.05
    # shell: thin parts survive, offset by about the shell width
    vs, fs = densify(shape.vertices, shape.faces, resolution=64, shell=1.0)
    _check_valid(vs, fs)
    assert SurfaceQuery(shape.vertices, shape.faces).closest(vs)[1].max() ** 0.5 < 1.5 * h


def test_open_sheet_needs_shell():
    sheet_v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    sheet_f = np.array([[0, 1, 2], [0, 2, 3]])
    with pytest.raises(PdtError, match="no triangles"):
        densify(sheet_v, sheet_f, resolution=32)
    v, f = densify(sheet_v, sheet_f, resolution=32, shell=1.0)
    _check_valid(v, f)
    assert np.abs(v[:, 2]).max() < 2.0 / 32


def test_bad_input():
    cube = trimesh.creation.box()
    with pytest.raises(PdtError, match="unknown method"):
        densify(cube.vertices, cube.faces, method="magic")
    with pytest.raises(PdtError, match="zero extent"):
        densify(np.zeros((3, 3)), np.array([[0, 1, 2]]))
    with pytest.raises(PdtError, match="out of range"):
        densify(cube.vertices, cube.faces + 100)


def test_winding_output_faces_outward():
    import trimesh as _tm

    box = _tm.creation.box()
    v, f = densify(np.asarray(box.vertices), np.asarray(box.faces), resolution=24)
    out = _tm.Trimesh(v, f, process=False)
    assert out.is_watertight and out.volume > 0.9, out.volume
    # densifying a densified mesh works (the voxel-remesh baseline does this)
    v2, f2 = densify(v, f, resolution=16)
    assert _tm.Trimesh(v2, f2, process=False).volume > 0.8
