"""The CLI end to end, and bad input: one clear error line, non-zero exit, no traceback, no output file."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from safetensors.torch import save_file

from pdt.geometry.io import load_points_ply

SRC = Path(__file__).parents[2] / "src"
SMALL = ["data.num_shapes=2", "data.num_points=64", "model.width=32", "model.depth=1", "model.heads=4",
         "model.pvcnn_channels=[8]", "model.pvcnn_resolutions=[4]", "train.batch_size=2", "train.steps=2"]


def pdt(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="2")
    return subprocess.run([sys.executable, "-m", "pdt.cli", *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=600)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    r = pdt("train", "tiny", "--out", out, "--quiet", *[a for s in SMALL for a in ("--set", s)])
    assert r.returncode == 0, r.stderr
    assert "checkpoint:" in r.stdout
    return out / "checkpoint.safetensors"


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("mesh") / "box.obj"
    m = trimesh.creation.box(extents=(30.0, 10.0, 20.0))
    m.apply_translation((100.0, -5.0, 7.0))  # far from the unit box: outputs must come back here
    m.export(p)
    return p


def assert_clean_error(r, out: Path | None, needle: str):
    assert r.returncode == 1, (r.returncode, r.stderr)
    lines = [s for s in r.stderr.strip().splitlines() if s.strip()]
    assert len(lines) == 1 and lines[0].startswith("pdt: error:"), r.stderr
    assert "Traceback" not in r.stderr and needle in lines[0], lines
    if out is not None:
        assert not out.exists() or not any(out.iterdir()), list(out.iterdir())


@pytest.mark.parametrize("verb", [[], ["train"], ["sample"], ["demo"]])
def test_help(verb):
    r = pdt(*verb, "--help")
    assert r.returncode == 0 and "usage: pdt" in r.stdout


def test_sample_end_to_end(ckpt, mesh_file, tmp_path):
    out = tmp_path / "out"
    r = pdt("sample", mesh_file, "--checkpoint", ckpt, "-o", out, "--steps", "20", "--trajectory", "--min-cluster", "1",
            "--trajectory-every", "5", "--quiet")
    assert r.returncode == 0, r.stderr
    pts, extra = load_points_ply(out / "points.ply")
    assert pts.shape == (64, 3) and {"ref_x", "ref_y", "ref_z", "cluster"} <= set(extra)
    ref = np.stack([extra["ref_x"], extra["ref_y"], extra["ref_z"]], 1)
    lo, hi = np.array([85.0, -10.0, -3.0]), np.array([115.0, 0.0, 17.0])
    assert np.all(ref >= lo - 1e-3) and np.all(ref <= hi + 1e-3), "reference points in the input's frame"
    structure, sx = load_points_ply(out / "structure.ply")
    doc = json.loads((out / "structure.json").read_text())
    assert np.allclose(structure, np.reshape(doc["structure"], (-1, 3)), atol=1e-3)
    assert sx["size"].sum() == (extra["cluster"] >= 0).sum() and len(doc["cluster_sizes"]) == len(structure)
    z = np.load(out / "trajectory.npz")
    assert z["x"].shape[1:] == (64, 3) and z["t"][0] == 1000 and z["t"][-1] == 0
    assert np.allclose(z["x"][-1], pts, atol=1e-3)


def test_sample_point_cloud_input(ckpt, tmp_path):
    cloud = tmp_path / "cloud.xyz"
    np.savetxt(cloud, np.random.default_rng(0).uniform(-1, 1, (300, 3)))
    r = pdt("sample", cloud, "--checkpoint", ckpt, "-o", tmp_path / "o", "--steps", "5", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "SGA" in r.stderr and "point cloud" in r.stderr
    assert (tmp_path / "o" / "structure.ply").exists()


def _bad_inputs(tmp: Path) -> dict[str, tuple[Path, str]]:
    (tmp / "empty.obj").write_text("")
    (tmp / "garbage.ply").write_bytes(b"\x00\x01not a ply at all\xff" * 10)
    (tmp / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    (tmp / "noverts.obj").write_text("# nothing here\n")
    return {"missing": (tmp / "missing.obj", "not found"), "empty": (tmp / "empty.obj", "empty"),
            "garbage": (tmp / "garbage.ply", "garbage.ply"), "nan": (tmp / "nan.obj", "finite"),
            "noverts": (tmp / "noverts.obj", "noverts.obj")}


@pytest.mark.parametrize("case", ["missing", "empty", "garbage", "nan", "noverts"])
def test_bad_mesh_input(ckpt, tmp_path, case):
    path, needle = _bad_inputs(tmp_path)[case]
    out = tmp_path / "out"
    r = pdt("sample", path, "--checkpoint", ckpt, "-o", out, "--steps", "3", "--quiet")
    assert_clean_error(r, out, needle)


def test_bad_checkpoints(ckpt, mesh_file, tmp_path):
    data = ckpt.read_bytes()
    truncated = tmp_path / "truncated.safetensors"
    truncated.write_bytes(data[: len(data) // 2])
    foreign = tmp_path / "foreign.safetensors"
    import torch

    save_file({"w": torch.zeros(3)}, foreign)
    other = tmp_path / "other.safetensors"  # weights of one model, config of another preset
    header_len = int.from_bytes(data[:8], "little")
    header = json.loads(data[8:8 + header_len])
    meta = header["__metadata__"]
    cfg = json.loads(meta["config"])
    cfg["model"]["width"], cfg["preset"] = 64, "paper-joints"
    meta["config"] = json.dumps(cfg)
    new_header = json.dumps(header).encode()
    new_header += b" " * (-len(new_header) % 8)
    other.write_bytes(len(new_header).to_bytes(8, "little") + new_header + data[8 + header_len:])
    cases = [(tmp_path / "none.safetensors", "not found"), (truncated, "truncated or corrupt"),
             (foreign, "not a pdt checkpoint"), (other, "do not match the model of preset 'paper-joints'")]
    for path, needle in cases:
        out = tmp_path / f"out-{path.stem}"
        r = pdt("sample", mesh_file, "--checkpoint", path, "-o", out, "--steps", "3", "--quiet")
        assert_clean_error(r, out, needle)


def test_bad_train_arguments(tmp_path):
    assert_clean_error(pdt("train", "nope", "--out", tmp_path / "a"), None, "no preset or config file")
    assert_clean_error(pdt("train", "tiny", "--set", "train.steps=-1", "--out", tmp_path / "b"), None,
                       "train.steps must be >= 1")
    assert_clean_error(pdt("train", "tiny", "--resume", "--out", tmp_path / "c"), None, "no checkpoint")
