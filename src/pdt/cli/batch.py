"""`pdt batch remesh|rig|lines INPUTS... -o DIR`: one task over many files (part of the `pdt` command,
see pdt.cli). The model is loaded once; each input goes through the same app function and the same
all-or-none output writing (`OutputSet`) as the single-file verb, into DIR/<relative name>.<ext>
plus that verb's side files. An input whose outputs all exist is skipped, so a killed run resumes
where it stopped; a failed input is logged and skipped. One line per input on stdout and in
DIR/batch.log: `ok|skip|FAILED  <input>  <seconds>s  <message>`, then `N ok, M skipped, K failed`
(exit status 1 when any failed). Under torchrun (RANK, WORLD_SIZE) each process takes its shard."""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from pdt.cli.checks import POINTS, POSITIVE, SEED, STEPS, check_paths, integer, real
from pdt.errors import PdtError
from pdt.geometry.io import MESH_SUFFIXES, POINT_SUFFIXES

# per task: --format choices -> the output's suffix (first: the default)
FORMATS = {"remesh": {"obj": ".obj", "ply": ".ply", "glb": ".glb"},
           "rig": {"glb": ".glb", "rignet": ".txt", "json": ".json"},
           "lines": {"obj": ".obj", "ply": ".ply", "json": ".json"}}
LOG_NAME = "batch.log"


def shard_spec(text: str) -> tuple[int, int]:
    """An argparse type: `I/K`, process the inputs i with i % K == I (0 <= I < K)."""
    head, slash, tail = text.partition("/")
    try:
        index, count = int(head), int(tail)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not I/K (e.g. 0/4: the first of four shards)") from None
    if not slash or count < 1 or not 0 <= index < count:
        raise argparse.ArgumentTypeError(f"{text!r}: give I/K with K >= 1 and 0 <= I < K")
    return index, count


def default_shard(env=None) -> tuple[int, int]:
    """Under torchrun (RANK and WORLD_SIZE set): RANK/WORLD_SIZE; else 0/1 (everything)."""
    env = os.environ if env is None else env
    if "WORLD_SIZE" not in env or "RANK" not in env:
        return 0, 1
    try:
        return shard_spec(f"{env['RANK']}/{env['WORLD_SIZE']}")
    except argparse.ArgumentTypeError as e:
        raise PdtError(f"RANK and WORLD_SIZE from the environment: {e}") from None


def select_shard(items: list, shard: tuple[int, int]) -> list:
    """The items i with i % K == I of the sorted `items`."""
    index, count = shard
    return [x for i, x in enumerate(sorted(items)) if i % count == index]


def _under(path: Path, folder: str) -> bool:
    return os.path.realpath(path).startswith(folder.rstrip(os.sep) + os.sep)


def find_inputs(inputs: list[str], out: Path) -> list[tuple[Path, Path]]:
    """(input file, its relative name without suffix) for each mesh of `inputs`: mesh files (name:
    the file name), folders (searched recursively, `pdt.data.artist.find_meshes`, the output
    folder excluded; name: the path below the folder) and list files (one path a line; name: the
    path below the list's folder, else the file name). A file found twice is taken once."""
    from pdt.data.artist import find_meshes

    out_real = os.path.realpath(out)
    found: dict[str, tuple[Path, Path]] = {}
    for item in inputs:
        src = Path(item)
        if src.is_dir():  # DIR below the folder: its files (earlier outputs) are no inputs
            below = _under(Path(out_real), os.path.realpath(src))
            root, files = src, [p for p in find_meshes(src) if not (below and _under(p, out_real))]
        elif src.is_file() and src.suffix.lower() in MESH_SUFFIXES + POINT_SUFFIXES:
            root, files = None, [src]
        else:  # a list file (find_meshes: PdtError for a missing or unreadable one)
            root, files = src.parent, find_meshes(src)
        for p in files:
            try:
                rel = p.relative_to(root) if root is not None else Path(p.name)
            except ValueError:
                rel = Path(p.name)
            found.setdefault(os.path.realpath(p), (p, rel.with_name(rel.stem)))
    if not found:
        raise PdtError(f"no mesh files in {' '.join(inputs)} (looked for {', '.join(MESH_SUFFIXES)})")
    return sorted(found.values())


