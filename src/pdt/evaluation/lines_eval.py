"""Feature lines against a classical baseline through one harness (paper 6.4.4 and its density test).

Every garment is normalised to the unit box; its ground truth is dense samples on its seams and
boundary loops. Methods: `pdt@N` runs PDT with N reference points (several N measure the paper's
density generalisation: trained at 2048, run at 4096 and 8192) and scores the deduplicated line
points; `sharp` is the classical baseline (mesh boundaries, dihedral-angle sharp edges and crest
lines, sampled by length). Distances in the unit-box frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pdt.errors import PdtError
from pdt.evaluation.report import write_report
from pdt.evaluation.line_metrics import DEFAULT_TOLERANCES, line_metrics, tolerance_key
from pdt.geometry.io import Mesh


@dataclass
class LinesEvalOptions:
    points: list[int] = field(default_factory=lambda: [2048])  # PDT reference-point counts
    steps: int | None = None
    seed: int = 0
    tolerances: tuple[float, ...] = DEFAULT_TOLERANCES
    sharp_angle: float = 30.0
    figures: int = 3  # pictures (truth and every method) for the first K garments


def metric_names(o: LinesEvalOptions) -> list[str]:
    per_tol = [tolerance_key(k, t) for t in o.tolerances for k in ("precision", "recall", "F")]
    return ["CD", *per_tol, "#points", "#polylines"]


def evaluate_shape(shape, methods: list[str], model, o: LinesEvalOptions) -> dict[str, dict[str, float]]:
    return evaluate_shape_outputs(shape, methods, model, o)[0]


def evaluate_shape_outputs(shape, methods: list[str], model, o: LinesEvalOptions):
    """(method -> metrics, method -> predicted line points)."""
    from pdt.lines.app import extract_lines
    from pdt.lines.baselines import sharp_edge_lines
    from pdt.lines.polylines import extract_polylines

    mesh = Mesh(shape.vertices, shape.faces)
    out, points = {}, {}
    for method in methods:
        if method == "pdt":
            for n in o.points:
                res = extract_lines(mesh, model=model, num_points=n, steps=o.steps, seed=o.seed)
                m = line_metrics(res.points, shape.targets, o.tolerances)
                out[f"pdt@{n}"] = dict(m, **{"#points": float(len(res.points)), "#polylines": float(len(res.polylines))})
                points[f"pdt@{n}"] = res.points
                if res.boundary_polylines:  # the same sample, the network's points alone (no mesh boundaries)
                    net = res.network_points
                    m = line_metrics(net, shape.targets, o.tolerances)
                    n_lines = len(extract_polylines(net)) if len(net) > 1 else 0
                    out[f"pdt-net@{n}"] = dict(m, **{"#points": float(len(net)), "#polylines": float(n_lines)})
                    points[f"pdt-net@{n}"] = net
        elif method == "boundary":
            from pdt.geometry.normalize import fit_unit_box
            from pdt.lines.boundary import boundary_chains, resample_chain

            norm = fit_unit_box(shape.vertices)
            chains = [norm.apply(c) for c in boundary_chains(shape.vertices, shape.faces)]
            total = sum(float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum()) for c in chains)
            pts = norm.undo(np.concatenate([resample_chain(c, total / 2048) for c in chains])) if total > 0 else np.zeros((0, 3))
            out["boundary"] = dict(line_metrics(pts, shape.targets, o.tolerances),
                                   **{"#points": float(len(pts)), "#polylines": float(len(chains))})
            points["boundary"] = pts
        elif method == "sharp":
            pts = sharp_edge_lines(shape.vertices, shape.faces, angle_deg=o.sharp_angle, samples=2048, rng=o.seed)
            m = line_metrics(pts, shape.targets, o.tolerances) if len(pts) else line_metrics(
                np.zeros((0, 3)), shape.targets, o.tolerances)
            lines = extract_polylines(pts) if len(pts) > 1 else []
            out["sharp"] = dict(m, **{"#points": float(len(pts)), "#polylines": float(len(lines))})
            points["sharp"] = pts
        else:
            raise PdtError(f"unknown lines method {method!r}; use pdt, sharp or boundary")
    return out, points


def evaluate(shapes: list, methods: list[str], model, o: LinesEvalOptions, report: Path, progress: bool = True,
             source: str = "") -> dict[str, dict[str, float]]:
    names = metric_names(o)
    rows, skipped, pictures = [], {}, []
    for shape in tqdm(shapes, desc="evaluate lines", disable=not progress, dynamic_ncols=True):
        try:
            results, points = evaluate_shape_outputs(shape, methods, model, o)
        except PdtError as e:
            skipped[shape.name] = str(e)
            continue
        rows += [{"shape": shape.name, "method": m, **{k: v[k] for k in names}} for m, v in results.items()]
        if len(pictures) < o.figures:
            from pdt.viz.render import report_figure

            panels = [("truth", _points_scene(shape, shape.targets))] + [
                (f"{m} (F@0.01 {results[m]['F@0.01']:.2f})", _points_scene(shape, p)) for m, p in points.items()]
            pictures.append(report_figure(report, shape.name, figures=panels, alt=f"{shape.name}: line points",
                                          size=(300 * len(panels), 340), ncols=len(panels), view="iso", wireframe=False))
    if not rows:
        raise PdtError(f"no garment could be evaluated; first problem: {next(iter(skipped.values()), 'none')}")
    order = list(dict.fromkeys(r["method"] for r in rows))
    means = {m: {k: float(np.mean([r[k] for r in rows if r["method"] == m])) for k in names} for m in order}
    write_report(report, _markdown(means, names, len(shapes) - len(skipped), o, report.with_suffix(".csv").name, source), rows, names, pictures, skipped)
    return means


def _points_scene(shape, points):
    from pdt.viz.scene import Scene

    sc = Scene()
    sc.add_mesh("mesh", shape.vertices, shape.faces)
    if len(points):
        sc.add_points("line points", points, size=0.5)
    return sc


def _fmt(k: str, v: float) -> str:
    if k.startswith("#"):
        return f"{v:.0f}"
    if k == "CD":
        return f"{v * 100:.2f}e-2" if math.isfinite(v) else "inf"
    return f"{v:.3f}"


def _markdown(means, names, n, o: LinesEvalOptions, csv_name: str, source: str) -> str:
    from pdt.evaluation.line_metrics import CONVENTIONS

    head = "| method | " + " | ".join(names) + " |\n|---|" + "---|" * len(names) + "\n"
    body = "".join(f"| {m} | " + " | ".join(_fmt(k, v[k]) for k in names) + " |\n" for m, v in means.items())
    return (f"# Feature-line evaluation ({n} garments{', ' + source if source else ''})\n\nConventions: {CONVENTIONS} "
            f"Ground truth: 2048 samples on the seams and boundary loops. pdt@N: PDT with N reference points "
            f"(surface SGA), points deduplicated within 0.002, with the mesh's own boundaries taken from the mesh "
            f"where the checkpoint's sample.line_boundary is on (pdt-net@N: the same sample, the network's points "
            f"alone). boundary: the mesh's open and non-manifold edges alone, 2048 samples by length. sharp: "
            f"boundaries + dihedral > {o.sharp_angle:g} deg + crest edges. Per-shape values: {csv_name}.\n\n" + head + body)
