"""Constrained QEM against unconstrained QEM on the same dense mesh, side by side in one run.

Targets: constrained QEM with 100 to 500 locked vertices on a ~56k-face mesh takes at most 1 s, and
at most 4x the time of unconstrained QEM to the same face count.

    PYTHONPATH=src .venv/bin/python benchmarks/qem.py [--mesh PATH] [--repeats 5]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).parents[1] / "src"))
from pdt.geometry.io import load_mesh  # noqa: E402
from pdt.geometry.qem import constrained_qem, qem  # noqa: E402

DEFAULT = Path(__file__).parents[2] / "shared" / "data" / "lowpoly" / "quaternius"


def dense_mesh(path: str | None, min_faces: int) -> tuple[trimesh.Trimesh, str]:
    if path:
        m = load_mesh(path, require_faces=True)
        tm, name = trimesh.Trimesh(m.vertices, m.faces), path
    else:
        candidates = sorted(DEFAULT.rglob("*.glb")) if DEFAULT.is_dir() else []
        if candidates:
            m = load_mesh(candidates[0], require_faces=True)
            tm, name = trimesh.Trimesh(m.vertices, m.faces), str(candidates[0].relative_to(DEFAULT.parent))
        else:
            tm, name = trimesh.creation.icosphere(3), "icosphere-3"
    while len(tm.faces) < min_faces:
        tm = tm.subdivide()
    # jitter the new vertices off the flat faces, as in a scan (keeps QEM from finding free collapses)
    rng = np.random.default_rng(0)
    tm.vertices += 1e-3 * tm.scale * rng.standard_normal(tm.vertices.shape)
    return tm, name


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mesh", default=None, help="input mesh (default: a shipped low-poly mesh subdivided to >= 56k faces)")
    p.add_argument("--min-faces", type=int, default=56000)
    p.add_argument("--locked", type=int, nargs="+", default=[100, 500])
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    tm, name = dense_mesh(a.mesh, a.min_faces)
    v, f = np.asarray(tm.vertices), np.asarray(tm.faces)
    print(f"command: {' '.join(sys.argv)}\nmesh {name}: {len(v)} vertices, {len(f)} faces")
    rng = np.random.default_rng(1)
    print("| locked | constrained s (median) | unconstrained s (median) | ratio | locked kept | <= 1 s | <= 4x |")
    print("|---|---|---|---|---|---|---|")
    for k in a.locked:
        locked = rng.choice(len(v), k, replace=False)
        tc, tu, ratios, kept = [], [], [], True
        for _ in range(a.repeats):  # interleaved
            t0 = time.perf_counter()
            r = constrained_qem(v, f, locked)
            t1 = time.perf_counter()
            qem(v, f, target_faces=len(r.faces))
            t2 = time.perf_counter()
            tc.append(t1 - t0)
            tu.append(t2 - t1)
            ratios.append((t1 - t0) / (t2 - t1))
            kept &= bool(np.array_equal(r.vertices[r.locked], v[np.sort(locked)]))
        c, u, ratio = statistics.median(tc), statistics.median(tu), statistics.median(ratios)
        print(f"| {k} | {c:.3f} | {u:.3f} | {ratio:.2f} | {kept} | {'PASS' if c <= 1 else 'FAIL'} | "
              f"{'PASS' if ratio <= 4 else 'FAIL'} |")


if __name__ == "__main__":
    main()
