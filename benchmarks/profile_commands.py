"""Stage-by-stage profile of `pdt remesh`, `pdt rig` and `pdt lines` with their shipped models at
their default settings, on inputs of several face counts, run through the CLI in this process.

Inputs are procedural and built before the clock starts: an artist-like shape (remesh), a biped
character (rig) and a garment (lines), each re-meshed densely and split at edge midpoints (which
keeps the geometry, 4x the faces a level) until it has at least half the requested number of faces,
and on to the level nearest it within 1.5x; the table gives the count reached (the PASS/FAIL line
names the input it judged). Each command runs once under cProfile; a stage's time is the cumulative time of the
function(s) that do it (a stage inside another, such as a denoiser step inside sampling, is
counted in both; the rows are not meant to add up), and "wall" is the whole command, profiler
included (its overhead is small here: the work is in torch, numpy and C++ extensions). Targets
(issue 25): remesh of 100k faces, rig of 20k and lines of 30k in at most 10 s each, on 2 cores.

    PYTHONPATH=src .venv/bin/python benchmarks/profile_commands.py            # ~10-15 min on 2 idle cores
    PYTHONPATH=src .venv/bin/python benchmarks/profile_commands.py --quick    # 1k faces only
"""
from __future__ import annotations

import argparse
import cProfile
import contextlib
import io
import pstats
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_header  # noqa: E402

# stage -> function names (cProfile's co_name, with the file's last path parts to disambiguate)
STAGES = {
    "load": [("geometry/io", "load_mesh")],
    "model load": [("pipeline", "load"), ("api", "load")],
    "surface sampling": [("geometry/sampling", "sample_surface")],
    "normals": [("geometry/normals", "estimate_normals")],
    "medial references": [("geometry/medial", "medial_points")],
    "PVCNN": [("models/pvcnn", "forward")],
    "denoiser steps": [("diffusion/samplers", "sample")],
    "SGA queries": [("diffusion/guidance", "grad_x0"), ("diffusion/guidance", "finalize")],
    "clustering": [("geometry/clustering", "cluster")],
    "feature snapping": [("remesh/features", "snap_to_features")],
    "corner ranking": [("remesh/features", "feature_rank")],
    "QEM (bounded)": [("remesh/app", "bounded_qem")],
    "skeleton": [("rigging/bones", "connect_joints")],
    "skin weights": [("rigging/skinning", "skin_weights")],
    "polylines": [("lines/polylines", "extract_polylines")],
    "write": [("geometry/io", "save_mesh"), ("rigging/gltf/write", "write_glb"), ("lines/polyline_io", "write_polylines")],
}


