"""`pdt batch`: a run over a folder with a broken file, killed and resumed; shards; bad arguments."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pdt.cli.batch import default_shard, select_shard, shard_spec
from pdt.errors import PdtError
from pdt.geometry.io import Mesh, save_mesh

SRC = Path(__file__).parents[2] / "src"
FAST = ["--steps", "2", "--quiet"]


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK")}
    return dict(env, PYTHONPATH=str(SRC), OMP_NUM_THREADS="1", **extra)


def _cmd(*args):
    return [sys.executable, "-m", "pdt.cli", *map(str, args)]


def pdt(*args, **env):
    return subprocess.run(_cmd(*args), capture_output=True, text=True, env=_env(**env), timeout=300)


def _files(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}


def _lines(stdout: str, status: str) -> list[str]:
    return [s for s in stdout.splitlines() if s.startswith(status + "  ")]


def test_killed_batch_resumes_and_reports_the_broken_file(tmp_path):
    from pdt.data.characters import character_shapes

    src, out = tmp_path / "chars", tmp_path / "out"
    (src / "sub").mkdir(parents=True)
    names = ["a.obj", "sub/b.obj", "c.ply"]
    for name, shape in zip(names, character_shapes(3, seed=1)):
        save_mesh(src / name, Mesh(shape.vertices, shape.faces))
    (src / "broken.ply").write_bytes((src / "c.ply").read_bytes()[:300])  # a truncated PLY
    args = ["batch", "rig", src, "-o", out, "--points", "512", *FAST]

    with open(tmp_path / "first.err", "w") as err:
        p = subprocess.Popen(_cmd(*args), stdout=subprocess.DEVNULL, stderr=err, env=_env())
        deadline = time.time() + 240
        while p.poll() is None and time.time() < deadline and not any(
                not f.name.startswith(".") for f in out.rglob("*.glb")):
            time.sleep(0.005)
        running = p.poll() is None
        p.send_signal(signal.SIGKILL)
        p.wait()
    assert any(out.rglob("*.glb")), (tmp_path / "first.err").read_text()
    for name in names:  # a main output is renamed into place last: never without its side file
        stem = out / Path(name).with_suffix("")
        assert not stem.with_suffix(".glb").exists() or stem.with_suffix(".joints.ply").exists()

    r = pdt(*args)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    good = {str(src / n) for n in names}
    done = _lines(r.stdout, "ok") + _lines(r.stdout, "skip")
    assert {s.split("  ")[1] for s in done} == good and len(done) == 3, r.stdout
    if running:  # killed mid-run: the rerun redid what was missing and skipped the rest
        assert _lines(r.stdout, "skip"), r.stdout
    failed = _lines(r.stdout, "FAILED")
    assert len(failed) == 1 and str(src / "broken.ply") in failed[0], r.stdout
    assert "cannot be parsed as PLY" in failed[0], failed
    assert r.stdout.strip().splitlines()[-1].startswith(f"{len(_lines(r.stdout, 'ok'))} ok, "), r.stdout
    # every good file: exactly one output set (no temporaries, nothing for the broken one)
    expected = {"batch.log"} | {f"{Path(n).with_suffix('')}{s}" for n in names for s in (".glb", ".joints.ply")}
    assert _files(out) == expected, _files(out) ^ expected
    log = (out / "batch.log").read_text()
    assert failed[0] in log and "# " in log

    r = pdt(*args)
    assert r.returncode == 1, r.stderr
    assert len(_lines(r.stdout, "skip")) == 3 and not _lines(r.stdout, "ok"), r.stdout
    assert len(_lines(r.stdout, "FAILED")) == 1
    assert "0 ok, 3 skipped, 1 failed" in r.stdout
    assert _files(out) == expected


def test_shard_split():
    assert select_shard(list(range(10)), (1, 3)) == [1, 4, 7]
    assert select_shard([3, 1, 2], (0, 2)) == [1, 3]  # after sorting
    shards = [select_shard(list("edcba"), (i, 3)) for i in range(3)]
    assert sorted(sum(shards, [])) == list("abcde")
    assert default_shard({}) == (0, 1)
    assert default_shard({"RANK": "1", "WORLD_SIZE": "4", "LOCAL_RANK": "1"}) == (1, 4)
    with pytest.raises(PdtError, match="RANK"):
        default_shard({"RANK": "4", "WORLD_SIZE": "4"})
    assert shard_spec("0/1") == (0, 1)


def test_two_shards_cover_every_input_once(tmp_path):
    from pdt.data.procedural import procedural_shapes

    src, out = tmp_path / "shapes", tmp_path / "out"
    src.mkdir()
    for i, shape in enumerate(procedural_shapes(4, seed=1)):
        save_mesh(src / f"s{i}.obj", Mesh(shape.vertices, shape.faces))
    args = ["batch", "remesh", src, "-o", out, "--points", "1024", *FAST]
    first = pdt(*args, "--shard", "0/2")
    second = pdt(*args, RANK="1", WORLD_SIZE="2")  # as under torchrun
    seen = []
    for r in (first, second):
        assert r.returncode == 0, r.stdout + r.stderr
        seen += [s.split("  ")[1] for s in _lines(r.stdout, "ok")]
        assert ", shard " in r.stdout
    assert sorted(seen) == sorted(str(src / f"s{i}.obj") for i in range(4)), (first.stdout, second.stdout)
    assert _files(out) == {"batch.log"} | {f"s{i}{s}" for i in range(4) for s in (".obj", ".keypoints.ply")}


def test_under_torchrun_every_process_finishes_and_reports_all_shards(tmp_path):
    """torchrun stops the other processes as soon as one exits with status 1: a shard with a failed
    file must not cut the others short, and each reports the total of all shards."""
    from pdt.data.procedural import procedural_shapes

    src, out = tmp_path / "shapes", tmp_path / "out"
    src.mkdir()
    for i, shape in enumerate(procedural_shapes(3, seed=1)):
        save_mesh(src / f"s{i}.obj", Mesh(shape.vertices, shape.faces))
    (src / "a_empty.obj").write_text("")  # sorted first: shard 0 gets it and fails first
    r = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
                        "-m", "pdt.cli", "batch", "remesh", src, "-o", out, "--points", "1024", *FAST],
                       capture_output=True, text=True, env=_env(), timeout=300)
    assert r.returncode == 1, r.stdout + r.stderr
    assert len(_lines(r.stdout, "ok")) == 3 and len(_lines(r.stdout, "FAILED")) == 1, r.stdout + r.stderr
    assert r.stdout.count("all 2 shards: 3 ok, 0 skipped, 1 failed") == 2, r.stdout
    assert _files(out) == {"batch.log"} | {f"s{i}{s}" for i in range(3) for s in (".obj", ".keypoints.ply")}


@pytest.mark.parametrize("case", ["shard", "duplicate", "missing"])
def test_bad_arguments_one_error_line(tmp_path, case):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        d.mkdir()
        save_mesh(d / "x.obj", Mesh(*_tetra()))
    out = tmp_path / "out"
    extra, needle = {"shard": ([a, "--shard", "2/2"], "--shard"),
                     "duplicate": ([a, b], "would be written for both"),
                     "missing": ([tmp_path / "nothere"], "no such folder")}[case]
    r = pdt("batch", "remesh", *extra, "-o", out)
    lines = [s for s in r.stderr.splitlines() if s.strip()]
    assert r.returncode == 1 and len(lines) == 1 and lines[0].startswith("pdt: error:"), r.stderr
    assert needle in lines[0] and "Traceback" not in r.stderr
    assert not out.exists()


def _tetra():
    import numpy as np

    return (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float),
            np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]))
