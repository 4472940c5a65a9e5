"""`pdt evaluate remesh|joints|lines`: the paper's tables against baselines (part of the `pdt` command,
see pdt.cli). Each handler writes a markdown report with a per-shape CSV beside it."""
from __future__ import annotations

import argparse
from pathlib import Path

from pdt.cli.checks import NON_NEGATIVE, POINTS, POSITIVE, SEED, STEPS, check_paths, integer, real
from pdt.errors import PdtError
from pdt.geometry.io import OutputSet


def _report_files(report: Path) -> list[Path]:
    """REPORT.md and the REPORT.csv beside it: two files (so -o REPORT.csv is refused)."""
    return [report, report.with_suffix(".csv")]


def _model(path, task: str, a: argparse.Namespace):
    """The checkpoint at `path` (None: None), refused when trained for another task or when --steps
    or --points exceed it."""
    from pdt import api
    from pdt.shipped import check_task

    if not path:
        return None
    model = api.load(path, device=a.device)
    check_task(model, task, path)
    points = getattr(a, "points", None)
    api.check_sample_options(model, steps=a.steps, num_points=points if isinstance(points, int) else None,
                             threshold=getattr(a, "threshold", None), min_cluster=getattr(a, "min_cluster", None),
                             seed=a.seed)
    return model


def _evaluate(a: argparse.Namespace) -> int:
    from pdt.data.artist import find_meshes
    from pdt.evaluation.remesh_eval import EvalOptions, evaluate

    report = Path(a.out)
    check_paths(inputs=[a.data, a.checkpoint], files=_report_files(report))
    model = _model(a.checkpoint, "remesh", a)
    if a.split_file:
        from pdt.data.splits import split_mesh_paths

        paths = split_mesh_paths(a.data, a.split_file, a.split)[: a.limit]
    else:
        paths = find_meshes(a.data)[: a.limit]
    if not paths:
        raise PdtError(f"--data {a.data}: no meshes found")
    check_paths(inputs=paths, files=_report_files(report))
    methods = (["pdt"] if a.checkpoint else []) + list(a.baseline or ["qem", "isotropic", "voxel", "artist"])
    o = EvalOptions(resolution=a.resolution, num_points=a.points, steps=a.steps, seed=a.seed,
                    threshold=a.threshold, min_cluster=a.min_cluster, feature_snap=a.feature_snap,
                    corners=not a.all_keypoints, max_error=a.max_error)
    with OutputSet() as tx:
        tx.mkdir(report.parent)
        means = evaluate(paths, methods, model, o, report, root=Path(a.data) if Path(a.data).is_dir() else None,
                         progress=not a.quiet)
    print(report.read_text())
    print(f"wrote {report} and {report.with_suffix('.csv')} ({len(paths)} shapes, methods {', '.join(means)})")
    return 0


def _evaluate_joints(a: argparse.Namespace) -> int:
    from pdt.data.rigged import rigged_characters
    from pdt.evaluation.joints_eval import JointsEvalOptions, evaluate

    report = Path(a.out)
    check_paths(inputs=[a.data, a.checkpoint, a.regression], files=_report_files(report))
    models = {}
    if a.checkpoint:
        models["pdt"] = _model(a.checkpoint, "rig", a)
    if a.regression:
        models["regression"] = _model(a.regression, "rig", a)
        if models["regression"].config.model.kind != "regression":
            raise PdtError(f"--regression {a.regression}: not a regression checkpoint (model.kind is "
                           f"{models['regression'].config.model.kind!r})")
    chars = []
    if a.data:
        chars += rigged_characters(a.data, split=a.split, seed=a.data_seed, test_fraction=a.test_fraction,
                                   val_fraction=a.val_fraction, split_file=a.split_file)
    if a.procedural:
        from pdt.data.characters import characters

        if a.procedural_seed == 0:
            raise PdtError("--procedural-seed 0 is the training characters' seed (data.seed); pick another")
        chars += [(s, r) for s, r in characters(a.procedural, a.procedural_seed)]
    if not chars:
        raise PdtError("give --data (rigged characters) and/or --procedural N (unseen procedural characters)")
    chars = chars[: a.limit]
    methods = list(models) + list(a.baseline or ["skeleton"])
    o = JointsEvalOptions(num_points=a.points, steps=a.steps, seed=a.seed, tolerance=a.tolerance,
                          extra_tolerances=tuple(a.tight or ()), threshold=a.threshold, min_cluster=a.min_cluster)
    source = ", ".join(x for x in (f"{a.data}" + (f" ({a.split} of {a.split_file})" if a.split_file else "")
                                   if a.data else "", f"{a.procedural} procedural characters of seed "
                                   f"{a.procedural_seed}" if a.procedural else "") if x)
    with OutputSet() as tx:
        tx.mkdir(report.parent)
        means = evaluate(chars, methods, models, o, report, progress=not a.quiet, source=source)
    print(report.read_text())
    print(f"wrote {report} and {report.with_suffix('.csv')} ({len(chars)} characters, methods {', '.join(means)})")
    return 0


