"""Writing an evaluation report: the markdown table (with pictures and skipped shapes) and the
per-shape CSV beside it, both atomically. Shared by the remeshing, joints and lines harnesses."""
from __future__ import annotations

import csv
from pathlib import Path

from pdt.geometry.io import atomic_write


def write_report(report: Path, table_markdown: str, rows: list[dict], metrics, pictures: list[str],
                 skipped: dict[str, str]) -> Path:
    """REPORT.md = table + "## Pictures" + "Skipped:" list; REPORT.csv = one row per (shape, method)."""
    report = Path(report)
    csv_path = report.with_suffix(".csv")

    def write_csv(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["shape", "method", *metrics])
            w.writeheader()
            w.writerows(rows)

    atomic_write(csv_path, write_csv)
    text = table_markdown
    if pictures:
        text += "\n## Pictures\n\n" + "\n\n".join(pictures) + "\n"
    if skipped:
        text += "\nSkipped:\n" + "".join(f"- {k}: {why}\n" for k, why in skipped.items())
    atomic_write(report, lambda tmp: tmp.write_text(text))
    return report
