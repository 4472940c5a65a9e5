"""Seed spread of `pdt evaluate remesh` reports: per seed, the mean of each method's metrics over
the shapes (from the per-shape CSVs beside the reports), then across seeds the mean and the range
(max - min), and the paired per-seed differences of one method against others.

    python benchmarks/seed_spread.py benchmarks/results/remesh_test_lowpoly-v1.csv \
        benchmarks/results/remesh_test_lowpoly-v1_seed1.csv benchmarks/results/remesh_test_lowpoly-v1_seed2.csv \
        --method pdt --against refsnap qem > benchmarks/results/remesh_test_lowpoly-v1_seeds.md

Writes nothing but stdout. Every CSV must hold the same shapes (the same split, seeds differing).
"""
from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict

METRICS = ("artist_recall", "artist_precision", "CD", "1-NNA", "V")


def means(path: str) -> tuple[dict[str, dict[str, float]], set[str]]:
    sums: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    shapes = set()
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            shapes.add(row["shape"])
            for m in METRICS:
                sums[row["method"]][m].append(float(row[m]))
    return {meth: {m: sum(v) / len(v) for m, v in d.items()} for meth, d in sums.items()}, shapes


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+", help="one per-shape CSV per seed")
    ap.add_argument("--method", default="pdt")
    ap.add_argument("--against", nargs="+", default=["refsnap", "qem"])
    a = ap.parse_args()
    runs = [means(p) for p in a.csv]
    if len({frozenset(s) for _, s in runs}) != 1:
        print("error: the CSVs do not hold the same shapes", file=sys.stderr)
        return 1
    print(f"# Seed spread over {len(runs)} runs ({len(runs[0][1])} shapes each)\n")
    print("command: python " + " ".join(sys.argv) + "\n")
    methods = list(runs[0][0])
    print("| method | " + " | ".join(f"{m}: mean | {m}: range" for m in METRICS) + " |")
    print("|---|" + "---|---|" * len(METRICS))
    for meth in methods:
        cells = []
        for m in METRICS:
            v = [r[meth][m] for r, _ in runs]
            cells += [f"{sum(v) / len(v):.4g}", f"{max(v) - min(v):.3g}"]
        print(f"| {meth} | " + " | ".join(cells) + " |")
    print(f"\nPer seed, {a.method} minus each other method (paired: same seed, same shapes):\n")
    print("| against | seed run | " + " | ".join(METRICS[:2]) + " |")
    print("|---|---|---|---|")
    for other in a.against:
        for path, (r, _) in zip(a.csv, runs):
            d = [r[a.method][m] - r[other][m] for m in METRICS[:2]]
            print(f"| {other} | {path.rsplit('/', 1)[-1]} | " + " | ".join(f"{x:+.4f}" for x in d) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
