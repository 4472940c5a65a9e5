"""The `pdt` command: one module per verb in this package, each a thin main over a function of `pdt.api`
(`pdt evaluate` over `pdt.evaluation`, `pdt batch` over the API's task functions).

Bad input raises PdtError deep down; here it becomes one line on stderr and exit status 1.
"""
from __future__ import annotations

import argparse
import sys

from pdt.cli import batch, demo, evaluate, export, lines, remesh, render, rig, sample, train, view
from pdt.cli.checks import Parser
from pdt.errors import PdtError

VERBS = (train, sample, remesh, rig, lines, view, export, render, evaluate, demo, batch)  # in `pdt -h` order


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="pdt", description="Point distribution transformation with diffusion models.")
    sub = p.add_subparsers(dest="verb", required=True)
    for verb in VERBS:
        verb.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except PdtError as e:
        print(f"pdt: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("pdt: interrupted", file=sys.stderr)
        return 130
