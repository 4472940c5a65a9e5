"""Training survives faults: a kill -9 in the middle of a checkpoint save loses nothing but the steps
since the last save, --resume ends with the weights of an uninterrupted run, no temporary file is
left behind; checkpoints holding NaN or inf are refused by every command and never overwritten; timed
saves (train.save_minutes) happen and do not change the result."""
import hashlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from pdt import api
from pdt.checkpoint import load_checkpoint
from pdt.config import load_config
from pdt.errors import PdtError
from pdt.training import Trainer

SRC = Path(__file__).parents[1] / "src"
SMALL = ["data.num_shapes=2", "data.num_points=64", "model.width=32", "model.depth=1", "model.heads=4",
         "model.pvcnn_channels=[8]", "model.pvcnn_resolutions=[4]", "train.batch_size=2"]
# steps 2, 4 and 6 save (train.save_every=2; no timed saves, so which saves happen does not depend on
# the machine's speed); the wrapper below kills the process during its second save, that of step 4
RUN = SMALL + ["train.steps=6", "train.save_every=2", "train.save_minutes=0", "train.log_every=1"]

# `python -c KILLER train ...`: the pdt command with the safetensors writer of save_checkpoint replaced.
# Call n == PDT_KILL_AT writes the first half of the file, then the process kills itself with SIGKILL
# (no cleanup, no finally: as kill -9 from outside); every complete save appends its file's sha256 to
# PDT_SAVE_LOG, which lies outside the run folder.
KILLER = """
import hashlib, json, os, signal, sys
import pdt.checkpoint as ck
from safetensors.torch import save

real, calls = ck.save_file, [0]

def save_file(tensors, filename, metadata=None):
    calls[0] += 1
    if calls[0] == int(os.environ["PDT_KILL_AT"]):
        data = save(tensors, metadata=metadata)
        with open(filename, "wb") as f:
            f.write(data[: len(data) // 2])
            f.flush()
            os.fsync(f.fileno())
        os.kill(os.getpid(), signal.SIGKILL)
    real(tensors, filename, metadata=metadata)
    with open(filename, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    with open(os.environ["PDT_SAVE_LOG"], "a") as f:
        f.write(json.dumps({"call": calls[0], "sha256": digest}) + "\\n")

ck.save_file = save_file
from pdt.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _env(**extra):
    return dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="2", **extra)


def pdt(*args, **env):
    return subprocess.run([sys.executable, "-m", "pdt.cli", *map(str, args)], capture_output=True, text=True,
                          env=_env(**env), timeout=600)


def train_args(out, overrides, *more):
    return ["train", "tiny", "--out", out, "--quiet", *[a for s in overrides for a in ("--set", s)], *more]


def sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def strays(folder):
    return sorted(p.name for p in Path(folder).iterdir() if "pdt-tmp" in p.name)


def assert_one_error_line(r, needle):
    assert r.returncode == 1, (r.returncode, r.stderr)
    lines = [s for s in r.stderr.strip().splitlines() if s.strip()]
    assert len(lines) == 1 and lines[0].startswith("pdt: error:"), r.stderr
    assert needle in lines[0], lines[0]


def test_kill_during_a_save_then_resume_equals_an_uninterrupted_run(tmp_path):
    run, log = tmp_path / "run", tmp_path / "saves.jsonl"
    killed = subprocess.run([sys.executable, "-c", KILLER, *train_args(run, RUN)], capture_output=True, text=True,
                            env=_env(PDT_KILL_AT="2", PDT_SAVE_LOG=str(log)), timeout=600)
    assert killed.returncode == -signal.SIGKILL, (killed.returncode, killed.stderr)
    ckpt = run / "checkpoint.safetensors"
    saves = [json.loads(s) for s in log.read_text().splitlines()]
    assert [s["call"] for s in saves] == [1], "only the step-2 save completed"
    # the checkpoint is the step-2 save, byte for byte: the torn step-4 file never replaced it
    assert sha256(ckpt) == saves[0]["sha256"]
    _, tensors, state = load_checkpoint(ckpt)
    assert state["step"] == 2 and any(k.startswith("ema.") for k in tensors)
    left = strays(run)
    assert len(left) == 1 and left[0].startswith(".checkpoint.safetensors.pdt-tmp-"), left
    assert (run / left[0]).stat().st_size < ckpt.stat().st_size, "the leftover is the half-written step-4 save"

    resumed = pdt(*train_args(run, RUN, "--resume"))
    assert resumed.returncode == 0, resumed.stderr
    assert sorted(p.name for p in run.iterdir()) == ["checkpoint.safetensors", "log.jsonl"]

    ref = pdt(*train_args(tmp_path / "ref", RUN))
    assert ref.returncode == 0, ref.stderr
    _, a, sa = load_checkpoint(ckpt)
    _, b, sb = load_checkpoint(tmp_path / "ref" / "checkpoint.safetensors")
    assert sa["step"] == sb["step"] == 6
    assert sorted(a) == sorted(b) and any(k.startswith("model.") for k in a)
    # weights, EMA weights and optimiser moments; not rng.torch, the global torch RNG, which no step
    # draws from (each step has its own generator) but each DataLoader start does (once per run segment)
    differ = [k for k in a if k.split(".")[0] in ("model", "ema", "optim") and not torch.equal(a[k], b[k])]
    assert not differ, f"resumed run differs from the uninterrupted one in {differ[:5]}"


@pytest.fixture(scope="module")
def nan_run(tmp_path_factory):
    """A run folder whose checkpoint holds one NaN in one model weight (else a genuine 2-step checkpoint)."""
    root = tmp_path_factory.mktemp("nan")
    good = api.train(load_config("tiny", SMALL + ["train.steps=2"]), root / "good", progress=False)
    with safe_open(str(good), framework="pt") as f:
        meta = f.metadata()
    tensors = load_file(str(good))
    name = sorted(k for k in tensors if k.startswith("model.") and tensors[k].numel() > 1)[1]
    tensors[name].view(-1)[1] = float("nan")
    (root / "bad").mkdir()
    bad = root / "bad" / "checkpoint.safetensors"
    save_file(tensors, str(bad), metadata=meta)
    os.utime(bad, ns=(1_000_000_000_000_000_000, 1_000_000_000_000_000_000))  # any rewrite would change it
    return bad, name


def test_resume_refuses_a_nan_checkpoint_and_leaves_it_alone(nan_run):
    bad, name = nan_run
    before, mtime = bad.read_bytes(), bad.stat().st_mtime_ns
    r = pdt(*train_args(bad.parent, SMALL + ["train.steps=4"], "--resume"))
    assert_one_error_line(r, name)
    assert str(bad) in r.stderr and "NaN" in r.stderr
    assert bad.read_bytes() == before and bad.stat().st_mtime_ns == mtime
    assert sorted(p.name for p in bad.parent.iterdir()) == ["checkpoint.safetensors"], "no step was logged"


def test_sample_and_export_refuse_a_nan_checkpoint(nan_run, tmp_path):
    bad, name = nan_run
    mesh = tmp_path / "box.obj"
    corners = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    faces = [(1, 3, 4), (1, 4, 2), (5, 6, 8), (5, 8, 7), (1, 2, 6), (1, 6, 5), (3, 7, 8), (3, 8, 4), (1, 5, 7),
             (1, 7, 3), (2, 4, 8), (2, 8, 6)]
    mesh.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in corners) + "".join(f"f {a} {b} {c}\n" for a, b, c in faces))
    r = pdt("sample", mesh, "--checkpoint", bad, "-o", tmp_path / "out", "--steps", "2", "--quiet")
    assert_one_error_line(r, name)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    r = pdt("export", bad, "-o", tmp_path / "small.safetensors")
    assert_one_error_line(r, name)
    assert not (tmp_path / "small.safetensors").exists()
    with pytest.raises(PdtError, match="NaN"):
        api.load(bad)


def test_inf_optimiser_moment_is_refused_on_resume(tmp_path):
    cfg = load_config("tiny", SMALL + ["train.steps=2"])
    path = Trainer(cfg, tmp_path, progress=False).fit()
    tensors = load_file(str(path))
    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata()
    moment = sorted(k for k in tensors if k.startswith("optim.") and k.endswith("exp_avg_sq"))[0]
    tensors[moment].view(-1)[0] = float("inf")
    save_file(tensors, str(path), metadata=meta)
    before = path.read_bytes()
    with pytest.raises(PdtError, match=moment.replace(".", r"\.")):
        Trainer(cfg.override(["train.steps=4"]), tmp_path, resume=True, progress=False)
    assert path.read_bytes() == before


def test_a_diverged_run_does_not_overwrite_its_last_good_checkpoint(tmp_path):
    t = Trainer(load_config("tiny", SMALL + ["train.steps=2"]), tmp_path, progress=False)
    path = t.fit()
    before = path.read_bytes()
    with torch.no_grad():
        next(t.ema.parameters()).view(-1)[0] = float("nan")
    with pytest.raises(PdtError, match="diverged"):
        t.save()
    assert path.read_bytes() == before and not strays(tmp_path)
    load_checkpoint(path)


def _saving(trainer):
    """Wrap trainer.save: the step recorded in the file each save wrote, read back from disk."""
    seen, save = [], trainer.save

    def counted(path=None):
        out = save(path)
        seen.append(load_checkpoint(out)[2]["step"])
        return out

    trainer.save = counted
    return seen


def test_timed_saves_happen_and_do_not_change_the_result(tmp_path):
    # 1e-6 minutes (60 microseconds) is shorter than any training step: a timed save after every step
    timed = Trainer(load_config("tiny", SMALL + ["train.steps=4", "train.save_minutes=1e-6"]), tmp_path / "timed",
                    progress=False)
    plain = Trainer(load_config("tiny", SMALL + ["train.steps=4", "train.save_minutes=0"]), tmp_path / "plain",
                    progress=False)
    seen_timed, seen_plain = _saving(timed), _saving(plain)
    timed.fit()
    plain.fit()
    assert seen_timed == [1, 2, 3, 4], "a timed save after steps 1-3, then the final one"
    assert seen_plain == [4]
    for a, b in ((timed.model, plain.model), (timed.ema, plain.ema)):
        sa, sb = a.state_dict(), b.state_dict()
        assert all(torch.equal(sa[k], sb[k]) for k in sa)
    fa = load_file(str(tmp_path / "timed" / "checkpoint.safetensors"))
    fb = load_file(str(tmp_path / "plain" / "checkpoint.safetensors"))
    assert sorted(fa) == sorted(fb) and all(torch.equal(fa[k], fb[k]) for k in fa if k != "rng.torch")
    assert not strays(tmp_path / "timed")


def test_save_minutes_config():
    assert load_config("tiny").train.save_minutes == 5.0
    assert load_config("tiny", ["train.save_minutes=0"]).train.save_minutes == 0.0
    assert load_config("tiny", ["train.save_minutes=2"]).train.save_minutes == 2.0  # an integer is a number
    for bad in ("-1", "NaN", "Infinity", "soon", "true"):
        with pytest.raises(PdtError, match="train.save_minutes"):
            load_config("tiny", [f"train.save_minutes={bad}"])
