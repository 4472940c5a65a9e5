"""The inference pipeline below the applications: the model container, model and diffusion
construction, `load` (checkpoint -> model) and `sample` (one shape -> transformed points).

The applications (`pdt.remesh.app`, `pdt.rigging.app`, `pdt.lines.app`), the trainer, evaluation and `pdt.api` all import this module; it
imports none of them, so no import runs back up.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from pdt.checkpoint import load_checkpoint, load_weights, split_prefix
from pdt.config import Config
from pdt.diffusion.ddpm import Diffusion
from pdt.diffusion.guidance import InwardGuidance, SurfaceGuidance
from pdt.diffusion.precond import eps_model
from pdt.diffusion.samplers import respaced_steps, sample as run_sampler
from pdt.diffusion.schedules import get_schedule
from pdt.errors import PdtError
from pdt.geometry.clustering import cluster
from pdt.geometry.io import Mesh, load_mesh
from pdt.geometry.normalize import Normalization, fit_unit_box
from pdt.geometry.normals import estimate_normals
from pdt.geometry.proximity import SurfaceQuery
from pdt.geometry.references import place_references
from pdt.geometry.sampling import sample_surface
from pdt.limits import MAX_POINTS, MAX_SEED
from pdt.models.denoiser import Denoiser
from pdt.models.regressor import Regressor


def build_model(cfg: Config) -> torch.nn.Module:
    """The network named by cfg.model.kind: the PDT denoiser or the feed-forward regression baseline."""
    if cfg.model.kind == "regression":
        return Regressor(cfg.model)
    return Denoiser(cfg.model)  # the bare network: diffusion.precond.eps_model turns its head into eps


def build_diffusion(cfg: Config) -> Diffusion:
    return Diffusion(get_schedule(cfg.diffusion.schedule, cfg.diffusion.timesteps))


@dataclass
class PDTModel:
    """A trained denoiser (EMA weights), its config and its diffusion process.

    With config.model.kind == "regression", `denoiser` is the feed-forward baseline (a Regressor)
    and `sample` runs it once instead of the diffusion sampler."""

    config: Config
    denoiser: Denoiser
    diffusion: Diffusion
    step: int
    device: torch.device


def load(path: str | Path, device: str = "cpu", weights: str = "ema") -> PDTModel:
    """Rebuild the model from a checkpoint alone. weights: 'ema' (default) or 'model' (raw)."""
    if weights not in ("ema", "model"):
        raise ValueError("weights must be 'ema' or 'model'")
    cfg, tensors, state = load_checkpoint(path)
    net = build_model(cfg)
    load_weights(net, split_prefix(tensors, f"{weights}."), path, cfg.preset)
    dev = torch.device(device)
    return PDTModel(cfg, net.to(dev).eval(), build_diffusion(cfg), int(state.get("step", 0)), dev)


@dataclass
class Transform:
    """The result of transforming one shape, in the input's own coordinates."""

    reference: np.ndarray  # (N, 3) reference points sampled on the input
    points: np.ndarray  # (N, 3) transformed points; points[i] is paired with reference[i]
    structure: np.ndarray  # (K, 3) clustered structure points (cluster centroids)
    cluster_sizes: np.ndarray  # (K,) number of points in each cluster
    labels: np.ndarray  # (N,) cluster of each point (-1: dropped by min_cluster)
    normalization: Normalization  # input frame -> unit box
    trajectory_t: list[int] = field(default_factory=list)  # paper's t of each record (0 = final)
    trajectory_x: list[np.ndarray] = field(default_factory=list)  # (N, 3) x_t, input coordinates
    trajectory_x0: list[np.ndarray] = field(default_factory=list)  # (N, 3) x0 estimates
    notes: list[str] = field(default_factory=list)  # e.g. "SGA off: input is a point cloud"


def check_sample_options(model: PDTModel, *, num_points: int | None = None, steps: int | None = None,
                         rho: float | None = None, threshold: float | None = None, min_cluster: int | None = None,
                         seed: int = 0, trajectory_every: int = 0) -> None:
    """PdtError for a sampling option out of range (None: the checkpoint's default), before any work.
    steps: 1 to the model's T; num_points: 1 to MAX_POINTS; rho >= 0; threshold > 0; min_cluster >= 1;
    seed: 0 to 2**32 - 1; all finite."""
    T = model.diffusion.T if model.diffusion is not None else None

    def bad(name, value, span):
        raise PdtError(f"{name} {value!r} is out of range ({span})")

    def whole(v) -> bool:
        return isinstance(v, (int, np.integer)) and not isinstance(v, bool)

    if num_points is not None and not (whole(num_points) and 1 <= num_points <= MAX_POINTS):
        bad("points", num_points, f"give 1 to {MAX_POINTS}")
    if steps is not None and not (whole(steps) and steps >= 1 and (T is None or steps <= T)):
        bad("steps", steps, f"this model has {T} diffusion steps: give 1 to {T}" if T else "give at least 1")
    if rho is not None and not (math.isfinite(rho) and rho >= 0):
        bad("rho", rho, "give a finite number >= 0")
    if threshold is not None and not (math.isfinite(threshold) and threshold > 0):
        bad("threshold", threshold, "give a finite number > 0")
    if min_cluster is not None and not (whole(min_cluster) and min_cluster >= 1):
        bad("min-cluster", min_cluster, "give at least 1")
    if not (whole(seed) and 0 <= seed <= MAX_SEED):
        bad("seed", seed, f"give 0 to {MAX_SEED}")
    if not (whole(trajectory_every) and trajectory_every >= 0):
        bad("trajectory-every", trajectory_every, "give at least 0")


