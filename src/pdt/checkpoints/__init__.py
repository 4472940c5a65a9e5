"""Checkpoints that ship with pdt: EMA weights only, written by `pdt export` (see the README,
remeshing, for how each was trained and what it scores)."""
from __future__ import annotations

from pathlib import Path

from pdt.errors import PdtError

BUILTIN = {"remesh": "remesh-tiny.safetensors"}


def builtin_checkpoint(task: str) -> Path:
    """The path of the checkpoint that ships for `task` ("remesh")."""
    if task not in BUILTIN:
        raise PdtError(f"no built-in checkpoint for {task!r}; built-in: {', '.join(BUILTIN)}")
    path = Path(__file__).with_name(BUILTIN[task])
    if not path.is_file():
        raise PdtError(f"the built-in {task} checkpoint is missing from this installation ({path})")
    return path