def subdivided(vertices: np.ndarray, faces: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    while len(f) < target / 2 or len(f) * 4 <= target * 1.5:  # at least half the target, at most 1.5x where a level allows
        v, f = trimesh.remesh.subdivide(v, f)
    return v, f


def remesh_input(target: int):
    from pdt.data.artist_procedural import artist_shapes
    from pdt.geometry.densify import densify

    s = artist_shapes(1, seed=7)[0]
    # the densify grid sets the base face count (about 7.8k faces at 48, 15.7k at 68), and each split
    # multiplies it by 4: 48 reaches 125k and 501k, 68 reaches 1.0M
    res = 24 if target < 4000 else 68 if target >= 700_000 else 48
    v, f = densify(s.vertices, s.faces, resolution=res)
    return subdivided(v, f, target)


def rig_input(target: int):
    from pdt.data.characters import random_character

    shape, _ = random_character(np.random.default_rng(5), kind="biped", resolution=24 if target < 5000 else 64)
    return subdivided(shape.vertices, shape.faces, target)


def lines_input(target: int):
    from pdt.data.procedural_garments import garment_shapes_procedural

    s = garment_shapes_procedural(1, 2001)[0]
    return subdivided(s.vertices, s.faces, target)


COMMANDS = {
    "remesh": (remesh_input, lambda i, o: ["remesh", i, "-o", str(Path(o) / "out.obj")]),
    "rig": (rig_input, lambda i, o: ["rig", i, "-o", str(Path(o) / "out.glb")]),
    "lines": (lines_input, lambda i, o: ["lines", i, "-o", str(Path(o) / "out.obj")]),
}
TARGETS = {"remesh": 100_000, "rig": 20_000, "lines": 30_000}


def stage_times(prof: cProfile.Profile) -> dict[str, tuple[float, int]]:
    stats = pstats.Stats(prof, stream=io.StringIO()).stats
    out = {}
    for stage, names in STAGES.items():
        total, calls = 0.0, 0
        for (filename, _, func), (cc, nc, tt, ct, callers) in stats.items():
            path = filename.replace("\\", "/").removesuffix(".py")
            if any(func == name and path.endswith(suffix) for suffix, name in names):
                # skip recursive entries: only calls from outside this stage's own functions count
                if any(c[2] == func and c[0] == filename for c in callers):
                    continue
                total, calls = total + ct, calls + cc
        if calls:
            out[stage] = (total, calls)
    return out


def run(command: str, faces: int, tmp: Path) -> tuple[int, float, dict]:
    from pdt.cli import main as cli_main
    from pdt.geometry.io import Mesh, save_mesh

    make, argv = COMMANDS[command]
    v, f = make(faces)
    src = tmp / f"{command}_{faces}.obj"
    save_mesh(src, Mesh(v, f))
    out = tmp / f"{command}_{faces}_out"
    out.mkdir()
    prof = cProfile.Profile()
    sink = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(sink):
        prof.enable()
        rc = cli_main(argv(str(src), out))
        prof.disable()
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"pdt {' '.join(argv(str(src), out))} exited {rc}:\n{sink.getvalue()}")
    return len(f), wall, stage_times(prof)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--commands", nargs="+", choices=list(COMMANDS), default=list(COMMANDS))
    ap.add_argument("--faces", type=int, nargs="+", default=None,
                    help="input sizes (default: 1k, the command's target size, 100k and 1M)")
    ap.add_argument("--quick", action="store_true", help="1k faces only")
    a = ap.parse_args()
    print_header("pdt remesh / rig / lines, stage by stage (shipped models, default settings)")
    results = {}
    with tempfile.TemporaryDirectory() as d:
        for command in a.commands:
            sizes = a.faces or ([1000] if a.quick else sorted({1000, TARGETS[command], 100_000, 1_000_000}))
            for faces in sizes:
                n, wall, stages = run(command, faces, Path(d))
                results[(command, n)] = (wall, stages)
                print(f"pdt {command}, {n} faces: {wall:.2f} s", flush=True)
    for command in a.commands:
        rows = [(n, *results[(c, n)]) for c, n in results if c == command]
        print(f"\n## pdt {command}\n")
        print("| stage | " + " | ".join(f"{n:,} faces" for n, _, _ in rows) + " |")
        print("|---|" + "---|" * len(rows))
        print("| **wall (whole command)** | " + " | ".join(f"**{w:.2f} s**" for _, w, _ in rows) + " |")
        for stage in STAGES:
            cells = [f"{s[stage][0]:.2f} s" + (f" ({s[stage][1]}x)" if s[stage][1] > 1 else "") if stage in s else "-"
                     for _, _, s in rows]
            if any(c != "-" for c in cells):
                print(f"| {stage} | " + " | ".join(cells) + " |")
        target = TARGETS[command]
        near = min(rows, key=lambda r: abs(np.log(r[0] / target)))
        verdict = "PASS" if near[1] <= 10 else "FAIL"
        print(f"\n{verdict}: pdt {command} of {near[0]:,} faces (target size {target:,}) took {near[1]:.2f} s "
              f"(target <= 10 s{'' if verdict == 'PASS' else f'; {near[1] / 10:.1f}x over'})")
        big = [r for r in rows if r[0] >= 100_000]
        if len(big) >= 2:
            (n0, w0, _), (n1, w1, _) = big[0], big[-1]
            print(f"growth past 100k: {n1 / n0:.1f}x the faces took {w1 / w0:.1f}x the time "
                  f"({'at most linear' if w1 / w0 <= n1 / n0 else 'faster than linear'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
