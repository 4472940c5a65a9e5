"""Seed spread of `pdt evaluate remesh` reports: per seed, the mean of each method's metrics over
the shapes (from the per-shape CSVs beside the reports), then across seeds the mean and the range
(max - min), the paired per-seed differences of one method against others, and per shape within
each run the mean, spread and sign counts of those differences (one CSV is enough for that part).

    python benchmarks/seed_spread.py benchmarks/results/remesh_test_lowpoly-v1.csv \
        benchmarks/results/remesh_test_lowpoly-v1_seed1.csv benchmarks/results/remesh_test_lowpoly-v1_seed2.csv \
        --method pdt --against refsnap qem > benchmarks/results/remesh_test_lowpoly-v1_seeds.md

Two settings of one model (or two models) on the same seeds: --other-csv gives the second one's CSVs,
paired with the first ones by order; its --method rows are renamed METHOD:TAG (--other-tag), which
--against can then name. --metrics picks the columns (the first two get the paired tables), e.g. for
`pdt evaluate joints` reports:

    python benchmarks/seed_spread.py new.csv new_seed1.csv new_seed2.csv --other-csv old.csv old_seed1.csv \
        old_seed2.csv --other-tag old --metrics precision IoU recall --against pdt:old skeleton

Writes nothing but stdout. Every CSV must hold the same shapes (the same split, seeds differing),
or, with --common, the means are taken over the shapes that all of them hold and the others are
named (a shape can fail to densify under one seed and not another).
"""
from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict

METRICS = ("artist_recall", "artist_precision", "CD", "1-NNA", "V")


def read_rows(path: str) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def means(rows: list[dict[str, str]], keep: set[str], metrics=METRICS) -> dict[str, dict[str, float]]:
    """Each method's mean of each metric over the rows whose shape is in `keep`."""
    sums: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for row in rows:
        if row["shape"] in keep:
            for m in metrics:
                sums[row["method"]][m].append(float(row[m]))
    return {meth: {m: sum(v) / len(v) for m, v in d.items()} for meth, d in sums.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+", help="one per-shape CSV per seed")
    ap.add_argument("--method", default="pdt")
    ap.add_argument("--against", nargs="+", default=["refsnap", "qem"])
    ap.add_argument("--common", action="store_true",
                    help="average over the shapes every CSV holds (and name the others) instead of failing")
    ap.add_argument("--other-csv", nargs="+", default=[],
                    help="the second setting's per-shape CSVs, one per seed in the order of the first ones")
    ap.add_argument("--other-tag", default="other")
    ap.add_argument("--metrics", nargs="+", default=list(METRICS))
    a = ap.parse_args()
    metrics = tuple(a.metrics)
    tables = [read_rows(p) for p in a.csv]
    if a.other_csv:
        if len(a.other_csv) != len(a.csv):
            print(f"error: {len(a.other_csv)} --other-csv files for {len(a.csv)} CSVs (one per seed each)",
                  file=sys.stderr)
            return 1
        for rows, path in zip(tables, a.other_csv):
            rows += [dict(row, method=f"{a.method}:{a.other_tag}") for row in read_rows(path)
                     if row["method"] == a.method]
    shape_sets = [{row["shape"] for row in rows} for rows in tables]
    common = set.intersection(*shape_sets)
    dropped = sorted(set.union(*shape_sets) - common)
    if dropped and not a.common:
        print(f"error: the CSVs do not hold the same shapes ({len(dropped)} differ, e.g. {dropped[0]}); "
              "--common averages over the shapes all of them hold", file=sys.stderr)
        return 1
    runs = [means(rows, common, metrics) for rows in tables]
    methods = [meth for meth in runs[0] if all(meth in r for r in runs)]  # those every run holds
    missing = [m for m in [a.method, *a.against] if m not in methods]
    if missing:
        print(f"error: method {missing[0]!r} is not in every CSV (all hold: {', '.join(methods) or 'none'})",
              file=sys.stderr)
        return 1
    print(f"# Seed spread over {len(runs)} runs ({len(common)} shapes each)\n")
    print("command: python " + " ".join(sys.argv) + "\n")
    for path, other in zip(a.csv, a.other_csv):
        print(f"paired: {path.rsplit('/', 1)[-1]} with {a.method}:{a.other_tag} from {other.rsplit('/', 1)[-1]}\n")
    for shape in dropped:
        held = [p.rsplit("/", 1)[-1] for p, s in zip(a.csv, shape_sets) if shape in s]
        print(f"left out (not in every CSV): {shape}, held by {', '.join(held)}\n")
    print("| method | " + " | ".join(f"{m}: mean | {m}: range" for m in metrics) + " |")
    print("|---|" + "---|---|" * len(metrics))
    for meth in methods:
        cells = []
        for m in metrics:
            v = [r[meth][m] for r in runs]
            cells += [f"{sum(v) / len(v):.4g}", f"{max(v) - min(v):.3g}"]
        print(f"| {meth} | " + " | ".join(cells) + " |")
    print(f"\nPer seed, {a.method} minus each other method (paired: same seed, same shapes):\n")
    print("| against | seed run | " + " | ".join(metrics[:2]) + " |")
    print("|---|---|---|---|")
    for other in a.against:
        for path, r in zip(a.csv, runs):
            d = [r[a.method][m] - r[other][m] for m in metrics[:2]]
            print(f"| {other} | {path.rsplit('/', 1)[-1]} | " + " | ".join(f"{x:+.4f}" for x in d) + " |")
    print(f"\nPer shape, {a.method} minus each other method within each run: mean, standard deviation, "
          "and the shapes where it is higher / lower:\n")
    print("| against | seed run | " + " | ".join(f"{m}: mean | sd | higher / lower" for m in metrics[:2]) + " |")
    print("|---|---|" + "---|---|---|" * 2)
    for other in a.against:
        for path, rows in zip(a.csv, tables):
            cells = []
            for m in metrics[:2]:
                d = per_shape_differences(rows, a.method, other, m, common)
                mean = sum(d) / len(d)
                sd = (sum((x - mean) ** 2 for x in d) / len(d)) ** 0.5
                cells += [f"{mean:+.4f}", f"{sd:.4f}", f"{sum(x > 0 for x in d)} / {sum(x < 0 for x in d)}"]
            print(f"| {other} | {path.rsplit('/', 1)[-1]} | " + " | ".join(cells) + " |")
    return 0


def per_shape_differences(rows: list[dict[str, str]], method: str, other: str, metric: str,
                          keep: set[str]) -> list[float]:
    """metric(method) - metric(other) for each shape in `keep` that both methods have a row for."""
    by = {(row["method"], row["shape"]): float(row[metric]) for row in rows if row["shape"] in keep}
    return [by[method, s] - by[other, s] for s in sorted(keep) if (method, s) in by and (other, s) in by]


if __name__ == "__main__":
    sys.exit(main())
