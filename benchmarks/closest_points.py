"""Closest-point queries and inside tests, the per-step cost of SGA, side by side in one run.

Closest points: libigl's AABB tree (the previous backend) against fcpw's BVH
(pdt.geometry.proximity.SurfaceQuery). For each mesh and query set, both backends answer the same
2048 queries; repetitions are interleaved and the medians compared. It also prints the largest
disagreement in distance.

Inside tests (inward SGA asks one every step): libigl's fast winding number (which rebuilds its
tree on every call) against fcpw's ray parity, which SurfaceQuery uses on closed, oriented,
one-piece meshes, on the procedural characters and the icospheres; it prints how many of the
answers differ (none may) among the queries farther than 1e-6 of the diagonal from the surface.

Run from the repository root:  PYTHONPATH=src .venv/bin/python benchmarks/closest_points.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import igl  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from _common import median, print_header, timed  # noqa: E402
from pdt.geometry.proximity import SurfaceQuery  # noqa: E402


def query_sets(v: np.ndarray, f: np.ndarray, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    on = trimesh.Trimesh(v, f, process=False).sample(n, seed=int(rng.integers(1 << 31)))
    return {
        "near (surface + 0.01 noise)": on + rng.normal(scale=0.01, size=on.shape),
        "inside (N(0, 0.2^2))": rng.normal(scale=0.2, size=(n, 3)),
        "far (N(0, 2^2))": rng.normal(scale=2.0, size=(n, 3)),
    }


def interleaved(first, second, repeats: int) -> tuple[float, float]:
    """Median seconds of two calls timed in alternating order (which goes first swaps every repeat)."""
    times: tuple[list, list] = ([], [])
    for r in range(repeats):
        for i in ((0, 1) if r % 2 == 0 else (1, 0)):
            times[i].append(timed(first if i == 0 else second))
    return median(times[0]), median(times[1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--points", type=int, default=2048)
    p.add_argument("--subdivisions", nargs="+", type=int, default=[5, 7],
                   help="icosphere subdivision levels (5: 20,480 faces; 7: 327,680 faces)")
    p.add_argument("--repeats", type=int, default=15)
    p.add_argument("--quick", action="store_true", help="smoke run: level 5 only, 3 repeats")
    a = p.parse_args()
    if a.quick:
        a.subdivisions, a.repeats = [5], 3
    print_header(f"closest_points: libigl AABB vs fcpw BVH, {a.points} queries, {a.repeats} interleaved repeats")
    rng = np.random.default_rng(0)
    print("\n| mesh | faces | queries | libigl ms | fcpw ms | speed-up | max distance difference |")
    print("|---|---|---|---|---|---|---|")
    for level in a.subdivisions:
        ico = trimesh.creation.icosphere(subdivisions=level, radius=0.5)
        v, f = np.asarray(ico.vertices, dtype=np.float64), np.asarray(ico.faces, dtype=np.int64)
        tree = igl.AABB()
        tree.init(v, f)
        fast = SurfaceQuery(v, f)
        for name, q in query_sets(v, f, a.points, rng).items():
            q = np.ascontiguousarray(q)
            mi, mf = interleaved(lambda: tree.squared_distance(v, f, q), lambda: fast.closest(q), a.repeats)
            d_igl = np.sqrt(tree.squared_distance(v, f, q)[0])
            d_fast = np.sqrt(fast.closest(q)[1])
            print(f"| icosphere-{level} | {len(f)} | {name} | {mi * 1e3:.1f} | {mf * 1e3:.1f} | {mi / mf:.2f}x | "
                  f"{np.abs(d_igl - d_fast).max():.1e} |", flush=True)
    inside_tests(a, rng)


def inside_tests(a: argparse.Namespace, rng: np.random.Generator) -> None:
    from pdt.data.characters import characters

    meshes = [(shape.name, shape.vertices, shape.faces) for shape, _ in characters(3, 0)]
    for level in a.subdivisions:
        ico = trimesh.creation.icosphere(subdivisions=level, radius=0.5)
        meshes.append((f"icosphere-{level}", np.asarray(ico.vertices), np.asarray(ico.faces)))
    print("\n| mesh | faces | queries | libigl winding number ms | fcpw ray parity ms | speed-up | answers that differ (off the surface) |")
    print("|---|---|---|---|---|---|---|")
    for name, v, f in meshes:
        v, f = np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)
        fast = SurfaceQuery(v, f)
        if not fast.uses_ray_parity:
            print(f"| {name} | {len(f)} | - | - | - | - | not a closed one-piece mesh: winding number kept |")
            continue
        for count in (512, a.points):
            on = trimesh.Trimesh(v, f, process=False).sample(count, seed=int(rng.integers(1 << 31)))
            q = np.ascontiguousarray(on + rng.normal(scale=0.01, size=on.shape))
            mi, mf = interleaved(lambda: igl.fast_winding_number(v, f, q), lambda: fast.inside(q), a.repeats)
            # within 1e-6 of the diagonal from the surface the two differ by design (there it is "on")
            away = ~fast._on_surface(q)
            differ = int(((igl.fast_winding_number(v, f, q) > 0.5) != fast.inside(q))[away].sum())
            print(f"| {name} | {len(f)} | {count} near the surface | {mi * 1e3:.1f} | {mf * 1e3:.2f} | {mi / mf:.1f}x | "
                  f"{differ} |", flush=True)


if __name__ == "__main__":
    main()
