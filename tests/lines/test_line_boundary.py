"""The mesh's own boundaries in `pdt lines` (pdt.lines.boundary, sample.line_boundary): exact
openings as polylines, the network's points near them replaced, `--no-boundary` for the network
alone, and the `boundary` / `pdt-net` rows of `pdt evaluate lines`."""

import numpy as np
import pytest
import trimesh

from pdt import api
from pdt.cli import main
from pdt.data.procedural_garments import random_garment_mesh
from pdt.evaluation.line_metrics import line_metrics
from pdt.geometry.io import Mesh
from pdt.lines.boundary import boundary_chains, merge_boundary, resample_chain
from pdt.lines.polyline_io import read_polylines


@pytest.fixture(scope="module")
def skirt():
    return random_garment_mesh(np.random.default_rng(3), "skirt")


def test_boundary_chains_are_the_openings(skirt):
    """A skirt has two openings (waist and hem): two closed chains of mesh vertices, every vertex on
    the garment's known lines; a closed sphere has none."""
    chains = boundary_chains(skirt.vertices, skirt.faces)
    assert len(chains) == 2
    lines = np.concatenate([pl for pl in skirt.polylines()])
    for c in chains:
        assert np.array_equal(c[0], c[-1]) and len(c) > 10  # closed
        assert np.abs(c[:, None, :] - lines[None]).sum(-1).min(1).max() < 1e-9  # on the known lines
    sphere = trimesh.creation.icosphere(2)
    assert boundary_chains(sphere.vertices, sphere.faces) == []
    # the vertices a UV seam duplicates are welded first: a sphere split along a seam has no boundary
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    dup = np.vstack([v, v[f[:40].ravel()]])
    f2 = f.copy()
    f2[:40] = len(v) + np.arange(120).reshape(40, 3)
    assert boundary_chains(dup, f2) == []


def test_resample_chain_is_uniform():
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0]], dtype=float)
    s = resample_chain(square, 0.1)
    assert len(s) == 40  # closed: the repeated end once
    gaps = np.linalg.norm(np.diff(np.vstack([s, s[:1]]), axis=0), axis=1)
    assert np.allclose(gaps[gaps > 0.09], 0.1) and gaps.min() > 0.07  # corners cut a little
    open_line = resample_chain(square[:2], 0.3)
    assert np.allclose(open_line[[0, -1]], square[:2]) and len(open_line) == 5


def test_merge_boundary_replaces_the_points_near_an_opening():
    ring = np.stack([np.cos(t := np.linspace(0, 2 * np.pi, 200)), np.sin(t), np.zeros(200)], 1) * 0.4
    ring[-1] = ring[0]
    near = ring[:-1] * 1.004  # within 0.005 of the ring
    far = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, -0.2]])
    seams, samples = merge_boundary(np.vstack([near, far]), [ring], 0.01)
    assert np.allclose(seams, far)
    assert len(samples) == pytest.approx(2 * np.pi * 0.4 / 0.01, abs=2)
    same, none = merge_boundary(far, [], 0.01)
    assert same is far and none.shape == (0, 3)


def test_extract_lines_takes_the_openings_from_the_mesh(trained_lines, skirt):
    """Default: the last polylines are the skirt's two openings, exactly on its vertices, and the
    line points score better than the network's points alone (same sample, `network_points`);
    boundary=False gives the network's points alone."""
    _, model, _ = trained_lines
    mesh = Mesh(skirt.vertices, skirt.faces)
    edges = skirt.line_edges()
    rng = np.random.default_rng(0)
    from pdt.data.garments import sample_segments

    truth = sample_segments(skirt.vertices[edges[:, 0]], skirt.vertices[edges[:, 1]], 4096, rng)
    res = api.extract_lines(model, mesh, num_points=1024, steps=50)
    assert res.boundary_polylines == 2
    for pl in res.polylines[-2:]:
        assert pl.closed
        assert np.abs(pl.points[:, None, :] - skirt.vertices[None]).sum(-1).min(1).max() < 1e-9
    with_b = line_metrics(res.points, truth)
    net = line_metrics(res.network_points, truth)
    assert with_b["F@0.01"] > net["F@0.01"] and with_b["recall@0.01"] > net["recall@0.01"], (with_b, net)
    plain = api.extract_lines(model, mesh, num_points=1024, steps=50, boundary=False)
    assert plain.boundary_polylines == 0 and np.array_equal(plain.points, plain.network_points)
    assert np.array_equal(plain.network_points, res.network_points)  # the same sample


def test_cli_lines_no_boundary(tmp_path, trained_lines, skirt, capsys):
    path = tmp_path / "skirt.obj"
    trimesh.Trimesh(skirt.vertices, skirt.faces, process=False).export(path)
    out, plain = tmp_path / "l.obj", tmp_path / "plain.obj"
    args = ["lines", str(path), "--checkpoint", str(trained_lines[0]), "--points", "1024", "--steps", "50", "--quiet"]
    assert main(args + ["-o", str(out)]) == 0
    assert "2 of them the mesh's own boundaries" in capsys.readouterr().out
    assert main(args + ["-o", str(plain), "--no-boundary"]) == 0
    assert "0 of them the mesh's own boundaries" in capsys.readouterr().out

    def on_vertices(path):  # polylines made of mesh vertices only: the exact openings
        return sum(np.abs(pl.points[:, None, :] - skirt.vertices[None]).sum(-1).min(1).max() < 1e-5
                   for pl in read_polylines(path))

    assert on_vertices(out) == 2 and on_vertices(plain) == 0


def test_cli_evaluate_lines_procedural_rows(tmp_path, trained_lines, capsys):
    report = tmp_path / "val.md"
    assert main(["evaluate", "lines", "--procedural", "1", "--checkpoint", str(trained_lines[0]), "--points", "512",
                 "--steps", "50", "--baseline", "sharp", "--baseline", "boundary", "-o", str(report), "--quiet"]) == 0
    text = report.read_text()
    for row in ("| pdt@512 |", "| pdt-net@512 |", "| sharp |", "| boundary |"):
        assert row in text
    assert "1 procedural garments of seed 2001" in text
    capsys.readouterr()
    for bad in (["--procedural", "1", "--procedural-seed", "0"], []):
        assert main(["evaluate", "lines", *bad, "--checkpoint", str(trained_lines[0]), "-o",
                     str(tmp_path / "x.md"), "--quiet"]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("pdt: error:"), err
    assert not (tmp_path / "x.md").exists()