def sample(model: PDTModel, shape: Mesh | str | Path | np.ndarray, *, num_points: int | None = None,
           steps: int | None = None, sampler: str | None = None, sga: str | None = None, rho: float | None = None,
           exact_sga: bool | None = None, threshold: float | None = None, min_cluster: int | None = None,
           seed: int = 0, trajectory_every: int = 0, progress: bool = False,
           callback: Callable[[int, int, torch.Tensor, torch.Tensor], None] | None = None) -> Transform:
    """Transform one shape (a Mesh, a mesh file, or an (M, 3) point array) with a trained model.

    Unset options take the checkpoint's `sample` config. sga: 'surface', 'inward' or 'none'.
    callback(k, t, x_t, x0_hat) is called after every sampling step (k steps done, t the step
    index; tensors (1, N, 3) in the diffusion frame: unit-box coordinates times diffusion.scale).
    """
    check_sample_options(model, num_points=num_points, steps=steps, rho=rho, threshold=threshold,
                         min_cluster=min_cluster, seed=seed, trajectory_every=trajectory_every)
    sc = model.config.sample
    mesh = shape if isinstance(shape, Mesh) else (
        Mesh(np.asarray(shape, dtype=np.float64), None) if isinstance(shape, np.ndarray) else load_mesh(shape))
    n = num_points or model.config.data.num_points
    sga = sc.sga if sga is None else sga
    rng = np.random.default_rng(seed)
    norm = fit_unit_box(mesh.vertices)
    verts = norm.apply(mesh.vertices)
    notes: list[str] = []
    if mesh.faces is None or len(mesh.faces) == 0:
        if model.config.data.reference != "surface":
            raise PdtError(f"this model places its reference points on the mesh (data.reference="
                           f"{model.config.data.reference}): it needs a mesh with faces, not a point cloud")
        pick = rng.choice(len(verts), size=n, replace=len(verts) < n)
        ref, normals = verts[pick], estimate_normals(verts)[pick]
        if sga != "none":
            notes.append(f"SGA ({sga}) off: the input is a point cloud and SGA needs faces")
            sga = "none"
        surface = None
    else:
        ref, normals, _ = sample_surface(verts, mesh.faces, n, rng)
        surface = SurfaceQuery(verts, mesh.faces) if sga != "none" else None
        ref = place_references(model.config.data.reference, verts, mesh.faces, ref, normals)  # as in training
    s = model.config.diffusion.scale
    guidance = None
    if sga != "none":
        kind = {"surface": SurfaceGuidance, "inward": InwardGuidance}.get(sga)
        if kind is None:
            raise PdtError(f"unknown SGA mode {sga!r}; use surface, inward or none")
        guidance = kind(surface, s, rho=sc.sga_rho if rho is None else rho,
                        t_max=int(round(sc.sga_start * model.diffusion.T)),
                        exact=sc.sga_exact if exact_sga is None else exact_sga)
    dev, net = model.device, model.denoiser
    ref_t = torch.as_tensor(ref, dtype=torch.float32, device=dev)[None]
    nrm_t = torch.as_tensor(normals, dtype=torch.float32, device=dev)[None]
    if model.config.model.kind == "regression":
        with torch.no_grad():
            pts_unit = net(ref_t, nrm_t)[0].double().cpu().numpy() / s
        if guidance is not None:
            notes.append("SGA off: the regression baseline has no sampling steps to guide")
        return _finish(pts_unit, ref, norm, threshold or sc.threshold, min_cluster or sc.min_cluster, notes)
    with torch.no_grad():
        f_ref = net.encode(ref_t, nrm_t)  # once per shape, not once per step
    gen = torch.Generator(device=dev).manual_seed(seed)
    x_T = torch.randn((1, n, 3), generator=gen, device=dev)
    n_steps = steps if steps else (sc.steps or None)
    total = len(respaced_steps(model.diffusion.T, n_steps))
    bar = tqdm(total=total, desc="sample", disable=not progress, dynamic_ncols=True)
    eps = eps_model(net, model.diffusion, model.config)
    result = run_sampler(lambda x, t: eps(x, t, f_ref=f_ref, ref=ref_t), x_T, model.diffusion, steps=n_steps,
                         method=sampler or sc.sampler, guidance=guidance, generator=gen,
                         callback=lambda *a: (bar.update(1), callback(*a) if callback else None),
                         record_every=trajectory_every)
    bar.close()

    def to_input(x: torch.Tensor) -> np.ndarray:
        return norm.undo(x[0].double().cpu().numpy() / s)

    out = _finish(result.x0[0].double().cpu().numpy() / s, ref, norm, threshold or sc.threshold,
                  min_cluster or sc.min_cluster, notes)
    out.trajectory_t = result.trajectory_t
    out.trajectory_x = [to_input(x) for x in result.trajectory_x]
    out.trajectory_x0 = [to_input(x) for x in result.trajectory_x0]
    return out


def _finish(pts_unit: np.ndarray, ref: np.ndarray, norm: Normalization, threshold: float, min_cluster: int,
            notes: list[str]) -> Transform:
    """Cluster the final points (unit-box frame) and return everything in the input's coordinates."""
    if not np.all(np.isfinite(pts_unit)):
        raise PdtError("sampling diverged (non-finite points); is the checkpoint trained?")
    clusters = cluster(pts_unit, threshold, min_cluster)
    return Transform(reference=norm.undo(ref), points=norm.undo(pts_unit), structure=norm.undo(clusters.centroids),
                     cluster_sizes=clusters.sizes, labels=clusters.labels, normalization=norm, notes=notes)