def _evaluate_lines(a: argparse.Namespace) -> int:
    from pdt.data.garments import garment_shapes
    from pdt.evaluation.lines_eval import LinesEvalOptions, evaluate

    report = Path(a.out)
    check_paths(inputs=[a.data, a.checkpoint], files=_report_files(report))
    if not a.data and not a.procedural:
        raise PdtError("give --data (GarmentCode garments) and/or --procedural N (unseen procedural garments)")
    if a.procedural and a.procedural_seed == 0:
        raise PdtError("--procedural-seed 0 is the training garments' seed (data.seed); pick another")
    model = _model(a.checkpoint, "lines", a)
    shapes = garment_shapes(a.data, seed=a.seed) if a.data else []
    if a.procedural:
        from pdt.data.procedural_garments import garment_shapes_procedural

        shapes += garment_shapes_procedural(a.procedural, seed=a.procedural_seed)
    shapes = shapes[: a.limit]
    source = ", ".join(x for x in (str(a.data) if a.data else "", f"{a.procedural} procedural garments of seed "
                                   f"{a.procedural_seed}" if a.procedural else "") if x)
    methods = (["pdt"] if model else []) + list(a.baseline or ["sharp"])
    o = LinesEvalOptions(points=a.points or [model.config.data.num_points if model else 2048], steps=a.steps,
                         seed=a.seed)
    with OutputSet() as tx:
        tx.mkdir(report.parent)
        means = evaluate(shapes, methods, model, o, report, progress=not a.quiet, source=source)
    print(report.read_text())
    print(f"wrote {report} and {report.with_suffix('.csv')} ({len(shapes)} garments, methods {', '.join(means)})")
    return 0


