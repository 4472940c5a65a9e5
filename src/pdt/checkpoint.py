"""The only place that writes or reads weights.

A checkpoint is one safetensors file: tensors (model weights, EMA weights, optimiser moments, the
torch RNG state) plus, in its JSON header metadata, the config and the training state (step,
optimiser hyper-parameters, numpy RNG state). Nothing is unpickled on load. Writes are atomic: the
file is written beside its destination under a temporary name (`pdt.geometry.io.temporary_path`, which
carries the writer's pid, so a process killed mid-save leaves a leftover that the next save or the next
run removes) and renamed onto it once complete, so a crash leaves the previous checkpoint whole. Loading
refuses weights that hold NaN or infinite values, as a diverged run writes them.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from pdt.config import Config
from pdt.errors import PdtError
from pdt.geometry.io import temporary_path

FORMAT = "pdt-checkpoint-1"


def save_checkpoint(path: str | Path, config: Config, tensors: dict[str, torch.Tensor], state: dict[str, Any]) -> Path:
    """Write `tensors` (name -> tensor) with config and JSON-able `state` to `path` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"format": FORMAT, "config": config.to_json(), "state": json.dumps(state)}
    flat = {k: v.detach().contiguous().cpu() for k, v in tensors.items()}
    tmp = temporary_path(path)
    try:
        save_file(flat, str(tmp), metadata=meta)  # looked up here, so tests can stand in a writer killed mid-way
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it 0600; a checkpoint gets the usual permissions
        with open(tmp, "rb+") as f:  # on disk before the rename: a power cut leaves the old file or the new one
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except (OSError, SafetensorError) as e:
        raise PdtError(f"checkpoint {path}: cannot be written ({_short(e)})") from None
    finally:
        tmp.unlink(missing_ok=True)
    _fsync_dir(path.parent)
    return path


