"""The bad-input corpus: every verb against bad files, bad paths, bad numbers and wrong checkpoints.

Each case must end with exit status 1 and one `pdt: error:` line naming the problem, no traceback,
no new or changed file anywhere it could write (its own folder and the checkpoints it reads), and
within a time limit (the checks run before any work). The cases run in-process through
`pdt.cli.main` (the console script's function) for speed; `test_entry_point` runs a few through a
real `python -m pdt.cli` process.
"""
import hashlib
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
from safetensors import safe_open
from safetensors.torch import save_file

from pdt import api
from pdt.shipped import builtin_checkpoint
from pdt.cli import main
from pdt.config import load_config

SMALL = ["data.num_shapes=2", "data.num_points=64", "model.width=32", "model.depth=1", "model.heads=4",
         "model.pvcnn_channels=[8]", "model.pvcnn_resolutions=[4]", "train.batch_size=2", "train.steps=2"]
SETS = [x for s in SMALL for x in ("--set", s)]
LIMIT_S = 20.0  # every case is refused before any real work


def _nan_copy(src: Path, dst: Path) -> None:
    """`src` with one element of every model and EMA weight set to NaN, metadata kept."""
    with safe_open(str(src), "pt") as f:
        meta = f.metadata()
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    for k, v in tensors.items():
        if k.startswith(("model.", "ema.")) and v.is_floating_point():
            v.view(-1)[0] = float("nan")
    save_file(tensors, str(dst), metadata=meta)