def output_paths(task: str, fmt: str, out: Path, rel: Path) -> list[Path]:
    """The files the single-file verb writes for -o DIR/<rel>.<ext>: the main output first."""
    main = out / rel.parent / (rel.name + FORMATS[task][fmt])
    side = {"remesh": [".keypoints.ply"], "lines": [".points.ply"],
            "rig": [".obj", ".joints.ply"] if fmt == "rignet" else [".joints.ply"]}[task]
    return [main] + [main.with_suffix(s) for s in side]


def plan(task: str, fmt: str, inputs: list[str], out: Path) -> list[tuple[Path, list[Path]]]:
    """(input, its outputs) for every input, in sorted order; PdtError, before any work, when two
    inputs would write one file or an output would overwrite an input."""
    jobs = [(src, output_paths(task, fmt, out, rel)) for src, rel in find_inputs(inputs, out)]
    owner: dict[str, Path] = {os.path.realpath(src): src for src, _ in jobs}
    for src, outs in jobs:
        for p in outs:
            key = os.path.realpath(p)
            if key in owner:
                other = owner[key]
                if os.path.realpath(other) == key:
                    raise PdtError(f"{p}: is an input of this command ({other}); writing it would destroy it; "
                                   "choose another -o")
                raise PdtError(f"{p}: would be written for both {other} and {src} (the same name below -o); "
                               "rename one, or run them with different -o folders")
            owner[key] = src
    return jobs


def _device(a: argparse.Namespace) -> str:
    """--device; under torchrun, cuda is this process's GPU (LOCAL_RANK)."""
    if a.device == "cpu":
        return "cpu"
    import torch

    if not torch.cuda.is_available():
        raise PdtError("--device cuda: no CUDA device is available (use --device cpu)")
    local = os.environ.get("LOCAL_RANK", "")
    return f"cuda:{int(local) % torch.cuda.device_count()}" if local.isdigit() else "cuda"


def _load(src: Path, what: str):
    from pdt.geometry.io import load_mesh

    mesh = load_mesh(src)
    if what and mesh.is_point_cloud:
        raise PdtError(f"{src}: is a point cloud: {what}")
    return mesh


def _remesh_one(a, model, src: Path, outs: list[Path]):
    from pdt import api

    mesh = _load(src, "remeshing needs faces")
    res = api.remesh(model, mesh, keypoints=None, num_points=a.points, steps=a.steps, threshold=a.threshold,
                     min_cluster=a.min_cluster, seed=a.seed, target_faces=a.target_faces, feature_snap=a.feature_snap,
                     corners=not a.all_keypoints, max_error=a.max_error, progress=False)
    api.save_remesh(res, outs[0], outs[1])
    return res.notes, (f"{len(mesh.vertices)} vertices -> {len(res.keypoints)} keypoints -> "
                       f"{len(res.mesh.vertices)} vertices, {len(res.mesh.faces)} faces")


def _rig_one(a, model, src: Path, outs: list[Path]):
    from pdt import api

    mesh = _load(src, "a skeleton and skin weights need faces")
    res = api.rig(model, mesh, joints=None, num_points=a.points, steps=a.steps, threshold=a.threshold,
                  min_cluster=a.min_cluster, seed=a.seed, weights=a.weights, progress=False)
    api.save_rig(res, outs[0], a.format, outs[-1])
    return res.notes, f"{len(res.joints)} joints, {len(res.rig.bones)} bones, root {res.rig.names[res.rig.root]!r}"


def _lines_one(a, model, src: Path, outs: list[Path]):
    from pdt import api

    mesh = _load(src, "")
    res = api.extract_lines(model, mesh, points=None, num_points=a.points, steps=a.steps, seed=a.seed,
                            progress=False)
    api.save_lines(res, outs[0], outs[1])
    closed = sum(pl.closed for pl in res.polylines)
    return res.notes, f"{len(res.points)} line points -> {len(res.polylines)} polylines ({closed} closed)"


