"""Typed configuration: one dataclass per concern, presets shipped as JSON, dotted overrides.

A `Config` is stored in every checkpoint (as JSON) and is all that is needed to rebuild the model.
Validation happens at construction, so a bad value fails with a message naming the key.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from pdt.errors import PdtError
from pdt.geometry.references import REFERENCES


OUTPUTS = ("eps", "ref-precond")

# Keys of probes that did not help, removed after the commit tagged `probes-last` (their story and
# numbers: docs/experiments/). A stored config (an older checkpoint) may still carry them at their
# default value, which is accepted and dropped; any other value describes a model this code cannot
# build, and is refused with the key's name. model.output=ref-offset went the same way.
REMOVED_KEYS = {
    "model": {"attention_bias": "none", "distance_max": 1000.0, "attention_offsets": False, "pos_gate": False,
              "encoder_depth": 0, "local_normals": 0},
    "train": {"input_perturbation": 0.0},
}


@dataclass
class ModelConfig:
    width: int = 128  # token width C of the DiT (and of F_ref, F_pos)
    depth: int = 4  # number of DiT blocks
    heads: int = 4  # attention heads; width must be divisible by heads
    mlp_ratio: float = 4.0  # hidden width of the DiT feed-forward branch, as a multiple of width
    pvcnn_channels: tuple[int, ...] = (32, 64)  # channels of the successive PVConv blocks
    pvcnn_resolutions: tuple[int, ...] = (16, 8)  # voxel grid side r of each PVConv block
    pos_frequencies: int = 8  # Fourier octaves of the positional embedding of x_t
    use_normals: bool = True  # feed reference normals to PVCNN besides coordinates
    # diffusion: the PDT denoiser; regression: the paper's feed-forward baseline (PVCNN + per-point
    # MLP regressing F(p) directly; depth = number of residual MLP blocks)
    kind: str = "diffusion"
    # What the diffusion denoiser's head predicts. eps: the noise (the paper). ref-precond: EDM's
    # preconditioning around the reference point, turned into the equivalent noise in closed form
    # outside the network (diffusion/precond.py), so the loss, samplers and SGA see an ordinary
    # eps-prediction model.
    output: str = "eps"
    # ref-precond: the prior spread of x0 around scale * ref, per coordinate, in the diffusion frame
    sigma_data: float = 0.15

    def validate(self) -> None:
        _check(self.kind in ("diffusion", "regression"), f"model.kind must be diffusion or regression; got {self.kind!r}")
        _check(self.output != "ref-offset", "model.output=ref-offset was removed (a probe that did not help; "
               "git tag probes-last, docs/experiments/)")
        _check(self.output in OUTPUTS, f"model.output must be one of {', '.join(OUTPUTS)}; got {self.output!r}")
        _check(self.sigma_data > 0, "model.sigma_data must be > 0")
        _check(self.width > 0 and self.depth > 0 and self.heads > 0, "model.width/depth/heads must be > 0")
        _check(self.width % self.heads == 0, f"model.width ({self.width}) must be divisible by model.heads ({self.heads})")
        _check(self.mlp_ratio > 0, "model.mlp_ratio must be > 0")
        _check(len(self.pvcnn_channels) == len(self.pvcnn_resolutions) and len(self.pvcnn_channels) > 0,
               "model.pvcnn_channels and model.pvcnn_resolutions must be non-empty and of equal length")
        _check(all(r >= 2 for r in self.pvcnn_resolutions), "model.pvcnn_resolutions must all be >= 2")
        _check(all(c > 0 for c in self.pvcnn_channels), "model.pvcnn_channels must all be > 0")
        _check(self.pos_frequencies >= 1, "model.pos_frequencies must be >= 1")


@dataclass
class DiffusionConfig:
    schedule: str = "exponential"  # linear | warmup | exponential (the paper's)
    timesteps: int = 1000  # T
    scale: float = 2.0  # unit-box coordinates are multiplied by this before diffusion ([-1, 1])

    def validate(self) -> None:
        from pdt.diffusion.schedules import SCHEDULES

        _check(self.schedule in SCHEDULES, f"diffusion.schedule must be one of {sorted(SCHEDULES)}, got {self.schedule!r}")
        _check(self.timesteps >= 2, "diffusion.timesteps must be >= 2")
        _check(self.scale > 0, "diffusion.scale must be > 0")
        try:
            SCHEDULES[self.schedule](self.timesteps)
        except ValueError as e:
            raise PdtError(f"invalid config: diffusion: {e}") from None


@dataclass
class DataConfig:
    # procedural: random low-poly polyhedra (the built-in task); artist-procedural: bevels, lathes,
    # booleans...; meshes: the artist meshes under data.path (keypoints = their welded vertices);
    # characters: procedural characters (targets = joints); critters: few-joint procedural characters
    # (pdt.data.characters.critters); rigs: rigged characters under data.path
    # (glTF skins, RigNet obj + rig txt, or the ModelsResource-RigNetv1 layout; targets = deforming
    # joints); garments: procedural garments (targets = dense samples on seams and openings);
    # garment-files: GarmentCode garments under data.path (*_sim_segmentation.txt beside each mesh).
    # Join several with '+', e.g. artist-procedural+meshes, characters+rigs, garments+garment-files.
    source: str = "procedural"
    num_shapes: int = 64  # procedural sources: how many fixed shapes to generate
    num_critters: int = 100  # critters: how many few-joint characters (fish, rays, slimes; 3-17 joints)
    path: str = ""  # meshes: a folder (searched recursively, Objaverse's glbs/ layout too) or a list file
    # meshes and rigs: train | val | test part of the fixed-seed split by file (or of data.split_file), or
    # several joined by '+' (train+val: the final refit of a recipe chosen on val)
    split: str = "train"
    # the shapes read from data.path appear this many times among the training shapes, so that a few
    # real ones are drawn as often as that many procedural ones (1: each shape once)
    path_repeat: int = 1
    test_fraction: float = 0.1
    val_fraction: float = 0.0
    # rigs and meshes: a fixed split file instead of the hash split (a shipped name such as rigs-v1 or
    # lowpoly-v1, or a JSON file; pdt.data.splits): data.split names its part, unlisted shapes are left out
    split_file: str = ""
    max_vertices: int = 8192  # meshes: drop meshes with more unique vertices (the paper's filter)
    # meshes: train on a dense remake of each artist mesh (winding number + marching cubes at this grid
    # resolution, as `pdt evaluate remesh` makes its inputs) with the artist's vertices as targets, so
    # that training sees the rounded corners users' dense inputs have; 0: the artist surface (the paper)
    densify: int = 0
    num_points: int = 512  # N reference points per shape
    # surface: reference points on the surface (the paper); medial: each moved to the middle of the
    # body along its normal (pdt.geometry.medial; not in the paper), so that F(ref) is a short move
    # for targets inside the body (joints); snapped: each moved onto the nearest sharp feature within the
    # remeshing feature-snap radius (pdt.geometry.references; not in the paper), so that F(ref) is zero
    # at the corners that are artist vertices. Used alike in training and sampling.
    reference: str = "surface"
    seed: int = 0
    rotate_up: bool = False  # augment: random rotation about the up (y) axis
    scale_min: float = 1.0  # augment: random uniform scale in [scale_min, scale_max]
    scale_max: float = 1.0
    # augment: an independent scale per axis, log-uniform in [1/(1+stretch), 1+stretch] (0: off), and
    # a mirror of x with probability 1/2 (not in the paper; for the few real rigged characters)
    stretch: float = 0.0
    mirror: bool = False
    # rigs: add this many copies of each character in random new poses (every joint turned by up to
    # repose_angle degrees, the mesh by linear blend skinning with its own weights; pdt.data.repose;
    # not in the paper), fixed at load time and repeated by path_repeat like the characters themselves
    repose: int = 0
    repose_angle: float = 15.0
    workers: int = 0  # DataLoader worker processes
    cache: str = ""  # directory of processed-shape caches (.npz); empty: no cache

    def validate(self) -> None:
        from pdt.data.sources import SOURCES

        parts = self.source.split("+")
        _check(all(p in SOURCES for p in parts) and len(set(parts)) == len(parts),
               f"data.source must be one of {', '.join(SOURCES)} or several joined by '+'; got {self.source!r}")
        from_files = [name for name, s in SOURCES.items() if s.reads_path]
        with_path = set(from_files) & set(parts)
        _check(len(with_path) <= 1, f"data.source can use only one of {', '.join(from_files)} (one data.path)")
        _check(not with_path or bool(self.path), f"data.source {self.source} needs data.path")
        from pdt.data.splits import split_parts

        try:
            split_parts(self.split)
        except PdtError as e:
            _check(False, f"data.{e}")
        _check(self.max_vertices >= 4, "data.max_vertices must be >= 4")
        _check(self.densify == 0 or self.densify >= 8, "data.densify must be 0 (off) or a grid resolution >= 8")
        _check(not self.densify or "meshes" in parts, "data.densify applies to data.source meshes only")
        _check(self.num_shapes >= 1, "data.num_shapes must be >= 1")
        _check(math.isfinite(self.stretch) and self.stretch >= 0, "data.stretch must be a finite number >= 0")
        _check(self.num_critters >= 1, "data.num_critters must be >= 1")
        _check(self.path_repeat >= 1, "data.path_repeat must be >= 1")
        _check(self.repose >= 0, "data.repose must be >= 0")
        _check(not self.repose or "rigs" in parts, "data.repose applies to data.source rigs only")
        _check(math.isfinite(self.repose_angle) and 0 <= self.repose_angle <= 180,
               "data.repose_angle must be between 0 and 180 degrees")
        _check(self.num_points >= 1, "data.num_points must be >= 1")
        _check(self.reference in REFERENCES, "data.reference must be " + ", ".join(REFERENCES[:-1]) + " or " + REFERENCES[-1])
        _check(0 < self.scale_min <= self.scale_max, "data.scale_min must be > 0 and <= data.scale_max")
        _check(self.workers >= 0, "data.workers must be >= 0")


@dataclass
class TrainConfig:
    steps: int = 1000
    batch_size: int = 8  # per process
    lr: float = 3e-4
    weight_decay: float = 0.0
    warmup_steps: int = 0  # linear LR warm-up
    # linear LR decay to zero over the last decay_steps of train.steps (0: constant LR after warm-up);
    # a cool-down of this kind after a constant phase is the warmup-stable-decay schedule
    decay_steps: int = 0
    grad_clip: float = 1.0  # max global grad norm; 0 disables
    ema_decay: float = 0.999
    precision: str = "float32"  # float32 | bfloat16 (autocast)
    seed: int = 0
    log_every: int = 10
    save_every: int = 0  # also save checkpoint.safetensors every save_every steps (0: off)
    # save checkpoint.safetensors whenever this much wall time has passed since the last save (0: off),
    # besides every save_every steps and at the end, so a killed run loses at most this much; --resume
    # continues from the last save exactly (saving does not change the result)
    save_minutes: float = 5.0
    # keep every periodic save as checkpoint-step<N>.safetensors besides the rolling checkpoint
    # (for quality-against-steps curves and for shipping an earlier step of a constant-LR run)
    snapshots: bool = False
    max_minutes: float = 0.0  # stop early after this wall time (0: no limit); the step is recorded
    # fine-tuning: start from the EMA weights of this checkpoint (a training or an exported one, of the
    # same model config) instead of a random init; the optimiser and the step count start afresh
    init: str = ""
    tensorboard: bool = False
    # uniform (the paper) | min-snr (weights min(SNR, snr_gamma) / SNR) | precond (with
    # model.output=ref-precond: every step's head target gets the same weight, as in EDM)
    loss_weighting: str = "uniform"
    snr_gamma: float = 5.0  # the cap of min-snr weighting

    def validate(self) -> None:
        _check(self.steps >= 1, "train.steps must be >= 1")
        _check(self.loss_weighting in ("uniform", "min-snr", "precond"),
               "train.loss_weighting must be uniform, min-snr or precond")
        _check(self.snr_gamma > 0, "train.snr_gamma must be > 0")
        _check(self.batch_size >= 1, "train.batch_size must be >= 1")
        _check(self.lr > 0, "train.lr must be > 0")
        _check(0 <= self.ema_decay < 1, "train.ema_decay must be in [0, 1)")
        _check(self.precision in ("float32", "bfloat16"), "train.precision must be float32 or bfloat16")
        _check(self.grad_clip >= 0 and self.warmup_steps >= 0, "train.grad_clip and train.warmup_steps must be >= 0")
        _check(0 <= self.decay_steps <= self.steps, "train.decay_steps must be in [0, train.steps]")
        _check(self.log_every >= 1 and self.save_every >= 0, "train.log_every must be >= 1, train.save_every >= 0")
        _check(math.isfinite(self.save_minutes) and self.save_minutes >= 0,
               f"train.save_minutes must be a finite number >= 0 (0: no timed saves); got {self.save_minutes!r}")


@dataclass
class SampleConfig:
    """Defaults used at sampling time; stored so that a checkpoint knows its task's settings."""

    sampler: str = "ddpm"  # ddpm | ddim | dpmpp2m (pdt.diffusion.samplers.SAMPLERS)
    steps: int = 0  # 0: all T steps (the paper)
    sga: str = "surface"  # surface | inward | none
    sga_rho: float = 0.05
    sga_start: float = 0.3  # SGA active for t <= sga_start * T
    sga_exact: bool = False  # gradient through the network (True) or Jacobian-free (False)
    threshold: float = 0.02  # clustering radius tau (unit-box frame)
    min_cluster: int = 1
    # feature lines: keep a transformed point only with at least line_neighbours others within
    # line_radius (unit-box frame; pdt.lines.app.density_filter). 0: keep every point (the paper).
    line_radius: float = 0.01
    line_neighbours: int = 0
    # feature lines: take the mesh's open boundaries (and non-manifold edges) from the mesh itself and
    # let the network place the seams (pdt.lines.boundary); False: the network's points alone
    line_boundary: bool = True

    def validate(self) -> None:
        from pdt.diffusion.samplers import SAMPLERS

        _check(self.sampler in SAMPLERS, f"sample.sampler must be one of {', '.join(SAMPLERS)}")
        _check(self.line_radius > 0 and self.line_neighbours >= 0, "sample.line_radius > 0, sample.line_neighbours >= 0")
        _check(self.steps >= 0, "sample.steps must be >= 0")
        _check(self.sga in ("surface", "inward", "none"), "sample.sga must be surface, inward or none")
        _check(self.sga_rho >= 0 and 0 <= self.sga_start <= 1, "sample.sga_rho >= 0, sample.sga_start in [0, 1]")
        _check(self.threshold > 0 and self.min_cluster >= 1, "sample.threshold > 0, sample.min_cluster >= 1")


