"""The only place that writes or reads weights.

A checkpoint is one safetensors file: tensors (model weights, EMA weights, optimiser moments, the
torch RNG state) plus, in its JSON header metadata, the config and the training state (step,
optimiser hyper-parameters, numpy RNG state). Nothing is unpickled on load. Writes are atomic.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from pdt.config import Config
from pdt.errors import PdtError

FORMAT = "pdt-checkpoint-1"


def save_checkpoint(path: str | Path, config: Config, tensors: dict[str, torch.Tensor], state: dict[str, Any]) -> Path:
    """Write `tensors` (name -> tensor) with config and JSON-able `state` to `path` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"format": FORMAT, "config": config.to_json(), "state": json.dumps(state)}
    flat = {k: v.detach().contiguous().cpu() for k, v in tensors.items()}
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        save_file(flat, tmp, metadata=meta)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def export_weights(src: str | Path, dst: str | Path, overrides: list[str] | None = None) -> Path:
    """Write the EMA weights of training checkpoint `src` alone to `dst` (atomic): a quarter of the
    size, enough for pdt.load and every inference command, not for --resume. `overrides`
    ("sample.steps=100", ...) change the stored config, e.g. the sampling defaults."""
    config, tensors, state = load_checkpoint(src)
    config = config.override(overrides or [])
    ema = {k: v for k, v in tensors.items() if k.startswith("ema.")}
    if not ema:
        raise PdtError(f"checkpoint {src}: holds no EMA weights to export")
    return save_checkpoint(dst, config, ema, {"step": int(state.get("step", 0)), "inference_only": True})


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
    return config, tensors, state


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
