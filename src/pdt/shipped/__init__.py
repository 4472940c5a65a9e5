"""Checkpoints that ship with pdt: EMA weights only, written by `pdt export` (see the README for
how each was trained and what it scores; each file's metadata records its recipe, data, steps, commit,
wall time and final loss: `pdt.checkpoint.checkpoint_info`)."""
from __future__ import annotations

from pathlib import Path

from pdt.errors import PdtError

BUILTIN = {"remesh": "remesh-tiny.safetensors", "rig": "joints-realmix-tv.safetensors", "lines": "lines-tiny.safetensors"}
TASK_SOURCES = {"rig": ("characters", "critters", "rigs"), "lines": ("garments", "garment-files")}
TASK_WORDS = {"remesh": "a remeshing (keypoints)", "rig": "a joints", "lines": "a feature-lines"}


def builtin_checkpoint(task: str) -> Path:
    """The path of the checkpoint that ships for `task` ("remesh", "rig" or "lines")."""
    if task not in BUILTIN:
        raise PdtError(f"no built-in checkpoint for {task!r}; built-in: {', '.join(BUILTIN)}")
    path = Path(__file__).with_name(BUILTIN[task])
    if not path.is_file():
        raise PdtError(f"the built-in {task} checkpoint is missing from this installation ({path})")
    return path


def checkpoint_task(config) -> str:
    """The task a checkpoint was trained for, read from its data sources: rig (characters, rigs),
    lines (garments), else remesh."""
    parts = set(config.data.source.split("+"))
    for task, sources in TASK_SOURCES.items():
        if parts & set(sources):
            return task
    return "remesh"


def check_task(model, task: str, path) -> None:
    """Refuse a checkpoint trained for another task with one clear line."""
    got = checkpoint_task(model.config)
    if got != task:
        raise PdtError(f"checkpoint {path} is {TASK_WORDS[got]} model (data.source {model.config.data.source}); "
                       f"`pdt {task}` needs {TASK_WORDS[task]} model")