def _fsync_dir(folder: Path) -> None:
    """Make a rename in `folder` durable (best effort: not every system can open a folder)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def export_weights(src: str | Path, dst: str | Path, overrides: list[str] | None = None, *, half: bool = False,
                   recipe: str = "", data: str = "", average: list[str | Path] | None = None) -> Path:
    """Write the EMA weights of training checkpoint `src` alone to `dst` (atomic): a quarter of the
    size (an eighth with `half`: float16, loaded back into float32), enough for pdt.load and every
    inference command, not for --resume. `overrides` ("sample.steps=100", ...) change the stored
    config, e.g. the sampling defaults. The state records where the weights came from: the step,
    `recipe` (the command that trained them) and `data`, the training wall time and final loss read
    from the run's log.jsonl beside `src` (if there), and the git commit of the code exporting them.
    An exported file given as `src` is exported again with its weights untouched (float16 stays
    float16) and its provenance kept, the new `overrides` appended to its `reexports`.

    `average`: more checkpoints (training or exported) of the same network; the file holds the uniform
    mean of all their EMA weights and `src`'s (a weight-space average, as of fine-tuned runs that share
    a starting point), in float32 unless `half`, with `src`'s config and each member recorded."""
    config, tensors, state = load_checkpoint(src)
    config = config.override(overrides or [])
    ema = _ema(tensors)
    if not ema:
        raise PdtError(f"checkpoint {src}: holds no EMA weights to export")
    members = []
    if average:
        ema, members = _average_ema(src, config, ema, state, average)
    bad = [k for k, v in ema.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        raise PdtError(f"checkpoint {src}: {len(bad)} EMA tensors hold NaN or infinite values (e.g. {bad[0]}); not exported")
    if half:
        big = [k for k, v in ema.items() if v.is_floating_point() and v.abs().max() > 6e4]
        if big:
            raise PdtError(f"checkpoint {src}: {big[0]} exceeds the float16 range; export without --half")
        ema = {k: v.half() if v.is_floating_point() else v for k, v in ema.items()}
    step = int(state.get("step", 0))
    precision = "float16" if any(v.dtype == torch.float16 for v in ema.values()) else "float32"
    if members:
        info = {"step": step, "precision": precision, "recipe": recipe, "data": data, "commit": _git_commit(),
                "averaged": members}
    elif state.get("inference_only"):  # an export exported again (new sampling defaults): its provenance kept
        old = dict(state.get("info") or {})
        info = dict(old, precision=precision, recipe=recipe or old.get("recipe", ""), data=data or old.get("data", ""),
                    commit=_git_commit(), reexports=[*old.get("reexports", []),
                                                     {"from_commit": old.get("commit"), "set": list(overrides or [])}])
    else:
        info = {"step": step, "precision": precision, "recipe": recipe, "data": data, "commit": _git_commit(),
                "source": Path(src).name, **_run_log(Path(src).with_name("log.jsonl"), step)}
    return save_checkpoint(dst, config, ema, {"step": step, "inference_only": True, "info": info})


def _ema(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The EMA weights of a checkpoint's tensors, with their "ema." names."""
    return {k: v for k, v in tensors.items() if k.startswith("ema.")}


def _member(path: Path, state: dict[str, Any]) -> dict[str, Any]:
    """What an averaged file records of one member: its name, step and (for exports) provenance."""
    info = dict(state.get("info") or {})
    rec = {"source": f"{path.parent.name}/{path.name}", "step": int(state.get("step", 0))}  # runs share file names
    if state.get("inference_only"):
        rec.update({k: info[k] for k in ("commit", "wall_s", "final_loss", "recipe") if k in info})
    else:
        rec.update(_run_log(path.with_name("log.jsonl"), rec["step"]))
    return rec


def _average_ema(src, config: Config, ema: dict[str, torch.Tensor], state: dict[str, Any],
                 others: list[str | Path]) -> tuple[dict[str, torch.Tensor], list[dict[str, Any]]]:
    """The uniform mean of `ema` (from `src`) and the EMA weights of `others`, in float32; every member
    must hold the same tensors with the same shapes and the same network config."""
    paths = [Path(src), *map(Path, others)]
    if len({p.resolve() for p in paths}) < len(paths):
        raise PdtError("--average: a checkpoint is listed twice")
    total = {k: v.float().clone() if v.is_floating_point() else v for k, v in ema.items()}
    members = [_member(paths[0], state)]
    for path in paths[1:]:
        cfg, tensors, st = load_checkpoint(path)
        if cfg.model != config.model or cfg.diffusion != config.diffusion:
            raise PdtError(f"--average {path}: a different network or diffusion config than {paths[0]}; "
                           f"only the same network can be averaged")
        other = _ema(tensors)
        if set(other) != set(ema) or any(other[k].shape != ema[k].shape for k in ema):
            raise PdtError(f"--average {path}: its EMA tensors differ from those of {paths[0]}")
        for k, v in other.items():
            if v.is_floating_point():
                total[k] += v.float()
            elif not torch.equal(v, ema[k]):
                raise PdtError(f"--average {path}: integer tensor {k} differs from that of {paths[0]}")
        members.append(_member(path, st))
    return {k: v / len(paths) if v.is_floating_point() else v for k, v in total.items()}, members


def _run_log(log: Path, step: int) -> dict[str, Any]:
    """Wall time (summed over resumed segments) and the last logged loss up to `step`, from log.jsonl."""
    if not log.is_file():
        return {}
    recs = []
    for line in log.read_text().splitlines():
        try:
            r = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(r, dict) and "step" in r and r["step"] <= step:
            recs.append(r)
    if not recs:
        return {}
    wall, last = 0.0, 0.0
    for r in recs:  # elapsed_s restarts at each --resume
        e = float(r.get("elapsed_s", 0.0))
        if e < last:
            wall += last
        last = e
    return {"wall_s": round(wall + last, 3), "final_loss": float(recs[-1]["loss"]), "loss_at_step": int(recs[-1]["step"])}


def _git_commit() -> str:
    import subprocess

    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                             text=True, timeout=10)
        return out.stdout.strip() if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def checkpoint_info(path: str | Path) -> dict[str, Any]:
    """The provenance an exported checkpoint records (see export_weights); {} for others."""
    _, _, state = load_checkpoint(path)
    return dict(state.get("info", {}))


def load_checkpoint(path: str | Path) -> tuple[Config, dict[str, torch.Tensor], dict[str, Any]]:
    """Read a checkpoint: (config, tensors, state). Any problem raises PdtError with one clear line."""
    path = Path(path)
    if not path.is_file():
        raise PdtError(f"checkpoint {path}: no such file")
    try:
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
        tensors = load_file(str(path))
    except (SafetensorError, OSError, ValueError, RuntimeError) as e:
        raise PdtError(f"checkpoint {path}: not a readable safetensors file ({_short(e)}); truncated or corrupt?") from None
    if meta.get("format") != FORMAT:
        raise PdtError(f"checkpoint {path}: not a pdt checkpoint (format {meta.get('format')!r}, expected {FORMAT!r})")
    try:
        config = Config.from_dict(json.loads(meta["config"]))
        state = json.loads(meta["state"])
    except (KeyError, json.JSONDecodeError) as e:
        raise PdtError(f"checkpoint {path}: broken metadata ({_short(e)})") from None
    _check_finite(path, tensors)
    return config, tensors, state


def non_finite(tensors: dict[str, torch.Tensor]) -> list[str]:
    """The names (sorted) of the floating tensors in `tensors` that hold NaN or infinite values."""
    return [k for k in sorted(tensors) if tensors[k].is_floating_point() and not torch.isfinite(tensors[k]).all()]


def _check_finite(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    """PdtError naming the first (by name) floating tensor holding NaN or inf: the weights, EMA weights
    and optimiser moments of a run that diverged, which would only spread NaN into sampling, export or
    a resumed run (and, resumed, overwrite the checkpoint with more of them)."""
    bad = non_finite(tensors)
    if bad:
        more = f" (and {len(bad) - 1} more tensors)" if len(bad) > 1 else ""
        raise PdtError(f"checkpoint {path}: tensor {bad[0]} holds NaN or infinite values{more}; the run diverged "
                       "before this save: use an earlier checkpoint or train again")


def split_prefix(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}


def load_weights(module: torch.nn.Module, weights: dict[str, torch.Tensor], path: str | Path, preset: str) -> None:
    """Strictly load `weights` into `module`, turning any mismatch into one clear PdtError."""
    own = module.state_dict()
    missing = sorted(set(own) - set(weights))
    extra = sorted(set(weights) - set(own))
    bad = [k for k in own if k in weights and own[k].shape != weights[k].shape]
    if missing or extra or bad:
        what = (f"{len(missing)} missing" if missing else "") + (f" {len(extra)} unexpected" if extra else "") + (
            f" {len(bad)} of another shape (e.g. {bad[0]})" if bad else "")
        raise PdtError(f"checkpoint {path}: weights do not match the model of preset {preset!r}: {what.strip()}")
    module.load_state_dict(weights)


def _short(e: BaseException) -> str:
    return str(e).strip().splitlines()[0][:200] if str(e).strip() else type(e).__name__
