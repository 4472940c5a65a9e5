"""How bounded QEM (`pdt remesh --max-error`) grows with the input's face count, all sizes in one run.

Inputs: the profile's procedural artist shape (`benchmarks/profile_commands.py`), densified and split at
edge midpoints to about the face counts asked for. Keypoints: the input vertices nearest the artist's
own vertices ("artist", what a perfect network would give), and the same restricted to the upper half
of the shape ("upper half", the hostile case of the fidelity test: a part left uncovered, so the bound
needs rounds). Each row is timed once; the error is measured again with other samples.
An output of as many faces as the input is the input returned whole (no simplification held the bound).

    PYTHONPATH=src .venv/bin/python benchmarks/bounded_qem_growth.py --faces 40000 100000 500000
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_header  # noqa: E402

from pdt.data.artist_procedural import artist_shapes  # noqa: E402
from pdt.geometry.densify import densify  # noqa: E402
from pdt.geometry.weld import weld  # noqa: E402
from pdt.remesh import app  # noqa: E402
from pdt.remesh.fidelity import hausdorff  # noqa: E402

BASE_RESOLUTION, BASE_FACES = 48, 7824  # the profile's shape densified at 48: 7,824 faces


def dense_input(target: int):
    """The artist shape and a dense version of it with about `target` faces (densified at a resolution
    chosen so that two or three midpoint splits reach it)."""
    s = artist_shapes(1, seed=7)[0]
    splits = 2 if target <= 4 * 4 * BASE_FACES * 1.5 else 3
    res = int(round(BASE_RESOLUTION * np.sqrt(target / (BASE_FACES * 4**splits))))
    v, f = densify(s.vertices, s.faces, resolution=max(res, 16))
    for _ in range(splits):
        v, f = trimesh.remesh.subdivide(v, f)
    v, f, _ = weld(v, f, 0.0)
    return s, v, f


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faces", type=int, nargs="+", default=[40_000, 100_000, 500_000])
    ap.add_argument("--kinds", nargs="+", choices=["artist", "upper half"], default=["artist", "upper half"])
    ap.add_argument("--max-error", type=float, default=app.MAX_ERROR)
    a = ap.parse_args()
    print_header("bounded QEM against the input's face count")
    print("| input faces | keypoints | time | output faces | rounds | added | error (remeasured) |")
    print("|---|---|---|---|---|---|---|")
    times: dict[str, list[tuple[int, float]]] = {}
    for target in a.faces:
        s, v, f = dense_input(target)
        near = np.unique(cKDTree(v).query(s.vertices)[1])
        kinds = {"artist": near, "upper half": near[v[near, 1] >= np.median(v[near, 1])]}
        diag = float(np.linalg.norm(np.ptp(v, axis=0)))
        bound = app.BOUND_MARGIN * a.max_error * diag
        for kind in a.kinds:
            keys = kinds[kind]
            t0 = time.perf_counter()
            q, _, fid = app.bounded_qem(v, f, keys, bound=bound)
            dt = time.perf_counter() - t0
            err = hausdorff(v, f, q.vertices, q.faces, samples=40000, seed=11).distance / diag
            times.setdefault(kind, []).append((len(f), dt))
            print(f"| {len(f):,} | {kind} ({len(keys)}) | {dt:.2f} s | {len(q.faces):,} | {fid.rounds} | "
                  f"{fid.added} | {fid.error / diag:.3%} ({err:.3%}) |", flush=True)
    print()
    for kind, rows in times.items():
        for (n0, t0), (n1, t1) in zip(rows, rows[1:]):
            print(f"{kind}: {n1 / n0:.1f}x the faces ({n0:,} -> {n1:,}) took {t1 / t0:.1f}x the time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
