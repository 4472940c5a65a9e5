"""Trainer: checkpoint round trip, exact resume, DDP on two CPU processes, logs."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from pdt import api
from pdt.checkpoint import load_checkpoint
from pdt.config import load_config
from pdt.data.procedural import procedural_shapes
from pdt.geometry.io import Mesh
from pdt.errors import PdtError
from pdt.training import Trainer

SMALL = ["data.num_shapes=4", "data.num_points=64", "model.width=32", "model.depth=2", "model.heads=4",
         "model.pvcnn_channels=[8,8]", "model.pvcnn_resolutions=[6,4]", "train.batch_size=2", "train.log_every=2",
         "train.warmup_steps=3"]


def _params(module):
    return {k: v.clone() for k, v in module.state_dict().items()}


def test_exact_resume(tmp_path):
    cfg = load_config("tiny", SMALL + ["train.steps=6"])
    full = Trainer(cfg, tmp_path / "full", progress=False)
    full.fit()
    part = Trainer(load_config("tiny", SMALL + ["train.steps=3"]), tmp_path / "part", progress=False)
    part.fit()
    resumed = Trainer(cfg, tmp_path / "part", resume=True, progress=False)
    assert resumed.step == 3
    resumed.fit()
    assert resumed.step == 6
    a, b = _params(full.model), _params(resumed.model)
    assert all(torch.equal(a[k], b[k]) for k in a), "N + resume + M steps == N + M steps"
    ea, eb = _params(full.ema), _params(resumed.ema)
    assert all(torch.equal(ea[k], eb[k]) for k in ea)
    init = _params(Trainer(cfg, tmp_path / "fresh", progress=False).model)
    assert any(not torch.equal(a[k], init[k]) for k in a), "training changed the weights"
    lines = [json.loads(s) for s in (tmp_path / "full" / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in lines] == [2, 4, 6] and all(r["loss"] > 0 and r["points_per_s"] > 0 for r in lines)


def test_lr_warmup_and_decay(tmp_path):
    """Linear warm-up over 3 steps, constant, then a linear cool-down over the last 4 of 10 steps."""
    cfg = load_config("tiny", SMALL + ["train.steps=10", "train.decay_steps=4", "train.lr=1e-3", "train.log_every=1"])
    t = Trainer(cfg, tmp_path, progress=False)
    want = [1 / 3, 2 / 3, 1, 1, 1, 1, 1, 3 / 4, 2 / 4, 1 / 4]
    assert [t.lr_at(s) for s in range(10)] == pytest.approx([1e-3 * f for f in want])
    t.fit()
    logged = [json.loads(s)["lr"] for s in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert logged == pytest.approx([1e-3 * f for f in want]), "the optimiser ran the scheduled LR"
    assert t.opt.param_groups[0]["lr"] == pytest.approx(1e-3 / 4)
    with pytest.raises(PdtError, match="decay_steps"):
        load_config("tiny", ["train.steps=10", "train.decay_steps=11"])


@pytest.mark.parametrize("output", ["eps", "ref-precond"])
def test_checkpoint_round_trip(tmp_path, output):
    cfg = load_config("tiny", SMALL + ["train.steps=2", f"model.output={output}"])
    t = Trainer(cfg, tmp_path, progress=False)
    path = t.fit()
    c2, tensors, state = load_checkpoint(path)
    assert c2 == cfg and state["step"] == 2
    model = api.load(path, weights="model")
    assert all(torch.equal(v, t.model.state_dict()[k]) for k, v in model.denoiser.state_dict().items())
    ema = api.load(path)
    assert all(torch.equal(v, t.ema.state_dict()[k]) for k, v in ema.denoiser.state_dict().items())
    assert model.config == cfg and ema.step == 2
    # the reloaded network computes what the trained one does
    ref = torch.rand(1, 64, 3) - 0.5
    nrm = torch.nn.functional.normalize(torch.randn(1, 64, 3), dim=-1)
    x_t, tt = torch.randn(1, 64, 3), torch.tensor([500])
    with torch.no_grad():
        assert torch.allclose(model.denoiser(x_t, tt, ref=ref, normals=nrm), t.model(x_t, tt, ref=ref, normals=nrm))
    # and it samples through the public API (ref-precond needs the reference points there)
    shape = procedural_shapes(1, seed=3)[0]
    res = api.sample(ema, Mesh(shape.vertices, shape.faces), steps=4, num_points=64)
    assert res.points.shape == (64, 3) and np.isfinite(res.points).all()


def test_resume_needs_checkpoint_and_same_model(tmp_path):
    with pytest.raises(PdtError, match="no checkpoint"):
        Trainer(load_config("tiny", SMALL), tmp_path / "none", resume=True, progress=False)
    Trainer(load_config("tiny", SMALL + ["train.steps=1"]), tmp_path / "a", progress=False).fit()
    with pytest.raises(PdtError, match="another model"):
        Trainer(load_config("tiny", SMALL + ["model.width=64"]), tmp_path / "a", resume=True, progress=False)


def test_loader_workers_draw_the_same_data(tmp_path):
    a = Trainer(load_config("tiny", SMALL + ["train.steps=2"]), tmp_path / "w0", progress=False)
    a.fit()
    b = Trainer(load_config("tiny", SMALL + ["train.steps=2", "data.workers=2"]), tmp_path / "w2", progress=False)
    b.fit()
    pa, pb = _params(a.model), _params(b.model)
    assert all(torch.equal(pa[k], pb[k]) for k in pa)


def test_tensorboard_and_cache(tmp_path):
    pytest.importorskip("tensorboard")
    cfg = load_config("tiny", SMALL + ["train.steps=2", "train.tensorboard=true", f"data.cache={tmp_path / 'cache'}"])
    Trainer(cfg, tmp_path / "run", progress=False).fit()
    assert any((tmp_path / "run" / "tensorboard").iterdir())
    cached = list((tmp_path / "cache").glob("*.npz"))
    assert len(cached) == 1
    again = Trainer(cfg, tmp_path / "run2", progress=False)  # reads the cache
    assert [s.name for s in again.shapes.shapes] == [s.name for s in Trainer(
        load_config("tiny", SMALL), tmp_path / "run3", progress=False).shapes.shapes]


def test_bfloat16_training_runs(tmp_path):
    t = Trainer(load_config("tiny", SMALL + ["train.steps=3", "train.precision=bfloat16"]), tmp_path, progress=False)
    t.fit()
    assert all(torch.isfinite(p).all() for p in t.model.parameters())
    assert next(t.model.parameters()).dtype == torch.float32, "autocast keeps float32 master weights"


def test_ddp_two_processes_end_identical(tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(Path(__file__).parents[1] / "src"))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           str(Path(__file__).parent / "ddp_worker.py"), str(tmp_path)]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    a, b = load_file(tmp_path / "rank0.safetensors"), load_file(tmp_path / "rank1.safetensors")
    assert all(torch.equal(a[k], b[k]) for k in a), "gradients are averaged across ranks"
    _, ckpt, state = load_checkpoint(tmp_path / "checkpoint.safetensors")
    assert state["step"] == 3 and all(torch.equal(ckpt[f"model.{k}"], a[k]) for k in a)


def test_training_sources(tmp_path):
    from pdt.training import load_shapes

    lowpoly = Path(__file__).parent / "fixtures" / "lowpoly"  # CC0 meshes committed as fixtures (tests/fixtures/README.md)
    art = load_shapes(load_config("tiny", ["data.source=artist-procedural", "data.num_shapes=3"]))
    assert len(art) == 3 and all(len(s.targets) >= 8 for s in art)
    cfg = load_config("tiny", ["data.source=artist-procedural+meshes", "data.num_shapes=2",
                               f"data.path={lowpoly / 'kenney' / 'Castle_Kit_1.0'}", "data.split=train",
                               f"data.cache={tmp_path}", "data.max_vertices=300"])
    shapes = load_shapes(cfg)
    meshes = shapes[2:]
    assert len(meshes) >= 1 and all(len(s.targets) <= 300 for s in meshes)
    assert all(np.abs(s.vertices).max() <= 0.5 + 1e-9 for s in shapes)
    # data.path_repeat: the file shapes several times over, the generated ones once
    tripled = load_shapes(cfg.override(["data.path_repeat=3"]))
    assert len(tripled) == 2 + 3 * len(meshes)
    assert [s.name for s in tripled[2:]] == [s.name for s in meshes] * 3
    assert [s.name for s in tripled[:2]] == [s.name for s in shapes[:2]]
    with pytest.raises(PdtError, match="path_repeat"):
        cfg.override(["data.path_repeat=0"])
    t = Trainer(cfg.override(SMALL + ["train.steps=2"]), tmp_path / "run", progress=False)
    t.fit()
    with pytest.raises(PdtError, match="needs data.path"):
        load_config("tiny", ["data.source=meshes"])


def test_export_keeps_the_ema_weights_and_refuses_resume(tmp_path):
    from pdt.checkpoint import export_weights, load_checkpoint

    cfg = load_config("tiny", SMALL + ["train.steps=4"])
    src = Trainer(cfg, tmp_path / "run", progress=False).fit()
    dst = export_weights(src, tmp_path / "small.safetensors", ["sample.steps=7"])
    assert dst.stat().st_size < 0.5 * Path(src).stat().st_size
    cfg2, tensors, state = load_checkpoint(dst)
    assert state["inference_only"] and state["step"] == 4 and all(k.startswith("ema.") for k in tensors)
    assert cfg2.sample.steps == 7 and cfg2.model == cfg.model
    a, b = api.load(src), api.load(dst)
    x = torch.randn(1, 64, 3)
    ref, nrm = torch.rand(1, 64, 3) - 0.5, torch.nn.functional.normalize(torch.randn(1, 64, 3), dim=-1)
    with torch.no_grad():
        ya = a.denoiser(x, torch.tensor([500]), ref=ref, normals=nrm)
        yb = b.denoiser(x, torch.tensor([500]), ref=ref, normals=nrm)
    assert torch.equal(ya, yb)
    (tmp_path / "resume").mkdir()
    (tmp_path / "resume" / "checkpoint.safetensors").write_bytes(dst.read_bytes())
    with pytest.raises(PdtError, match="inference weights only"):
        Trainer(cfg, tmp_path / "resume", resume=True, progress=False)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1] / "src"))
    r = subprocess.run([sys.executable, "-m", "pdt.cli", "export", str(tmp_path / "nothing.safetensors"), "-o",
                        str(tmp_path / "x.safetensors")], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode != 0 and "not found" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x.safetensors").exists()


def test_export_half_with_provenance_and_snapshots(tmp_path):
    """--half stores float16 (loaded back as float32, outputs within float16 rounding); the file
    records recipe, data, step, wall time and final loss from the run's log; snapshots are kept;
    NaN weights and -o equal to the source are refused."""
    from pdt.checkpoint import checkpoint_info, export_weights, load_checkpoint, save_checkpoint

    cfg = load_config("tiny", SMALL + ["train.steps=4", "train.save_every=2", "train.snapshots=true", "train.log_every=1"])
    src = Trainer(cfg, tmp_path / "run", progress=False).fit()
    assert (tmp_path / "run" / "checkpoint-step2.safetensors").is_file()
    assert (tmp_path / "run" / "checkpoint-step4.safetensors").is_file()
    dst = export_weights(tmp_path / "run" / "checkpoint-step2.safetensors", tmp_path / "h.safetensors", half=True,
                         recipe="pdt train tiny --set train.steps=2", data="procedural")
    _, tensors, _ = load_checkpoint(dst)
    assert all(v.dtype == torch.float16 for v in tensors.values() if v.is_floating_point())
    info = checkpoint_info(dst)
    assert info["step"] == 2 and info["loss_at_step"] == 2 and info["precision"] == "float16"
    assert info["recipe"].startswith("pdt train") and info["data"] == "procedural" and info["wall_s"] > 0
    full, half = api.load(tmp_path / "run" / "checkpoint-step2.safetensors"), api.load(dst)
    assert next(half.denoiser.parameters()).dtype == torch.float32
    x = torch.randn(1, 64, 3)
    ref, nrm = torch.rand(1, 64, 3) - 0.5, torch.nn.functional.normalize(torch.randn(1, 64, 3), dim=-1)
    with torch.no_grad():
        ya = full.denoiser(x, torch.tensor([500]), ref=ref, normals=nrm)
        yb = half.denoiser(x, torch.tensor([500]), ref=ref, normals=nrm)
    assert torch.allclose(ya, yb, atol=2e-2) and not torch.equal(ya, yb)
    again = export_weights(dst, tmp_path / "again.safetensors", ["sample.min_cluster=3"])  # new defaults only
    c2, t2, _ = load_checkpoint(again)
    assert set(t2) == set(tensors) and all(torch.equal(t2[k], tensors[k]) for k in tensors)
    assert c2.sample.min_cluster == 3 and load_checkpoint(dst)[0].sample.min_cluster != 3
    info2 = checkpoint_info(again)
    assert {k: info2[k] for k in info if k != "commit"} == {k: v for k, v in info.items() if k != "commit"}
    assert info2["reexports"] == [{"from_commit": info["commit"], "set": ["sample.min_cluster=3"]}]
    c, t, s = load_checkpoint(src)
    t = {k: (v * float("nan") if k.startswith("ema.") and v.is_floating_point() else v) for k, v in t.items()}
    save_checkpoint(tmp_path / "nan.safetensors", c, t, s)
    with pytest.raises(PdtError, match="NaN"):
        export_weights(tmp_path / "nan.safetensors", tmp_path / "n.safetensors")
    assert not (tmp_path / "n.safetensors").exists()
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1] / "src"))
    before = Path(src).read_bytes()
    r = subprocess.run([sys.executable, "-m", "pdt.cli", "export", str(src), "-o", str(src)], capture_output=True,
                       text=True, env=env, timeout=300)
    assert r.returncode == 1 and "would replace" in r.stderr and Path(src).read_bytes() == before


def test_export_average_is_the_mean_of_the_members_weights(tmp_path):
    """--average writes the element-wise mean of the members' EMA weights (a training checkpoint and an
    export may be mixed), records every member, and refuses a different network with one error line."""
    from pdt.checkpoint import checkpoint_info, export_weights, load_checkpoint

    runs = [Trainer(load_config("tiny", SMALL + ["train.steps=3", f"train.seed={s}"]), tmp_path / f"r{s}",
                    progress=False).fit() for s in (0, 1, 2)]
    half = export_weights(runs[2], tmp_path / "r2.safetensors", half=True)
    dst = export_weights(runs[0], tmp_path / "avg.safetensors", ["sample.steps=9"], average=[runs[1], half])
    members = [load_checkpoint(p)[1] for p in (runs[0], runs[1], half)]
    cfg, tensors, state = load_checkpoint(dst)
    assert cfg.sample.steps == 9 and set(tensors) == {k for k in members[0] if k.startswith("ema.")}
    moved = 0
    for k, v in tensors.items():
        want = sum(m[k].float() for m in members) / 3 if v.is_floating_point() else members[0][k]
        assert torch.allclose(v, want, atol=1e-7), k
        moved += int(v.is_floating_point() and not torch.equal(v, members[0][k]))
    assert moved > 0, "the seeds gave different weights, so the mean differs from the first member"
    info = checkpoint_info(dst)
    names = ["r0/checkpoint.safetensors", "r1/checkpoint.safetensors", f"{tmp_path.name}/r2.safetensors"]
    assert [m["source"] for m in info["averaged"]] == names
    assert info["averaged"][0]["step"] == 3 and info["averaged"][0]["wall_s"] > 0 and state["inference_only"]
    api.load(dst)  # loads as an ordinary exported model
    with pytest.raises(PdtError, match="listed twice"):
        export_weights(runs[0], tmp_path / "twice.safetensors", average=[runs[0]])
    other = Trainer(load_config("tiny", SMALL + ["train.steps=1", "model.width=48"]), tmp_path / "w48", progress=False).fit()
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1] / "src"))
    r = subprocess.run([sys.executable, "-m", "pdt.cli", "export", str(runs[0]), "--average", str(other), "-o",
                        str(tmp_path / "bad.safetensors")], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 1 and "different network" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "bad.safetensors").exists()
    r = subprocess.run([sys.executable, "-m", "pdt.cli", "export", str(runs[0]), "--average", str(runs[1]), "-o",
                        str(runs[1])], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 1 and "would replace" in r.stderr
