"""Feature lines end to end: a learning test on procedural garments, `pdt lines` (OBJ, PLY, JSON),
bad inputs, and `pdt evaluate lines` on the shipped garments with the density test."""

import numpy as np
import pytest
import torch

from pdt import api
from pdt.cli import main
from pdt.evaluation.line_metrics import line_metrics
from pdt.geometry.io import Mesh, save_mesh
from pdt.lines.polyline_io import read_polylines
from pdt.models.denoiser import Denoiser

from real_data import garment_roots, write_procedural_garments


def scores(model, shape, sga, seed=0):
    res = api.sample(model, Mesh(shape.vertices, shape.faces), sga=sga, seed=seed)
    return line_metrics(res.points, shape.targets)


def test_learns_feature_lines_of_training_garments(trained_lines):
    """Without SGA an untrained network puts no point near a line; with surface SGA alone far points
    snap to the garment's rims (precision ~0.85 untrained), so that bar is on recall and CD, relative
    to the untrained control."""
    _, model, shapes = trained_lines
    torch.manual_seed(0)
    untrained = api.PDTModel(model.config, Denoiser(model.config.model).eval(), model.diffusion, 0, model.device)
    f_plain, guided, control = [], [], []
    for i, shape in enumerate(shapes):
        m = scores(model, shape, "none", i)
        g = scores(model, shape, "surface", i)
        u = scores(untrained, shape, "surface", i)
        u0 = scores(untrained, shape, "none", i)
        print(f"{shape.name} step {model.step}: no SGA F@0.02 {m['F@0.02']:.2f}; SGA R@0.02 {g['recall@0.02']:.2f} "
              f"CD {g['CD']:.4f}; untrained + SGA R@0.02 {u['recall@0.02']:.2f} CD {u['CD']:.4f}; "
              f"untrained F@0.02 {u0['F@0.02']:.2f}")
        assert m["F@0.02"] >= 0.45, m
        assert u0["F@0.02"] < 0.05, u0
        f_plain.append(m["F@0.02"])
        guided.append((g["recall@0.02"], g["CD"]))
        control.append((u["recall@0.02"], u["CD"]))
    guided, control = np.array(guided), np.array(control)
    assert np.mean(f_plain) >= 0.6, f_plain
    assert guided[:, 0].mean() >= 0.6 and guided[:, 0].mean() >= control[:, 0].mean() + 0.3, (guided, control)
    assert guided[:, 1].mean() <= 0.5 * control[:, 1].mean(), (guided, control)


@pytest.fixture(scope="module")
def garment_file(tmp_path_factory, trained_lines):
    shape = trained_lines[2][1]
    path = tmp_path_factory.mktemp("garment") / "trousers.obj"
    save_mesh(path, Mesh(shape.vertices * 170.0, shape.faces))  # centimetres
    return path, shape


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".json"])
def test_cli_lines(tmp_path, trained_lines, garment_file, suffix, capsys):
    path, shape = garment_file
    out = tmp_path / f"lines{suffix}"
    assert main(["lines", str(path), "--checkpoint", str(trained_lines[0]), "-o", str(out), "--quiet"]) == 0
    lines = read_polylines(out)
    assert len(lines) >= 2
    pts = np.concatenate([pl.points for pl in lines]) / 170.0
    m = line_metrics(pts, shape.targets)
    assert m["precision@0.02"] >= 0.7, m  # the polylines follow the seams and openings
    assert (tmp_path / "lines.points.ply").is_file()
    assert "polylines" in capsys.readouterr().out


@pytest.mark.parametrize("bad", ["point-cloud", "faceless", "nan", "suffix", "checkpoint"])
def test_cli_lines_bad_input(tmp_path, trained_lines, garment_file, bad, capsys):
    path, _ = garment_file
    out = tmp_path / "o.obj"
    args = ["lines", str(path), "--checkpoint", str(trained_lines[0]), "-o", str(out), "--quiet"]
    if bad == "point-cloud":  # PDT runs without SGA; too few of its points land on lines: still a clean result
        np.save(tmp_path / "p.npy", np.random.default_rng(0).normal(size=(5, 3)))
        args[2:4] = ["--points-file", str(tmp_path / "p.npy")]
        args[1] = str(tmp_path / "p.npy")
    elif bad == "faceless":
        (tmp_path / "f.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
        args[1] = str(tmp_path / "f.obj")
        args[2:4] = ["--points-file", str(tmp_path / "missing.npy")]
    elif bad == "nan":
        np.save(tmp_path / "n.npy", np.full((4, 3), np.nan))
        args[2:4] = ["--points-file", str(tmp_path / "n.npy")]
    elif bad == "suffix":
        args[5] = str(tmp_path / "o.stl")
    else:
        (tmp_path / "c.safetensors").write_bytes(b"not a checkpoint")
        args[3] = str(tmp_path / "c.safetensors")
    code = main(args)
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("note: ")]
    if bad == "point-cloud":
        assert code == 0 or (code == 1 and len(err) == 1)
        return
    assert code == 1 and len(err) == 1 and err[0].startswith("pdt: error:"), err
    assert not out.exists()


@pytest.mark.parametrize("garments", garment_roots())
def test_cli_evaluate_lines_density(tmp_path, trained_lines, garments):
    if garments is None:  # every clone: procedural garments in the shared garments' layout
        garments = write_procedural_garments(tmp_path / "garments")
    report = tmp_path / "lines.md"
    assert main(["evaluate", "lines", "--data", str(garments), "--checkpoint", str(trained_lines[0]),
                 "--points", "512", "1024", "--limit", "1", "--steps", "100", "-o", str(report), "--quiet"]) == 0
    text = report.read_text()
    for row in ("| pdt@512 |", "| pdt@1024 |", "| sharp |"):
        assert row in text
    assert "F@0.01" in text


def test_density_filter_drops_stranded_points():
    from pdt.lines.app import density_filter

    rng = np.random.default_rng(0)
    line = np.stack([np.linspace(-0.4, 0.4, 400), np.zeros(400), np.zeros(400)], 1)
    stray = rng.uniform(-0.5, 0.5, (20, 3)) + [0, 0.2, 0]
    kept = density_filter(np.vstack([line, stray]), 0.01, 2)
    assert len(kept) == 400 and np.allclose(kept, line)
    assert len(density_filter(np.vstack([line, stray]), 0.01, 0)) == 420  # 0: off
