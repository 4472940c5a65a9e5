"""`pdt export`: Export a training checkpoint's EMA weights; a thin main over `api.export`."""
from __future__ import annotations

import argparse
from pathlib import Path

from pdt.cli.checks import check_paths
from pdt.errors import PdtError


def main(a: argparse.Namespace) -> int:
    from pdt import api

    for c in [a.checkpoint, *a.average]:
        if Path(a.out).resolve() == Path(c).resolve():
            raise PdtError(f"-o {a.out}: the output would replace the training checkpoint {c} it reads")
    check_paths(inputs=[a.checkpoint, *a.average], files=[a.out])
    out = api.export(a.checkpoint, a.out, a.set, half=a.half, recipe=a.recipe, data=a.data, average=a.average)
    what = f"the mean of {1 + len(a.average)} checkpoints' EMA weights" if a.average else "EMA weights only"
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB, {what}; from "
          f"{Path(a.checkpoint).stat().st_size / 1e6:.1f} MB)")
    return 0


def add_parser(sub) -> None:
    x = sub.add_parser("export", help="a training checkpoint -> its EMA weights alone (for inference)",
                       description="Write the EMA weights of a training checkpoint, with its config, to a file a "
                                   "quarter of the size: enough for sample, remesh, rig, lines and evaluate, not for "
                                   "--resume. An exported file can be exported again to change its stored sampling defaults "
                                   "(--set): its weights and provenance are kept.")
    x.add_argument("checkpoint")
    x.add_argument("-o", "--out", required=True)
    x.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="change the stored config, e.g. sample.steps=100 (the sampling defaults)")
    x.add_argument("--half", action="store_true", help="store float16 weights (half the size; loaded as float32)")
    x.add_argument("--average", nargs="+", default=[], metavar="CKPT",
                   help="more checkpoints of the same network: write the uniform mean of all their EMA weights "
                        "(a weight-space average of runs fine-tuned from one starting point)")
    x.add_argument("--recipe", default="", help="the command that trained it, recorded in the file")
    x.add_argument("--data", default="", help="what it was trained on, recorded in the file")
    x.set_defaults(fn=main)
