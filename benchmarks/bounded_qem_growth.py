"""How bounded QEM (`pdt remesh --max-error`) grows with the input's face count, with and without the
working mesh of inputs above `PRE_DECIMATE_FACES` (decimated once, the rounds run on it), side by side
in one run.

Inputs: the profile's procedural artist shape (`benchmarks/profile_commands.py`), densified and split at
edge midpoints to about the face counts asked for. Keypoints: the input vertices nearest the artist's
own vertices ("artist", what a perfect network would give), and the same restricted to the upper half
of the shape ("upper half", the hostile case of the fidelity test: a part left uncovered, so the bound
needs rounds). Each row is timed once; the error is measured again with other samples.

    PYTHONPATH=src .venv/bin/python benchmarks/bounded_qem_growth.py --faces 100000 500000 1000000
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
    ap.add_argument("--faces", type=int, nargs="+", default=[100_000, 500_000, 1_000_000])
    ap.add_argument("--without-up-to", type=int, default=600_000,
                    help="run the old way (no working mesh) only up to this many faces (it is the slow one)")
    ap.add_argument("--max-error", type=float, default=app.MAX_ERROR)
    a = ap.parse_args()
    print_header("bounded QEM against the input's face count, with and without the working mesh")
    print(f"working mesh ({app.WORK_FACES:,} faces) above {app.PRE_DECIMATE_FACES:,} input faces by default; here "
          f"asked for (pre_decimate=0) or not (None) on every input; 'used' says whether it passed its check\n")
    print("| input faces | keypoints | working mesh | time | output faces | rounds | added | error (remeasured) |")
    print("|---|---|---|---|---|---|---|---|")
    times: dict[tuple[str, str], list[tuple[int, float]]] = {}
    for target in a.faces:
        s, v, f = dense_input(target)
        near = np.unique(cKDTree(v).query(s.vertices)[1])
        kinds = {"artist": near, "upper half": near[v[near, 1] >= np.median(v[near, 1])]}
        diag = float(np.linalg.norm(np.ptp(v, axis=0)))
        bound = app.BOUND_MARGIN * a.max_error * diag
        for kind, keys in kinds.items():
            for pre in (0, None):
                if pre is None and len(f) > a.without_up_to:
                    continue
                t0 = time.perf_counter()
                q, _, fid = app.bounded_qem(v, f, keys, bound=bound, pre_decimate=pre)
                dt = time.perf_counter() - t0
                err = hausdorff(v, f, q.vertices, q.faces, samples=40000, seed=11).distance / diag
                label = "yes" if pre == 0 else "no"
                used = f"used, {fid.working:,} F" if fid.working else "not used"
                times.setdefault((kind, label), []).append((len(f), dt))
                print(f"| {len(f):,} | {kind} ({len(keys)}) | {label} ({used}) | {dt:.2f} s | {len(q.faces):,} | {fid.rounds} | "
                      f"{fid.added} | {fid.error / diag:.3%} ({err:.3%}) |", flush=True)
    print()
    for (kind, label), rows in times.items():
        if len(rows) >= 2:
            (n0, t0), (n1, t1) = rows[0], rows[-1]
            print(f"{kind}, working mesh {label}: {n1 / n0:.1f}x the faces took {t1 / t0:.1f}x the time")
    for kind in ("artist", "upper half"):
        yes = dict(times.get((kind, "yes"), []))
        no = dict(times.get((kind, "no"), []))
        for n in sorted(set(yes) & set(no)):
            print(f"{kind}, {n:,} faces: without / with the working mesh = {no[n] / yes[n]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
