"""Remeshing evaluation (paper Table 1): PDT and baselines through one harness.

Per artist mesh: the mesh is normalised to the unit box and densified (winding number + marching
cubes), so that no method can read the artist's vertices off its input. Every method remeshes the
dense input; outputs are compared with the input on 8192-point samples (CD, MMD, COV, 1-NNA), by
#V / #F, and with the artist mesh by the share of artist vertices recovered within `tolerance`
and the share of output vertices within `tolerance` of an artist vertex.

Methods: `pdt` (needs a checkpoint), `qem` (plain QEM), `isotropic` (Botsch-Kobbelt isotropic
remeshing, gpytoolbox, with the edge length that gives the face count), `voxel` (voxel remesh then
decimation, as Blender's remesh does: the dense input re-voxelised at a coarse resolution, then
QEM), `cvt` (ACVD's approximate centroidal Voronoi clustering, the `pyacvd` optional extra),
`artist` (the artist mesh itself: the reference row) and `oracle` (PDT's pipeline with a perfect
denoiser, see `oracle_keypoints`: the ceiling of the clustering, snapping and constrained QEM that
follow the network, at the same number of points, threshold and minimum cluster size), and `refsnap`
(the pipeline with no network: PDT's reference points themselves feature-snapped, clustered and
remeshed as pdt's transformed points are; what the network adds is pdt's lead over it). Baselines
that take a size get the face count of PDT's output for that shape, or the oracle's when PDT is not
run, or the artist's when neither is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pdt.errors import PdtError
from pdt.evaluation.report import write_report
from pdt.evaluation.metrics import CONVENTIONS, chamfer, keypoint_recovery, mmd_cov_1nna
from pdt.geometry.densify import densify_closed_or_shell
from pdt.geometry.io import Mesh
from pdt.geometry.sampling import sample_surface
from pdt.remesh.baselines import (cvt_remesh, isotropic_remesh, oracle_keypoints, qem_remesh, refsnap_keypoints,
                                  voxel_remesh)

BASELINES = ("qem", "isotropic", "voxel", "cvt", "artist", "oracle", "refsnap")
METRICS = ("CD", "MMD", "COV", "1-NNA", "V", "F", "artist_recall", "artist_precision")


@dataclass
class EvalOptions:
    resolution: int = 128  # densify grid of the inputs
    max_error: float = 0.01  # pdt, oracle and refsnap: pdt remesh's fidelity bound (0: the keypoints alone)
    voxel_resolution: int = 40  # the voxel baseline's grid
    samples: int = 8192  # surface samples for CD / MMD / COV / 1-NNA
    tolerance: float = 0.02  # artist-vertex recovery tolerance (unit box)
    num_points: int = 8192  # PDT reference points
    steps: int | None = None  # PDT sampling steps (None: the checkpoint's)
    seed: int = 0
    figures: int = 3  # comparison pictures (input and every method) for the first K shapes
    threshold: float | None = None  # clustering radius of pdt and oracle (None: the checkpoint's, else 0.02)
    min_cluster: int | None = None  # their minimum cluster size (None: the checkpoint's, else 1)
    feature_snap: float | None = None  # pdt's feature snapping radius (None: pdt.remesh.app.FEATURE_SNAP)
    corners: bool = True  # pdt and refsnap keep only keypoints at corners (pdt.remesh's `corners`)


def _measure(out: Mesh, dense: Mesh, artist_vertices: np.ndarray, o: EvalOptions, rng) -> dict[str, float]:
    so = sample_surface(out.vertices, out.faces, o.samples, rng)[0]
    si = sample_surface(dense.vertices, dense.faces, o.samples, rng)[0]
    rec = keypoint_recovery(out.vertices, artist_vertices, o.tolerance)
    m = {"CD": chamfer(so, si), **mmd_cov_1nna(so, si), "V": len(out.vertices), "F": len(out.faces),
         "artist_recall": rec["recall"], "artist_precision": rec["precision"]}
    return m


def clustering_options(model, o: EvalOptions) -> tuple[float, int]:
    """(threshold, min_cluster) of pdt and oracle: the options', else the checkpoint's, else the defaults."""
    from pdt.config import SampleConfig

    sc = model.config.sample if model is not None else SampleConfig()
    return (o.threshold if o.threshold is not None else sc.threshold,
            o.min_cluster if o.min_cluster is not None else sc.min_cluster)


def evaluate_shape(artist: Mesh, methods: list[str], model, o: EvalOptions) -> dict[str, dict[str, float]]:
    """artist: a unit-box artist mesh. Returns method -> metrics."""
    return evaluate_shape_outputs(artist, methods, model, o)[0]


def densify_artist(artist: Mesh, resolution: int) -> Mesh:
    """The evaluation's input: the artist mesh re-meshed densely (winding number + marching cubes at
    `resolution`), so that no method can read the artist's vertices off it."""
    return Mesh(*densify_closed_or_shell(artist.vertices, artist.faces, resolution))


