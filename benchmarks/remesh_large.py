"""Remeshing a 2M-face input: time and peak memory of `pdt.remesh.app.remesh` from given keypoints
(the keypoints are the vertices of a coarse sphere; the dense input is a 2M-face UV sphere), and of
the feature snapping that `pdt remesh` applies to a model's transformed points (--snap-points
surface samples, as many as the reference points).

    PYTHONPATH=src .venv/bin/python benchmarks/remesh_large.py [--faces 2000000] [--snap-points 8192]
"""
from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).parents[1] / "src"))
from pdt.remesh.app import remesh  # noqa: E402
from pdt.geometry.io import Mesh  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--faces", type=int, default=2_000_000)
    p.add_argument("--snap-points", type=int, default=8192, help="points to feature-snap (0: skip)")
    a = p.parse_args()
    n = int(np.sqrt(a.faces / 4))  # a UV sphere with count [n, n] has about 4 n^2 faces
    m = trimesh.creation.uv_sphere(radius=0.5, count=[n, n])
    m.merge_vertices()
    dense = Mesh(np.asarray(m.vertices), np.asarray(m.faces))
    keypoints = np.asarray(trimesh.creation.icosphere(2, radius=0.5).vertices)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    t0 = time.perf_counter()
    r = remesh(dense, keypoints=keypoints)
    dt = time.perf_counter() - t0
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(f"command: {' '.join(sys.argv)}")
    print(f"input {len(dense.vertices)} vertices, {len(dense.faces)} faces; {len(keypoints)} keypoints -> "
          f"{len(r.locked)} locked -> output {len(r.mesh.vertices)} vertices, {len(r.mesh.faces)} faces")
    print(f"remesh time {dt:.1f} s; peak RSS {rss1:.2f} GiB (after building the input: {rss0:.2f} GiB)")
    for note in r.notes:
        print(f"note: {note}")
    if a.snap_points:
        from pdt.remesh.features import snap_to_features
        from pdt.geometry.sampling import sample_surface

        pts = sample_surface(dense.vertices, dense.faces, a.snap_points, np.random.default_rng(0))[0]
        t0 = time.perf_counter()
        moved = snap_to_features(pts, dense.vertices, dense.faces, 0.08)
        dt = time.perf_counter() - t0
        rss2 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
        print(f"feature snapping of {len(pts)} surface points (radius 0.08): {dt:.1f} s; peak RSS {rss2:.2f} GiB; "
              f"median move {np.median(np.linalg.norm(moved - pts, axis=1)):.2e}")


if __name__ == "__main__":
    main()