RUNNERS = {"remesh": _remesh_one, "rig": _rig_one, "lines": _lines_one}
STATUSES = ("ok", "skip", "FAILED")


def _sum_over_shards(counts: dict[str, int]) -> dict[str, int] | None:
    """Under torchrun: wait for every process and sum their counts (torchrun stops the other processes,
    mid-file, as soon as one exits with status 1, so all exit together, with the same status)."""
    import datetime

    import torch
    import torch.distributed as dist

    if not dist.is_available() or "TORCHELASTIC_RUN_ID" not in os.environ or "MASTER_ADDR" not in os.environ:
        return None  # not torchrun (which stops every process when one dies): no waiting on the others
    try:
        dist.init_process_group("gloo", timeout=datetime.timedelta(days=7))
        try:
            total = torch.tensor([counts[k] for k in STATUSES], dtype=torch.int64)
            dist.all_reduce(total)
        finally:
            dist.destroy_process_group()
    except Exception as exc:  # noqa: BLE001 (this process's work is done: report it alone)
        print(f"note: cannot reach the other torchrun processes ({_reason(exc, Path())}); "
              "this summary is this process's alone", file=sys.stderr)
        return None
    return dict(zip(STATUSES, total.tolist()))


def _reason(exc: BaseException, src: Path) -> str:
    """One line: a PdtError's text (without a leading `<input>: `), else the exception's type and text."""
    text = str(exc) if isinstance(exc, PdtError) else f"{type(exc).__name__}: {exc}"
    text = " ".join(text.split()) or type(exc).__name__
    prefix = f"{src}: "
    text = text[len(prefix):] if text.startswith(prefix) else text
    return text if len(text) <= 300 else text[:297] + "..."


def _batch(a: argparse.Namespace) -> int:
    from tqdm import tqdm

    from pdt.cli.common import task_model
    from pdt.geometry.io import remove_stale_temporaries

    task, out = a.task, Path(a.out)
    a.format = a.format or next(iter(FORMATS[task]))
    log_path = out / LOG_NAME
    check_paths(inputs=[a.checkpoint], folders=[out], files=[log_path])
    jobs = plan(task, a.format, a.inputs, out)
    shard = a.shard or default_shard()
    mine = select_shard(jobs, shard)
    a.device = _device(a)
    pending = [src for src, outs in mine if not all(p.exists() for p in outs)]
    model = task_model(a, task) if pending else None  # once, before any input; not at all when all are done
    out.mkdir(parents=True, exist_ok=True)
    counts = dict.fromkeys(STATUSES, 0)
    where = f", shard {shard[0]}/{shard[1]}" if shard[1] > 1 else ""
    with open(log_path, "a", encoding="utf-8") as log:
        log.write(f"# {time.strftime('%Y-%m-%d %H:%M:%S')} pdt batch {task}: {len(mine)} of {len(jobs)} "
                  f"inputs{where}, {len(pending)} to do\n")
        log.flush()
        bar = tqdm(mine, desc=f"batch {task}", unit="file", file=sys.stderr, disable=a.quiet, dynamic_ncols=True)
        for src, outs in bar:
            t0 = time.perf_counter()
            notes: list[str] = []
            if all(p.exists() for p in outs):
                status, message = "skip", f"done already: {outs[0]}"
            else:
                try:
                    notes, message = RUNNERS[task](a, model, src, outs)
                    status, message = "ok", f"{message}; wrote {outs[0]}"
                except Exception as exc:  # noqa: BLE001 (any failure of one input is that input's, not the run's)
                    status, message = "FAILED", _reason(exc, src)
                    for p in outs:  # what a killed earlier try of this input may have left
                        remove_stale_temporaries(p.parent, p.name)
            counts[status] += 1
            line = f"{status}  {src}  {time.perf_counter() - t0:.1f}s  {message}"
            tqdm.write(line, file=sys.stdout)
            sys.stdout.flush()
            log.write(line + "\n")
            log.flush()
            if not a.quiet:
                for note in notes:
                    tqdm.write(f"note: {src}: {note}", file=sys.stderr)
        bar.close()
        summary = f"{counts['ok']} ok, {counts['skip']} skipped, {counts['FAILED']} failed"
        log.write(f"# {summary}{where}\n")
    total = _sum_over_shards(counts) if a.shard is None and shard[1] > 1 else None
    if total is not None:
        where += f"; all {shard[1]} shards: {total['ok']} ok, {total['skip']} skipped, {total['FAILED']} failed"
    print(summary + (f" ({len(mine)} of {len(jobs)} inputs{where})" if where else "") + f"; log {log_path}")
    return 1 if (total or counts)["FAILED"] else 0


