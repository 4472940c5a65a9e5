"""Joint prediction against baselines through one harness (paper Table 2).

Every character is loaded, normalised to the unit box by its mesh, and its ground truth is its
deforming joints with near-duplicates merged (0.0025). Methods:
  pdt         PDT with inward SGA, clustered (needs a joints checkpoint);
  regression  the paper's feed-forward PVCNN regression of F(p), clustered the same way (a
              checkpoint trained with model.kind=regression on the same data);
  skeleton    classical curve-skeleton joints (branch points, end points and points along the
              branches; see pdt.rigging.baselines).
  teasar      TEASAR's curve skeleton (skeletor, the optional GPL extra pdt[skeletor]), its joints
              taken the same way.
Bones: PDT and regression joints are connected by pdt's skeleton assembly; the skeleton baseline
has its own bones; the ground truth bones are the rig's hierarchy. All distances in the unit-box
frame of the character's mesh.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pdt.errors import PdtError
from pdt.evaluation.report import write_report


METRICS = ("CD-J2J", "CD-J2B", "CD-B2B", "IoU", "precision", "recall", "#joints", "#true")
TIGHT = ("IoU", "precision", "recall")  # repeated at each extra tolerance as "IoU@0.05", ...
METHODS = ("pdt", "regression", "skeleton", "teasar")


@dataclass
class JointsEvalOptions:
    num_points: int | None = None  # reference points (default: the checkpoint's)
    steps: int | None = None
    seed: int = 0
    tolerance: float = 0.1  # Hungarian hit radius (method notes)
    extra_tolerances: tuple[float, ...] = (0.05,)  # IoU/precision/recall also reported at these radii
    threshold: float | None = None  # clustering radius (default: the checkpoint's)
    min_cluster: int | None = None  # smallest cluster kept (default: the checkpoint's)
    skeleton_method: str = "wavefront"
    figures: int = 3  # pictures (truth and every method) for the first K characters


def _gt_bones(rig) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth joints (all, unit frame) and their bones (parent, child)."""
    return rig.joints, rig.bones


def predict(method: str, shape, models: dict, o: JointsEvalOptions) -> tuple[np.ndarray, np.ndarray | None]:
    """One method on one unit-box character Shape -> (joints (K, 3), bones (B, 2) or None)."""
    from pdt.geometry.io import Mesh

    mesh = Mesh(shape.vertices, shape.faces)
    if method in ("pdt", "regression"):
        from pdt.pipeline import sample
        from pdt.rigging.bones import connect_joints

        res = sample(models[method], mesh, num_points=o.num_points, steps=o.steps,
                     sga="inward" if method == "pdt" else "none", seed=o.seed, threshold=o.threshold,
                     min_cluster=o.min_cluster)
        if not len(res.structure):
            return res.structure, None
        rig = connect_joints(res.structure, shape.vertices, shape.faces)  # joints come back in tree (BFS) order
        return rig.joints, rig.bones
    if method in ("skeleton", "teasar"):
        from pdt.rigging.baselines import skeletonize_joints

        return skeletonize_joints(shape.vertices, shape.faces, method=o.skeleton_method if method == "skeleton" else "teasar")
    raise PdtError(f"unknown joints method {method!r}; use one of {', '.join(METHODS)}")


def measure(joints: np.ndarray, bones: np.ndarray | None, shape, rig, o: JointsEvalOptions) -> dict[str, float]:
    from pdt.evaluation.joint_metrics import bone_metrics, joint_metrics

    m = joint_metrics(joints, shape.targets, tolerance=o.tolerance)
    out = {"CD-J2J": m["CD-J2J"], "IoU": m["IoU"], "precision": m["precision"], "recall": m["recall"],
           "#joints": float(len(joints)), "#true": float(len(shape.targets))}
    for tol in o.extra_tolerances:
        mt = joint_metrics(joints, shape.targets, tolerance=tol)
        out.update({f"{k}@{tol:g}": mt[k] for k in TIGHT})
    gj, gb = _gt_bones(rig)
    if bones is not None and len(bones) and len(gb):
        b = bone_metrics(joints, bones, gj, gb)
        out["CD-J2B"], out["CD-B2B"] = b["CD-J2B"], b["CD-B2B"]
    else:
        out["CD-J2B"] = out["CD-B2B"] = float("nan")
    return out