def evaluate_shape_outputs(artist: Mesh, methods: list[str], model, o: EvalOptions):
    """(method -> metrics, the densified input, method -> output mesh)."""
    from pdt.remesh.app import remesh

    rng = np.random.default_rng(o.seed)
    dense = densify_artist(artist, o.resolution)
    outputs: dict[str, Mesh] = {}
    threshold, min_cluster = clustering_options(model, o)
    if "pdt" in methods:
        outputs["pdt"] = remesh(dense, model=model, num_points=o.num_points, steps=o.steps, threshold=threshold,
                                min_cluster=min_cluster, seed=o.seed, feature_snap=o.feature_snap,
                                corners=o.corners, max_error=o.max_error).mesh
    if "oracle" in methods:
        kp = oracle_keypoints(dense, artist.vertices, threshold, min_cluster, o.num_points, o.seed)
        outputs["oracle"] = remesh(dense, keypoints=kp, max_error=o.max_error).mesh
    if "refsnap" in methods:
        kp = refsnap_keypoints(dense, threshold, min_cluster, o.num_points, o.seed, o.feature_snap, o.corners)
        outputs["refsnap"] = remesh(dense, keypoints=kp, max_error=o.max_error).mesh
    target = len(next((outputs[m] for m in ("pdt", "oracle") if m in outputs), artist).faces)
    if "qem" in methods:
        outputs["qem"] = qem_remesh(dense, target)
    if "isotropic" in methods:
        outputs["isotropic"] = isotropic_remesh(dense, target)
    if "cvt" in methods:
        outputs["cvt"] = cvt_remesh(dense, target)
    if "voxel" in methods:
        outputs["voxel"] = voxel_remesh(dense, target, o.voxel_resolution)
    if "artist" in methods:
        outputs["artist"] = artist
    return {name: _measure(mesh, dense, artist.vertices, o, rng) for name, mesh in outputs.items()}, dense, outputs


def evaluate(paths: list[Path], methods: list[str], model, o: EvalOptions, report: Path, root: Path | None = None,
             progress: bool = True) -> dict[str, dict[str, float]]:
    """Evaluate every artist mesh in `paths`; write REPORT.md and REPORT.csv; return method -> mean metrics."""
    from pdt.data.artist import load_artist_mesh

    rows, skipped, pictures = [], {}, []
    for path in tqdm(paths, desc="evaluate remesh", disable=not progress, dynamic_ncols=True):
        try:
            shape = load_artist_mesh(path, root=root)
            results, dense, outputs = evaluate_shape_outputs(Mesh(shape.vertices, shape.faces), methods, model, o)
        except PdtError as e:  # one bad file must not end the run: it is listed in the report
            skipped[str(path)] = str(e)
            continue
        rows += [{"shape": shape.name, "method": m, **vals} for m, vals in results.items()]
        if len(pictures) < o.figures:
            from pdt.viz.render import report_figure

            panels = [(f"input ({len(dense.faces)} F)", dense)] + [
                (f"{m} ({len(mesh.faces)} F)", mesh) for m, mesh in outputs.items()]
            pictures.append(report_figure(report, shape.name, figures=panels, alt=f"{shape.name}: methods side by side",
                                          size=(300 * len(panels), 320), ncols=len(panels)))
    if not rows:
        raise PdtError(f"no shape could be evaluated; first problem: {next(iter(skipped.values()), 'none')}")
    means = {m: {k: float(np.mean([r[k] for r in rows if r["method"] == m])) for k in METRICS}
             for m in methods if any(r["method"] == m for r in rows)}
    write_report(report, _markdown(means, len(paths) - len(skipped), o, report.with_suffix(".csv").name, model),
                 rows, METRICS, pictures, skipped)
    return means


def _fmt(k: str, v: float) -> str:
    if k in ("V", "F"):
        return f"{v:.0f}"
    if k in ("CD", "MMD"):
        return f"{v * 100:.2f}e-2" if math.isfinite(v) else "inf"
    return f"{v:.3f}"


def _markdown(means: dict, n: int, o: EvalOptions, csv_name: str, model=None) -> str:
    head = "| method | " + " | ".join(METRICS) + " |\n|---|" + "---|" * len(METRICS) + "\n"
    body = "".join(f"| {m} | " + " | ".join(_fmt(k, v[k]) for k in METRICS) + " |\n" for m, v in means.items())
    from pdt.remesh.app import FEATURE_SNAP

    threshold, min_cluster = clustering_options(model, o)
    snap = o.feature_snap if o.feature_snap is not None else FEATURE_SNAP
    kept = ("; only the keypoints at corners of the input are kept, where it has corners" if o.corners
            else "; every keypoint is kept")
    who = " and ".join(m for m in ("pdt", "refsnap") if m in means)
    snapping = (f"{who}: keypoints are moved onto the nearest corner or crease of the input within {snap:g} before "
                f"they are snapped to its vertices{kept}. " if snap > 0 else f"{who}: keypoints are snapped to the "
                "nearest input vertices without feature snapping. ") if who else ""
    oracle = (f"oracle: PDT's pipeline with a perfect denoiser (each of the {o.num_points} reference points moved "
              f"to its nearest artist vertex, clustered at threshold {threshold:g} with at least {min_cluster} "
              f"points, snapped, constrained QEM). " if "oracle" in means else "")
    return (f"# Remeshing evaluation ({n} shapes)\n\nConventions: {CONVENTIONS} Inputs: artist meshes densified "
            f"at resolution {o.resolution} (winding number + marching cubes); {o.samples} surface samples per "
            f"mesh; artist recall/precision at {o.tolerance}. Baselines get PDT's face count per shape (the "
            f"oracle's without PDT, the artist's without either). {snapping}{oracle}Per-shape values: {csv_name}.\n\n"
            + head + body)