def add_parser(sub) -> None:
    """Add the `batch` verb and its three tasks to the `pdt` subparsers `sub`."""
    b = sub.add_parser("batch", help="remesh, rig or extract lines of many files", description=(
        "Run remesh, rig or lines over many inputs with the model loaded once. Each input's outputs go to "
        "DIR/<relative name>.<ext> with that verb's side files, all or none; inputs whose outputs exist are "
        "skipped, so rerunning a killed batch resumes it. A failed input is logged and skipped. Writes one line "
        "per input (ok|skip|FAILED, time, message) to stdout and DIR/batch.log; exit status 1 if any failed."))
    bsub = b.add_subparsers(dest="task", required=True)
    helps = {"remesh": "dense meshes -> low-poly meshes (as pdt remesh)",
             "rig": "characters -> joints, skeletons and skin weights (as pdt rig)",
             "lines": "garments -> seam and boundary polylines (as pdt lines)"}
    for task, formats in FORMATS.items():
        t = bsub.add_parser(task, help=helps[task], description=f"pdt {task} over many files: {helps[task]}.")
        t.add_argument("inputs", nargs="+", metavar="INPUT",
                       help="mesh files, folders (searched recursively, DIR excluded) or list files (one path a line)")
        t.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder")
        t.add_argument("--checkpoint", default=None, help=f"a {task} checkpoint (default: the built-in one)")
        t.add_argument("--format", default=None, choices=list(formats),
                       help=f"output format (default: {next(iter(formats))})")
        t.add_argument("--steps", type=STEPS, default=None)
        t.add_argument("--points", type=POINTS, default=None, help="reference points N (default: the checkpoint's)")
        if task != "lines":
            t.add_argument("--threshold", type=POSITIVE, default=None, help="clustering radius in the unit-box frame")
            t.add_argument("--min-cluster", type=integer(1), default=None,
                           help="drop clusters with fewer points (default: the checkpoint's)")
        if task == "remesh":
            t.add_argument("--target-faces", type=integer(1), default=None, help="stop at this face count")
            t.add_argument("--feature-snap", type=real(0.0), default=None, metavar="R",
                           help="as pdt remesh --feature-snap (default: 0.08)")
            t.add_argument("--max-error", type=real(0.0, 1.0), default=0.01, metavar="E",
                           help="as pdt remesh --max-error (default 0.01; 0: no bound)")
            t.add_argument("--all-keypoints", action="store_true", help="as pdt remesh --all-keypoints")
        if task == "rig":
            t.add_argument("--weights", default="heat", choices=["heat", "distance"], help="skin weights")
        t.add_argument("--seed", type=SEED, default=0)
        t.add_argument("--shard", type=shard_spec, default=None, metavar="I/K",
                       help="process the sorted inputs i with i %% K == I (default under torchrun: RANK/WORLD_SIZE)")
        t.add_argument("--device", default="cpu", choices=["cpu", "cuda"],
                       help="cuda under torchrun: the process's LOCAL_RANK GPU")
        t.add_argument("--quiet", action="store_true", help="no progress bar or notes")
        t.set_defaults(fn=_batch)