def add_parser(sub) -> None:
    """Add the `evaluate` verb and its three tasks to the `pdt` subparsers `sub`."""
    e = sub.add_parser("evaluate", help="evaluate against baselines", description="Evaluate a task against baselines.")
    esub = e.add_subparsers(dest="task", required=True)
    er = esub.add_parser("remesh", help="remeshing, paper Table 1", description=(
        "Densify each artist mesh in --data, remesh it with PDT (given --checkpoint) and the baselines, and write "
        "a Table-1-like markdown report with a per-shape CSV beside it."))
    er.add_argument("--data", required=True, help="folder of artist meshes, a list file, or one mesh")
    er.add_argument("--checkpoint", default=None)
    er.add_argument("--split-file", default=None,
                    help="a fixed split (a shipped name such as lowpoly-v1, or a JSON file) whose names are paths "
                         "under --data without suffix")
    er.add_argument("--split", default="test", choices=["train", "val", "test"],
                    help="with --split-file: which part (default: test)")
    er.add_argument("--baseline", action="append",
                    choices=["qem", "isotropic", "voxel", "cvt", "artist", "oracle", "refsnap"],
                    help="baselines to run (repeatable; default: qem, isotropic, voxel, artist; cvt needs the cvt "
                         "extra; oracle is PDT's pipeline with a perfect denoiser: the ceiling of what follows it; "
                         "refsnap is the pipeline with no network: the reference points feature-snapped)")
    er.add_argument("-o", "--out", required=True, help="REPORT.md (REPORT.csv is written beside it)")
    er.add_argument("--limit", type=integer(1), default=None, help="evaluate only the first K meshes (default: all)")
    er.add_argument("--resolution", type=integer(16, 512), default=128, help="densify resolution of the inputs")
    er.add_argument("--points", type=POINTS, default=8192)
    er.add_argument("--steps", type=STEPS, default=None)
    er.add_argument("--threshold", type=POSITIVE, default=None,
                    help="clustering radius of pdt and oracle (default: the checkpoint's, else 0.02)")
    er.add_argument("--min-cluster", type=integer(1), default=None,
                    help="minimum cluster size of pdt and oracle (default: the checkpoint's, else 1)")
    er.add_argument("--feature-snap", type=NON_NEGATIVE, default=None, metavar="R",
                    help="pdt's feature snapping radius in the unit box (default 0.08; 0: off; see pdt remesh)")
    er.add_argument("--max-error", type=real(0.0, 1.0), default=0.01, metavar="E",
                    help="pdt, oracle and refsnap: the fidelity bound of pdt remesh (default 0.01; 0: the keypoints "
                         "alone, as before the bound)")
    er.add_argument("--all-keypoints", action="store_true",
                    help="pdt and refsnap keep every keypoint, not only those at corners (see pdt remesh)")
    er.add_argument("--seed", type=SEED, default=0)
    er.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    er.add_argument("--quiet", action="store_true")
    er.set_defaults(fn=_evaluate)
    ej = esub.add_parser("joints", help="joint prediction, paper Table 2", description=(
        "Predict the joints of every rigged character in --data with PDT (given --checkpoint), the feed-forward "
        "regression baseline (given --regression) and the classical skeleton baseline, and write a Table-2-like "
        "markdown report with a per-shape CSV beside it."))
    ej.add_argument("--data", default=None, help="folder of glTF skins, or a ModelsResource-RigNetv1 folder")
    ej.add_argument("--split-file", default=None,
                    help="a fixed split (a shipped name such as rigs-v1, or a JSON file) instead of the hash split")
    ej.add_argument("--procedural", type=integer(0, 10000), default=0, metavar="N",
                    help="also evaluate N procedural characters of --procedural-seed (never 0, the training seed)")
    ej.add_argument("--procedural-seed", type=SEED, default=1000)
    ej.add_argument("--split", default="all", choices=["train", "val", "test", "all"],
                    help="RigNet layout: which split file; a glTF folder: the fixed-seed hash split that "
                         "training uses (data.seed, data.test_fraction); default: every character")
    ej.add_argument("--test-fraction", type=real(0.0, 1.0), default=0.1, help="glTF folder: as data.test_fraction in training")
    ej.add_argument("--data-seed", type=SEED, default=0, help="glTF folder: as data.seed in training")
    ej.add_argument("--val-fraction", type=real(0.0, 1.0), default=0.0, help="glTF folder: as data.val_fraction in training")
    ej.add_argument("--checkpoint", default=None, help="a PDT joints checkpoint")
    ej.add_argument("--regression", default=None, help="a checkpoint trained with model.kind=regression")
    ej.add_argument("--baseline", action="append", choices=["skeleton", "teasar"],
                    help="classical baselines (default: skeleton; teasar needs the skeletor extra)")
    ej.add_argument("-o", "--out", required=True, help="REPORT.md (REPORT.csv is written beside it)")
    ej.add_argument("--limit", type=integer(1), default=None, help="evaluate only the first K characters (default: all)")
    ej.add_argument("--tolerance", type=POSITIVE, default=0.1, help="Hungarian hit radius (unit-box frame)")
    ej.add_argument("--tight", type=POSITIVE, nargs="*", default=[0.05],
                    help="also report IoU, precision and recall at these radii (default 0.05)")
    ej.add_argument("--threshold", type=POSITIVE, default=None, help="PDT clustering radius (default: the checkpoint's)")
    ej.add_argument("--min-cluster", type=integer(1), default=None, help="PDT smallest cluster (default: the checkpoint's)")
    ej.add_argument("--points", type=POINTS, default=None)
    ej.add_argument("--steps", type=STEPS, default=None)
    ej.add_argument("--seed", type=SEED, default=0)
    ej.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ej.add_argument("--quiet", action="store_true")
    ej.set_defaults(fn=_evaluate_joints)
    el = esub.add_parser("lines", help="garment feature lines (paper 6.4.4)", description=(
        "Extract the feature lines of every GarmentCode garment in --data with PDT (given --checkpoint, at each "
        "--points N: the density test) and the classical sharp-edge baseline, and write a markdown report with "
        "a per-shape CSV beside it."))
    el.add_argument("--data", default=None, help="folder of garments (*_sim_segmentation.txt beside each mesh)")
    el.add_argument("--procedural", type=integer(0, 10000), default=0, metavar="N",
                    help="also evaluate N procedural garments of --procedural-seed (never 0, the training seed)")
    el.add_argument("--procedural-seed", type=SEED, default=2001)
    el.add_argument("--checkpoint", default=None, help="a lines checkpoint")
    el.add_argument("--baseline", action="append", choices=["sharp", "boundary"], help=(
        "classical baselines (default: sharp): sharp = boundary, sharp and crest edges; boundary = the open and "
        "non-manifold edges alone"))
    el.add_argument("--points", type=POINTS, nargs="+", default=None,
                    help="PDT reference-point counts, e.g. 2048 4096 8192 (default: the checkpoint's)")
    el.add_argument("-o", "--out", required=True, help="REPORT.md (REPORT.csv is written beside it)")
    el.add_argument("--limit", type=integer(1), default=None, help="evaluate only the first K garments (default: all)")
    el.add_argument("--steps", type=STEPS, default=None)
    el.add_argument("--seed", type=SEED, default=0)
    el.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    el.add_argument("--quiet", action="store_true")
    el.set_defaults(fn=_evaluate_lines)
