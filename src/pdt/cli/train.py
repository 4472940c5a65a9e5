"""`pdt train`: Train a model from a preset or a JSON config; a thin main over `api.train`."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from pdt.cli.checks import check_paths


def main(a: argparse.Namespace) -> int:
    from pdt import api
    from pdt.config import load_config, preset_names

    out = Path(a.out)
    config_file = a.config if a.config not in preset_names() and os.path.lexists(a.config) else None
    check_paths(inputs=[config_file], folders=[out], files=[out / "checkpoint.safetensors", out / "log.jsonl"])
    cfg = load_config(a.config, a.set)
    path = api.train(cfg, a.out, resume=a.resume, device=a.device, progress=not a.quiet)
    print(f"checkpoint: {path}")
    return 0


def add_parser(sub) -> None:
    from pdt.config import preset_names

    t = sub.add_parser("train", help="train a model", description="Train a model from a preset or a JSON config.")
    t.add_argument("config", help=f"preset ({', '.join(preset_names())}) or a JSON config file")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override, e.g. train.steps=500")
    t.add_argument("--out", default="runs/pdt", help="output directory (checkpoint, log.jsonl)")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.safetensors")
    t.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(fn=main)