def evaluate(characters: list, methods: list[str], models: dict, o: JointsEvalOptions, report: Path,
             progress: bool = True, source: str = "") -> dict[str, dict[str, float]]:
    """characters: [(Shape, Rig)] in the unit-box frame. Writes REPORT.md and REPORT.csv."""
    rows, skipped, pictures = [], {}, []
    for shape, rig in tqdm(characters, desc="evaluate joints", disable=not progress, dynamic_ncols=True):
        panels = [("truth", _skeleton_scene(shape, rig.joints, rig.bones))]
        for method in methods:
            try:
                joints, bones = predict(method, shape, models, o)
                vals = measure(joints, bones, shape, rig, o)
            except PdtError as e:  # listed in the report; one failing shape must not end the run
                skipped[f"{shape.name} ({method})"] = str(e)
                continue
            rows.append({"shape": shape.name, "method": method, **vals})
            panels.append((f"{method} (IoU {vals['IoU']:.0%})", _skeleton_scene(shape, joints, bones)))
        if len(pictures) < o.figures and len(panels) > 1:
            from pdt.viz.render import report_figure

            pictures.append(report_figure(report, shape.name, figures=panels, alt=f"{shape.name}: joints and bones",
                                          size=(300 * len(panels), 340), ncols=len(panels), view="iso", wireframe=False))
    if not rows:
        raise PdtError(f"no character could be evaluated; first problem: {next(iter(skipped.values()), 'none')}")
    metrics = metric_names(o)
    means = {}
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        if mine:
            means[m] = {k: float(np.nanmean([r[k] for r in mine])) if not all(math.isnan(r[k]) for r in mine)
                        else float("nan") for k in metrics}
    write_report(report, _markdown(means, len(characters), o, report.with_suffix(".csv").name, source), rows, metrics,
                 pictures, skipped)
    return means


def metric_names(o: JointsEvalOptions) -> tuple[str, ...]:
    return METRICS + tuple(f"{k}@{tol:g}" for tol in o.extra_tolerances for k in TIGHT)


def _skeleton_scene(shape, joints, bones):
    from pdt.viz.scene import Scene

    sc = Scene()
    sc.add_mesh("mesh", shape.vertices, shape.faces)
    if len(joints):
        sc.add_points("joints", joints, style="spheres", xray=True)
        if bones is not None and len(bones):
            sc.add_segments("bones", joints, bones, xray=True, joints=True)
    return sc


def _fmt(k: str, v: float) -> str:
    if math.isnan(v):
        return "-"
    if k.startswith("#"):
        return f"{v:.1f}"
    if k.startswith("CD"):
        return f"{v * 100:.2f}e-2" if math.isfinite(v) else "inf"
    return f"{v * 100:.1f}%"


def _markdown(means: dict, n: int, o: JointsEvalOptions, csv_name: str, source: str) -> str:
    from pdt.evaluation.joint_metrics import CONVENTIONS

    metrics = metric_names(o)
    head = "| method | " + " | ".join(metrics) + " |\n|---|" + "---|" * len(metrics) + "\n"
    body = "".join(f"| {m} | " + " | ".join(_fmt(k, v[k]) for k in metrics) + " |\n" for m, v in means.items())
    return (f"# Joint prediction evaluation ({n} characters{', ' + source if source else ''})\n\n"
            f"Conventions: {CONVENTIONS} Ground truth: the deforming joints, merged within 0.0025; hits at "
            f"{o.tolerance} by Hungarian matching (columns @r: hits within r). Clustering: threshold "
            f"{o.threshold if o.threshold is not None else 'of the checkpoint'}, min cluster "
            f"{o.min_cluster if o.min_cluster is not None else 'of the checkpoint'}; sampling steps "
            f"{o.steps or 'of the checkpoint'}; reference points {o.num_points or 'of the checkpoint'}. Means over characters (CD-J2B/B2B over those with bones). "
            f"Per-shape values: {csv_name}.\n\n" + head + body)
