"""Training losses of several runs side by side, at the logged steps they share (or `--steps`).

Runs trained with the same `train.seed` and data see the same examples, timesteps and noise at each
step (the trainer draws them from RNGs seeded by seed and step), so their logged losses (means over
the last `train.log_every` steps) compare pairwise, step by step.

Run from the repository root:
  python benchmarks/train_logs.py NAME=LOG.jsonl [NAME=LOG.jsonl ...] [--steps 500 1000] [--relative-to NAME]
"""
from __future__ import annotations

import argparse
import json
import statistics


def read(path: str) -> dict[int, float]:
    with open(path) as f:
        rows = [json.loads(line) for line in f if line.strip()]
    return {int(r["step"]): float(r["loss"]) for r in rows if "loss" in r}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", help="NAME=PATH of a log.jsonl")
    p.add_argument("--steps", type=int, nargs="+", help="only these steps (default: every shared step)")
    p.add_argument("--relative-to", help="add each run's mean ratio to this run over the steps shown")
    args = p.parse_args()
    logs = {}
    for item in args.runs:
        name, sep, path = item.partition("=")
        if not sep:
            p.error(f"{item!r}: give NAME=PATH")
        logs[name] = read(path)
    shared = sorted(set.intersection(*(set(v) for v in logs.values())))
    steps = [s for s in shared if args.steps is None or s in args.steps]
    if not steps:
        p.error("the logs share none of the steps asked for")
    print("| step | " + " | ".join(logs) + " |")
    print("|---|" + "---|" * len(logs))
    for s in steps:
        print(f"| {s} | " + " | ".join(f"{v[s]:.3f}" for v in logs.values()) + " |")
    if args.relative_to:
        base = logs[args.relative_to]
        print(f"| mean ratio to {args.relative_to} | " + " | ".join(
            f"{statistics.mean(v[s] / base[s] for s in steps):.3f}" for v in logs.values()) + " |")


if __name__ == "__main__":
    main()