@pytest.fixture(scope="module")
def assets(tmp_path_factory):
    """Checkpoints (read by cases, never written) and input files (copied into each case's folder)."""
    root = tmp_path_factory.mktemp("corpus")
    ck = root / "ck"
    run = api.train(load_config("tiny", SMALL), ck / "run", progress=False)
    _nan_copy(run, ck / "nan.safetensors")
    files = root / "files"
    files.mkdir()
    box = trimesh.creation.box(extents=(2.0, 1.0, 1.0))
    box.export(files / "box.obj")
    (files / "cloud.xyz").write_text("\n".join(" ".join(map(str, p)) for p in
                                             np.random.default_rng(0).uniform(-1, 1, (50, 3))) + "\n")
    big = box.copy()
    big.vertices *= 1e308 / 2
    (files / "big.obj").write_text("".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in big.vertices) +
                                   "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in big.faces))
    (files / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    (files / "empty.obj").write_text("")
    (files / "trunc.ply").write_text("ply\nformat ascii 1.0\nelement vertex 100\nproperty float x\n"
                                     "property float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n")
    stl = files / "whole.stl"
    box.export(stl)
    data = stl.read_bytes()
    (files / "trunc.stl").write_bytes(data[: len(data) // 2])
    stl.unlink()
    (files / "kp.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                   b"property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n")
    (files / "nanjoints.xyz").write_text("0 0 0\nnan 0 0\n1 1 1\n")
    (files / "list.json").write_text("[1, 2]\n")
    (files / "garbage.json").write_text("{oops\n")
    (files / "adir").mkdir()
    return {"root": root, "ck": ck, "run": run, "files": files, "T": api.load(run).diffusion.T}


def _snapshot(*roots: Path) -> dict:
    """path -> (kind, size, mtime_ns, sha256) for every file, folder and link under `roots`."""
    out = {}
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            for name in dirnames + filenames:
                p = Path(dirpath) / name
                st = p.lstat()
                digest = ""
                if p.is_file() and not p.is_symlink():
                    digest = hashlib.sha256(p.read_bytes()).hexdigest()
                out[str(p)] = (p.is_dir(), st.st_size if not p.is_dir() else 0, st.st_mtime_ns if not p.is_dir() else 0,
                               digest)
    return out


def _unwritable(case: Path) -> Path:
    """A folder this process cannot write in: a read-only folder (as a user), /sys (as root, where the
    permission bits do not bind)."""
    if os.geteuid() != 0:
        ro = case / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        return ro
    try:
        (Path("/sys") / ".pdt-probe").touch()
    except OSError:
        return Path("/sys")
    pytest.skip("no unwritable folder available to root here")


# (id, argv builder, needle in the error line). A builder gets (assets, case folder) and returns the
# arguments; paths are relative to the case folder (the working directory) unless absolute.
def _cases():
    ck = lambda A: str(A["run"])  # noqa: E731 (a remeshing-task training checkpoint)
    nan = lambda A: str(A["ck"] / "nan.safetensors")  # noqa: E731
    remesh_ck, joints_ck = str(builtin_checkpoint("remesh")), str(builtin_checkpoint("rig"))
    C = []

    def case(name, needle):
        def deco(fn):
            C.append(pytest.param(fn, needle, id=name))
            return fn
        return deco

    # 1. silent data loss: an output that is an input, or two outputs that are one file
    case("remesh-o-is-input", "is an input")(lambda A, d: ["remesh", "box.obj", "-o", "box.obj"])
    case("rig-rignet-mesh-is-input", "is an input")(
        lambda A, d: ["rig", "box.obj", "-o", "box.txt", "--joints", "kp.ply"])
    case("lines-o-is-input", "is an input")(
        lambda A, d: ["lines", "box.obj", "-o", "box.obj", "--points-file", "kp.ply"])
    case("evaluate-o-is-data", "is an input")(
        lambda A, d: ["evaluate", "remesh", "--data", "box.obj", "-o", "box.obj", "--baseline", "qem"])
    case("evaluate-report-is-its-csv", "same file")(
        lambda A, d: ["evaluate", "remesh", "--data", "box.obj", "-o", "rep.csv", "--baseline", "qem"])
    case("export-o-is-source", "replace the training checkpoint")(
        lambda A, d: ["export", str(_copy(A["run"], d / "ck.safetensors")), "-o", "ck.safetensors"])
    case("remesh-side-output-is-input", "is an input")(
        lambda A, d: ["remesh", "box.obj", "-o", "kp.obj", "--keypoints", str(_copy(d / "kp.ply",
                                                                                   d / "kp.keypoints.ply"))])
    case("sample-folder-holds-input", "is an input")(
        lambda A, d: ["sample", str(_copy(d / "kp.ply", d / "adir" / "points.ply")), "--checkpoint", ck(A),
                      "-o", "adir"])
    case("remesh-o-hardlink-of-input", "is an input")(
        lambda A, d: (os.link(d / "box.obj", d / "hard.obj"), ["remesh", "box.obj", "-o", "hard.obj"])[1])
    case("lines-side-output-is-input", "is an input")(
        lambda A, d: ["lines", "box.obj", "-o", "l.obj", "--points-file",
                      str(_copy(d / "kp.ply", d / "l.points.ply"))])
    case("view-o-is-input", "is an input")(lambda A, d: ["view", "box.obj", "-o", "box.obj"])
    case("rig-o-is-joints", "is an input")(lambda A, d: ["rig", "box.obj", "-o", "j.json", "--joints",
                                                         str(_copy(d / "kp.ply", d / "j.joints.ply"))])

    # 2. tracebacks before: unwritable folders (every writing verb), folders given for files, files for folders
    for verb, args in [("sample", lambda A, u: ["sample", "box.obj", "--checkpoint", ck(A), "-o", f"{u}/s"]),
                       ("train", lambda A, u: ["train", "tiny", *SETS, "--out", f"{u}/run"]),
                       ("remesh", lambda A, u: ["remesh", "box.obj", "-o", f"{u}/r.obj"]),
                       ("rig", lambda A, u: ["rig", "box.obj", "-o", f"{u}/r.glb", "--joints", "kp.ply"]),
                       ("lines", lambda A, u: ["lines", "box.obj", "-o", f"{u}/l.obj", "--points-file", "kp.ply"]),
                       ("view", lambda A, u: ["view", "box.obj", "-o", f"{u}/v.html"]),
                       ("export", lambda A, u: ["export", ck(A), "-o", f"{u}/e.safetensors"]),
                       ("render", lambda A, u: ["render", "box.obj", "-o", f"{u}/r.png"]),
                       ("evaluate", lambda A, u: ["evaluate", "remesh", "--data", "box.obj", "-o", f"{u}/rep.md"]),
                       ("demo", lambda A, u: ["demo", "-o", f"{u}/demo"])]:
        case(f"{verb}-unwritable-folder", "cannot write in folder")(
            lambda A, d, args=args: args(A, _unwritable(d)))
    for verb, suffix, args in [("remesh", ".obj", ["remesh", "box.obj"]),
                               ("rig", ".glb", ["rig", "box.obj", "--joints", "kp.ply"]),
                               ("lines", ".obj", ["lines", "box.obj", "--points-file", "kp.ply"]),
                               ("view", ".html", ["view", "box.obj"]),
                               ("export", ".safetensors", None),
                               ("render", ".png", ["render", "box.obj"]),
                               ("evaluate", ".md", ["evaluate", "remesh", "--data", "box.obj"])]:
        case(f"{verb}-o-folder", "is a folder")(
            lambda A, d, suffix=suffix, args=args: ((d / f"out{suffix}").mkdir(),
                                                    (args or ["export", ck(A)]) + ["-o", f"out{suffix}"])[1])
    case("sample-o-is-a-file", "not a folder")(
        lambda A, d: ["sample", "box.obj", "--checkpoint", ck(A), "-o", "kp.ply"])
    case("train-out-is-a-file", "not a folder")(lambda A, d: ["train", "tiny", *SETS, "--out", "kp.ply"])
    case("demo-o-is-a-file", "not a folder")(lambda A, d: ["demo", "-o", "kp.ply"])
    case("view-o-under-a-file", "not a folder")(lambda A, d: ["view", "box.obj", "-o", "box.obj/v.html"])
    case("sample-seed-negative", "--seed")(
        lambda A, d: ["sample", "box.obj", "--checkpoint", ck(A), "-o", "s", "--seed", "-1"])
    case("remesh-seed-2-64", "--seed")(lambda A, d: ["remesh", "box.obj", "-o", "r.obj", "--seed",
                                                     "18446744073709551616"])
    case("remesh-target-faces-negative", "--target-faces")(
        lambda A, d: ["remesh", "box.obj", "-o", "r.obj", "--target-faces", "-1"])
    case("render-1e308", "1e+12")(lambda A, d: ["render", "big.obj", "-o", "r.png"])
    case("evaluate-1e308", "1e+12")(lambda A, d: ["evaluate", "remesh", "--data", "big.obj", "-o", "rep.md",
                                                  "--baseline", "qem"])
    case("view-1e308", "1e+12")(lambda A, d: ["view", "big.obj", "-o", "v.html"])
    case("sample-1e308", "1e+12")(lambda A, d: ["sample", "big.obj", "--checkpoint", ck(A), "-o", "s"])
    for verb, args in [("view", ["view", "loop.obj", "-o", "v.html"]),
                       ("render", ["render", "loop.obj", "-o", "r.png"]),
                       ("remesh", ["remesh", "loop.obj", "-o", "r.obj"])]:
        case(f"{verb}-symlink-loop", "symbolic link loop")(
            lambda A, d, args=args: (os.symlink("loop.obj", d / "loop.obj"), args)[1])
    case("train-config-json-list", "JSON object")(lambda A, d: ["train", "list.json", "--out", "run"])
    case("train-config-garbage", "not valid JSON")(lambda A, d: ["train", "garbage.json", "--out", "run"])

    # 3. things that hung, ran away or silently meant something else
    for name, val in [("negative", "-5"), ("over-T", None), ("huge", "1000000000"), ("zero", "0")]:
        case(f"sample-steps-{name}", "steps")(
            lambda A, d, val=val: ["sample", "box.obj", "--checkpoint", ck(A), "-o", "s", "--steps",
                                   val if val is not None else str(A["T"] + 1)])
    case("rig-steps-over-T", "diffusion steps")(
        lambda A, d: ["rig", "box.obj", "-o", "r.glb", "--steps", str(10**4)])
    case("sample-points-5e6", "--points")(
        lambda A, d: ["sample", "box.obj", "--checkpoint", ck(A), "-o", "s", "--points", "5000000"])
    case("sample-points-zero", "--points")(
        lambda A, d: ["sample", "box.obj", "--checkpoint", ck(A), "-o", "s", "--points", "0"])
    case("demo-minutes-negative", "--minutes")(lambda A, d: ["demo", "--train", "--minutes", "-1", "-o", "demo"])
    case("sample-rho-nan", "--rho")(lambda A, d: ["sample", "box.obj", "--checkpoint", ck(A), "-o", "s",
                                                  "--rho", "nan"])
    case("remesh-target-faces-zero", "--target-faces")(
        lambda A, d: ["remesh", "box.obj", "-o", "r.obj", "--target-faces", "0"])
    case("evaluate-limit-zero", "--limit")(
        lambda A, d: ["evaluate", "remesh", "--data", "box.obj", "-o", "rep.md", "--limit", "0"])
    case("lines-points-5e6", "--points")(lambda A, d: ["lines", "box.obj", "-o", "l.obj", "--points", "5000000"])

    # 4. corrupt or wrong things taken as valid
    case("sample-truncated-ply", "truncat")(lambda A, d: ["sample", "trunc.ply", "--checkpoint", ck(A), "-o", "s"])
    case("lines-truncated-ply", "truncat")(lambda A, d: ["lines", "trunc.ply", "-o", "l.obj"])
    case("export-nan-checkpoint", "NaN")(lambda A, d: ["export", nan(A), "-o", "e.safetensors"])
    case("resume-nan-checkpoint", "NaN")(
        lambda A, d: ["train", "tiny", *SETS, "--resume", "--out",
                      str(_copy(A["ck"] / "nan.safetensors", d / "run" / "checkpoint.safetensors").parent)])
    case("sample-nan-checkpoint", "NaN")(lambda A, d: ["sample", "box.obj", "--checkpoint", nan(A), "-o", "s"])
    case("rig-with-remesh-model", "joints model")(lambda A, d: ["rig", "box.obj", "-o", "r.glb", "--checkpoint",
                                                                remesh_ck])
    case("lines-with-remesh-model", "feature-lines model")(
        lambda A, d: ["lines", "box.obj", "-o", "l.obj", "--checkpoint", remesh_ck])
    case("lines-with-joints-model", "feature-lines model")(
        lambda A, d: ["lines", "box.obj", "-o", "l.obj", "--checkpoint", joints_ck])
    case("remesh-with-joints-model", "remeshing")(
        lambda A, d: ["remesh", "box.obj", "-o", "r.obj", "--checkpoint", joints_ck])
    case("evaluate-joints-with-remesh-model", "joints model")(
        lambda A, d: ["evaluate", "joints", "--procedural", "1", "--procedural-seed", "5", "--checkpoint",
                      remesh_ck, "-o", "rep.md"])
    case("evaluate-lines-with-joints-model", "feature-lines model")(
        lambda A, d: ["evaluate", "lines", "--data", "adir", "--checkpoint", joints_ck, "-o", "rep.md"])
    case("evaluate-remesh-with-joints-model", "remeshing")(
        lambda A, d: ["evaluate", "remesh", "--data", "box.obj", "--checkpoint", joints_ck, "-o", "rep.md"])

    # 7. misleading messages and argparse's exit status 2
    case("sample-truncated-stl", "truncated or corrupt binary STL")(
        lambda A, d: ["sample", "trunc.stl", "--checkpoint", ck(A), "-o", "s"])
    case("unknown-verb", "invalid choice")(lambda A, d: ["bogus"])
    case("no-verb", "required")(lambda A, d: [])
    case("missing-required-o", "required")(lambda A, d: ["remesh", "box.obj"])
    case("bad-choice", "invalid choice")(lambda A, d: ["sample", "box.obj", "--checkpoint", ck(A), "-o", "s",
                                                       "--sampler", "euler"])
    case("steps-not-a-number", "not an integer")(lambda A, d: ["remesh", "box.obj", "-o", "r.obj", "--steps", "abc"])
    case("unknown-option", "unrecognized")(lambda A, d: ["remesh", "box.obj", "-o", "r.obj", "--stepz", "3"])

    # more ranges and bad files, across the verbs
    case("sample-threshold-negative", "--threshold")(
        lambda A, d: ["sample", "box.obj", "--checkpoint", ck(A), "-o", "s", "--threshold", "-1"])
    case("rig-threshold-nan", "--threshold")(lambda A, d: ["rig", "box.obj", "-o", "r.glb", "--threshold", "nan"])
    case("remesh-min-cluster-zero", "--min-cluster")(
        lambda A, d: ["remesh", "box.obj", "-o", "r.obj", "--min-cluster", "0"])
    case("remesh-feature-snap-negative", "--feature-snap")(
        lambda A, d: ["remesh", "box.obj", "-o", "r.obj", "--feature-snap", "-1"])
    case("render-size-zero", "size")(lambda A, d: ["render", "box.obj", "-o", "r.png", "--size", "0x0"])
    case("render-size-garbage", "size")(lambda A, d: ["render", "box.obj", "-o", "r.png", "--size", "abc"])
    case("render-view-garbage", "view")(lambda A, d: ["render", "box.obj", "-o", "r.png", "--view", "sideways"])
    case("evaluate-tolerance-zero", "--tolerance")(
        lambda A, d: ["evaluate", "joints", "--procedural", "1", "--procedural-seed", "5", "-o", "rep.md",
                      "--tolerance", "0"])
    case("evaluate-resolution-tiny", "--resolution")(
        lambda A, d: ["evaluate", "remesh", "--data", "box.obj", "-o", "rep.md", "--resolution", "1"])
    case("sample-trajectory-every-zero", "--trajectory-every")(
        lambda A, d: ["sample", "box.obj", "--checkpoint", ck(A), "-o", "s", "--trajectory", "--trajectory-every",
                      "0"])
    case("train-unknown-key", "bogus")(lambda A, d: ["train", "tiny", "--set", "bogus.key=1", "--out", "run"])
    case("train-bad-value", "train.steps")(lambda A, d: ["train", "tiny", "--set", "train.steps=abc", "--out", "run"])
    case("train-negative-width", "width")(lambda A, d: ["train", "tiny", "--set", "model.width=-3", "--out", "run"])
    case("evaluate-missing-data", "not found")(
        lambda A, d: ["evaluate", "remesh", "--data", "nowhere", "-o", "rep.md"])
    case("evaluate-procedural-seed-0", "training characters")(
        lambda A, d: ["evaluate", "joints", "--procedural", "2", "--procedural-seed", "0", "-o", "rep.md"])
    case("render-missing-file", "not found")(lambda A, d: ["render", "missing.obj", "-o", "r.png"])
    case("export-missing-checkpoint", "not found")(lambda A, d: ["export", "missing.safetensors", "-o", "e.st"])
    case("export-not-a-checkpoint", "box.obj")(lambda A, d: ["export", "box.obj", "-o", "e.safetensors"])
    case("rig-nan-joints", "NaN")(lambda A, d: ["rig", "box.obj", "-o", "r.glb", "--joints", "nanjoints.xyz"])
    case("remesh-empty-keypoints", "empty")(lambda A, d: ["remesh", "box.obj", "-o", "r.obj", "--keypoints",
                                                          "empty.obj"])
    case("lines-missing-points-file", "not found")(
        lambda A, d: ["lines", "box.obj", "-o", "l.obj", "--points-file", "missing.ply"])
    case("remesh-point-cloud", "point cloud")(lambda A, d: ["remesh", "cloud.xyz", "-o", "r.obj"])
    case("rig-point-cloud", "point cloud")(lambda A, d: ["rig", "cloud.xyz", "-o", "r.glb"])
    case("remesh-empty-file", "empty")(lambda A, d: ["remesh", "empty.obj", "-o", "r.obj"])
    case("rig-nan-mesh", "NaN")(lambda A, d: ["rig", "nan.obj", "-o", "r.glb", "--joints", "kp.ply"])
    case("lines-nan-mesh", "NaN")(lambda A, d: ["lines", "nan.obj", "-o", "l.obj"])
    case("resume-inference-only", "inference weights only")(
        lambda A, d: ["train", "tiny", *SETS, "--resume", "--out",
                      str(_export_into(A, d / "run" / "checkpoint.safetensors").parent)])
    case("remesh-bad-suffix", "must end in")(lambda A, d: ["remesh", "box.obj", "-o", "r.txt"])
    case("rig-bad-suffix", "suffix")(lambda A, d: ["rig", "box.obj", "-o", "r.fbx"])
    case("demo-steps-zero", "--steps")(lambda A, d: ["demo", "--steps", "0", "-o", "demo"])
    case("view-nothing-there", "not found")(lambda A, d: ["view", "missing_dir", "-o", "v.html"])
    case("train-resume-nothing", "no checkpoint")(lambda A, d: ["train", "tiny", *SETS, "--resume", "--out", "run"])
    return C


def _copy(src: Path, dst: Path) -> Path:
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    return dst


def _export_into(A, dst: Path) -> Path:
    from pdt.checkpoint import export_weights

    dst.parent.mkdir(parents=True, exist_ok=True)
    return export_weights(A["run"], dst)


CASES = _cases()


def test_corpus_size():
    assert len(CASES) >= 60, len(CASES)


@pytest.mark.parametrize("build,needle", CASES)
def test_bad_input(assets, tmp_path, monkeypatch, capsys, build, needle):
    case = tmp_path / "case"
    shutil.copytree(assets["files"], case)
    monkeypatch.chdir(case)
    argv = build(assets, case)
    watched = [case, assets["ck"], Path(builtin_checkpoint("remesh")).parent]
    before = _snapshot(*watched)
    t0 = time.time()
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = e.code
    elapsed = time.time() - t0
    err = capsys.readouterr().err
    err = re.sub(r"[^\n\r]*\d+%\|[^\n\r]*[\r\n]?", "", err)  # progress bars (tqdm) are not messages
    lines = [s for s in err.splitlines() if s.strip() and not s.startswith("note:")]
    assert rc == 1, (rc, err)
    assert len(lines) == 1 and lines[0].startswith("pdt: error:"), err
    assert needle in lines[0], (needle, lines[0])
    assert "Traceback" not in err
    after = _snapshot(*watched)
    assert after == before, {k: (before.get(k), after.get(k)) for k in set(before) | set(after)
                             if before.get(k) != after.get(k)}
    assert elapsed < LIMIT_S, f"took {elapsed:.1f} s"


@pytest.mark.parametrize("argv,needle", [(["bogus"], "invalid choice"), (["remesh", "x.obj"], "required"),
                                         (["sample", "missing.obj", "--checkpoint", "c", "-o", "o", "--seed", "-1"],
                                          "--seed")])
def test_entry_point(tmp_path, argv, needle):
    """The same contract through a real process: argparse's own errors exit 1, not 2, in one line."""
    src = Path(__file__).parents[2] / "src"
    r = subprocess.run([sys.executable, "-m", "pdt.cli", *argv], capture_output=True, text=True, cwd=tmp_path,
                       env=dict(os.environ, PYTHONPATH=str(src)), timeout=120)
    lines = [s for s in r.stderr.splitlines() if s.strip()]
    assert r.returncode == 1 and len(lines) == 1 and lines[0].startswith("pdt: error:") and needle in lines[0], r.stderr
    assert not any(tmp_path.iterdir())


def test_failed_demo_leaves_nothing(tmp_path, monkeypatch, capsys):
    """`pdt demo` reads its outputs back (the viewer page), so they are written as it goes; a failure at
    the last step (here the picture) removes every one of them and the folders it made."""
    import pdt.viz.render as render

    def broken(*args, **kwargs):
        from pdt.errors import PdtError

        raise PdtError("picture failed on purpose")

    monkeypatch.setattr(render, "compare", broken)
    rc = main(["demo", "-o", str(tmp_path / "a" / "demo"), "--steps", "2", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1 and "picture failed on purpose" in err, err
    assert list(tmp_path.iterdir()) == [], list(tmp_path.rglob("*"))