@dataclass
class Config:
    preset: str = "tiny"
    model: ModelConfig = field(default_factory=ModelConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)
    data: DataConfig = field(default_factory=DataConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    sample: SampleConfig = field(default_factory=SampleConfig)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        for part in (self.model, self.diffusion, self.data, self.train, self.sample):
            part.validate()
        _check(self.train.loss_weighting != "precond" or self.model.output == "ref-precond",
               "train.loss_weighting=precond needs model.output=ref-precond")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Config":
        if not isinstance(d, dict):
            raise PdtError("config must be a JSON object")
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        _check(not unknown, f"unknown config section(s): {sorted(unknown)}")
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if f.name not in d:
                continue
            if f.name == "preset":
                kwargs["preset"] = str(d["preset"])
            else:
                kwargs[f.name] = _build_section(_SECTIONS[f.name], d[f.name], f.name)
        return cls(**kwargs)

    def override(self, assignments: list[str]) -> "Config":
        """Return a copy with dotted `section.key=value` assignments applied (values parsed as JSON)."""
        d = self.to_dict()
        for a in assignments:
            if "=" not in a:
                raise PdtError(f"override {a!r} must look like section.key=value")
            key, raw = a.split("=", 1)
            parts = key.strip().split(".")
            if len(parts) != 2 or parts[0] not in _SECTIONS:
                raise PdtError(f"override key {key!r} must be one of {sorted(_SECTIONS)} followed by .key")
            section, name = parts
            if name not in d[section] and name not in REMOVED_KEYS.get(section, {}):
                raise PdtError(f"unknown config key {key!r}; known: {sorted(d[section])}")
            try:
                value = json.loads(raw)
            except json.JSONDecodeError:
                value = raw  # a bare string such as schedule=linear
            d[section][name] = value
        return Config.from_dict(d)


_SECTIONS = {"model": ModelConfig, "diffusion": DiffusionConfig, "data": DataConfig,
             "train": TrainConfig, "sample": SampleConfig}


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise PdtError(f"invalid config: {message}")


def _build_section(cls: type, values: Any, name: str) -> Any:
    if not isinstance(values, dict):
        raise PdtError(f"invalid config: section {name!r} must be an object")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = _drop_removed(values, name)
    unknown = set(values) - set(fields)
    _check(not unknown, f"unknown key(s) in {name}: {sorted(unknown)}")
    out = {}
    for key, value in values.items():
        default = getattr(cls(), key)
        out[key] = _coerce(value, default, f"{name}.{key}")
    return cls(**out)


def _drop_removed(values: dict[str, Any], section: str) -> dict[str, Any]:
    """`values` without the REMOVED_KEYS of `section`, each of which must hold its default value."""
    removed = REMOVED_KEYS.get(section, {})
    for key in sorted(set(values) & set(removed)):
        value, default = values[key], removed[key]
        _check(value == default and isinstance(value, bool) == isinstance(default, bool),
               f"{section}.{key}={json.dumps(value)} is no longer supported: {section}.{key} was removed (a probe "
               f"that did not help; git tag probes-last, docs/experiments/); only its default "
               f"{json.dumps(default)} is accepted")
    return {k: v for k, v in values.items() if k not in removed}


def _coerce(value: Any, default: Any, key: str) -> Any:
    if isinstance(default, bool):
        _check(isinstance(value, bool), f"{key} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        _check(isinstance(value, int) and not isinstance(value, bool), f"{key} must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        _check(isinstance(value, (int, float)) and not isinstance(value, bool), f"{key} must be a number, got {value!r}")
        return float(value)
    if isinstance(default, tuple):
        _check(isinstance(value, (list, tuple)) and all(isinstance(v, int) for v in value),
               f"{key} must be a list of integers, got {value!r}")
        return tuple(value)
    _check(isinstance(value, str), f"{key} must be a string, got {value!r}")
    return value


def preset_names() -> list[str]:
    return sorted(p.name[:-5] for p in resources.files("pdt.presets").iterdir() if p.name.endswith(".json"))


def load_config(name_or_path: str | Path, overrides: list[str] | None = None) -> Config:
    """A shipped preset by name (see `preset_names()`) or a JSON file, then dotted overrides."""
    path = Path(name_or_path)
    if path.suffix == ".json" and path.exists():
        from pdt.geometry.io import read_input_bytes

        try:
            text, preset = read_input_bytes(path).decode("utf-8"), path.stem
        except UnicodeDecodeError:
            raise PdtError(f"config {path}: not a text file") from None
    elif str(name_or_path) in preset_names():
        text = resources.files("pdt.presets").joinpath(f"{name_or_path}.json").read_text()
        preset = str(name_or_path)
    else:
        raise PdtError(f"no preset or config file {str(name_or_path)!r}; presets: {', '.join(preset_names())}")
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise PdtError(f"config {path}: not valid JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(d, dict):
        raise PdtError(f"config {path}: expected a JSON object of sections (e.g. {{\"train\": {{...}}}}), got a "
                       f"JSON {type(d).__name__}")
    d.setdefault("preset", preset)
    return Config.from_dict(d).override(overrides or [])
