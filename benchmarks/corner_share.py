"""How many keypoints lie at corners: the evidence behind `pdt remesh`'s corner filter and its
smooth-input rule (pdt.remesh.app.CORNER_SHARE).

For each input, PDT's reference points (N = --points, as `pdt.sample` draws them) are feature-snapped
at --radius and clustered (threshold 0.015, at least 3 points: the shipped checkpoint's), with no
network, and the keypoints are counted by `feature_rank` (0 no face near, 1 flat, 2 crease or
curved strip, 3 corner). Inputs: artist meshes from list files (densified at --resolution, as the
evaluation does), any other mesh files as they are (rigged characters, garments), and three smooth
shapes made here (an icosphere, a capsule, a torus). An input below CORNER_SHARE keeps all its
keypoints in `pdt remesh`.

Run from the repository root:
  PYTHONPATH=src .venv/bin/python benchmarks/corner_share.py --lists runs/train-list.txt runs/test-list.txt \
      --meshes ../shared/data/rigs/quaternius_glb/animals_pack/*.glb ../shared/data/garments/*/*.obj
"""
from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from _common import print_header  # noqa: E402
from feature_snap import dense_of  # noqa: E402
from pdt.remesh.app import CORNER_SHARE  # noqa: E402
from pdt.data.artist import find_meshes, load_artist_mesh  # noqa: E402
from pdt.remesh.baselines import oracle_reference  # noqa: E402
from pdt.geometry.clustering import cluster  # noqa: E402
from pdt.remesh.features import feature_rank, snap_to_features  # noqa: E402
from pdt.geometry.io import Mesh, load_mesh  # noqa: E402
from pdt.geometry.normalize import fit_unit_box  # noqa: E402


def row(name: str, mesh: Mesh, a) -> float:
    v = fit_unit_box(mesh.vertices).apply(mesh.vertices)
    unit = Mesh(v, mesh.faces)
    snapped = snap_to_features(oracle_reference(unit, a.points, a.seed), v, mesh.faces, a.radius)
    kp = cluster(snapped, 0.015, 3).centroids
    hist = np.bincount(feature_rank(kp, v, mesh.faces, a.radius), minlength=4)[:4]
    share = hist[3] / max(len(kp), 1)
    print(f"| {name} | {len(mesh.faces)} | {len(kp)} | {' / '.join(map(str, hist))} | {share:.2f} |", flush=True)
    return share


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lists", nargs="*", default=[], help="list files or folders of artist meshes (densified)")
    ap.add_argument("--meshes", nargs="*", default=[], help="other mesh files, used as they are")
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--radius", type=float, default=0.08)
    ap.add_argument("--resolution", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    print_header("keypoints at corners")
    print(f"N = {a.points}, radius {a.radius}, artist meshes densified at {a.resolution}; smooth below "
          f"{CORNER_SHARE:g}\n")
    print("| input | faces | keypoints | rank 0 / 1 / 2 / 3 | corner share |\n|---|---|---|---|---|")
    groups: dict[str, list[float]] = {}
    for lst in a.lists:
        for p in find_meshes(lst):
            groups.setdefault("artist meshes (densified)", []).append(
                row(f"{p.parent.name}/{p.name}", dense_of(load_artist_mesh(p), a.resolution), a))
    for p in a.meshes:
        groups.setdefault("other meshes", []).append(row(os.path.basename(p), load_mesh(p), a))
    smooth = {"icosphere": trimesh.creation.icosphere(5),
              "capsule": trimesh.creation.capsule(1.0, 0.5, count=(64, 64)),
              "torus": trimesh.creation.torus(1.0, 0.3, major_sections=128, minor_sections=64)}
    for name, tm in smooth.items():
        groups.setdefault("smooth shapes", []).append(row(name, Mesh(np.asarray(tm.vertices), np.asarray(tm.faces)), a))
    print()
    for g, shares in groups.items():
        below = sum(s < CORNER_SHARE for s in shares)
        print(f"{g}: corner share {min(shares):.2f} to {max(shares):.2f}; {below} of {len(shares)} count as smooth")


if __name__ == "__main__":
    main()
