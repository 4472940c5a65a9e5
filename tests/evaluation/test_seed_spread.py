"""benchmarks/seed_spread.py pairs two settings' per-shape CSVs seed by seed (--other-csv) and reads
any metric columns (--metrics), as it is used for the joints reports."""
import csv
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "seed_spread.py"
COLUMNS = ["shape", "method", "IoU", "precision", "recall"]


def _csv(path: Path, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(rows)
    return str(path)


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)


def test_other_csv_pairs_seed_by_seed(tmp_path):
    new = [_csv(tmp_path / f"new{s}.csv", [["a", "pdt", 0.5, 0.8 + s / 10, 0.5], ["a", "skeleton", 0.3, 0.5, 0.5],
                                           ["b", "pdt", 0.4, 0.6, 0.4], ["b", "skeleton", 0.3, 0.5, 0.5]])
           for s in (0, 1)]
    old = [_csv(tmp_path / f"old{s}.csv", [["a", "pdt", 0.6, 0.7, 0.6], ["a", "skeleton", 0.3, 0.5, 0.5],
                                           ["b", "pdt", 0.4, 0.6, 0.4], ["b", "skeleton", 0.3, 0.5, 0.5]])
           for s in (0, 1)]
    r = _run(*new, "--other-csv", *old, "--other-tag", "old", "--metrics", "precision", "IoU", "recall",
             "--against", "pdt:old", "skeleton")
    assert r.returncode == 0, r.stderr
    rows = {}
    for line in r.stdout.splitlines():  # the first table (means and ranges) comes first
        if line.startswith("| pdt"):
            rows.setdefault(line.split(" | ")[0].strip("| "), line)
    # means over the two shapes, then over the seeds: precision ((0.8 + 0.6) / 2 + (0.9 + 0.6) / 2) / 2 = 0.725
    # new, 0.65 old
    assert rows["pdt"].split(" | ")[1] == "0.725" and rows["pdt:old"].split(" | ")[1] == "0.65"
    paired = [line for line in r.stdout.splitlines() if line.startswith("| pdt:old | new")]
    # seed 0: precision (0.8 + 0.6) / 2 - (0.7 + 0.6) / 2 = +0.05; IoU (0.5 + 0.4) / 2 - (0.6 + 0.4) / 2 = -0.05
    assert paired[0].rstrip(" |").split(" | ")[2:4] == ["+0.0500", "-0.0500"]
    assert paired[1].split(" | ")[2] == "+0.1000"


def test_other_csv_count_must_match(tmp_path):
    one = _csv(tmp_path / "a.csv", [["a", "pdt", 0.5, 0.8, 0.5]])
    r = _run(one, one, "--other-csv", one, "--metrics", "precision", "IoU", "--against", "pdt:other")
    assert r.returncode == 1 and "one per seed" in r.stderr
