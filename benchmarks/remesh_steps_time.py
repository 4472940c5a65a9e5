"""`pdt remesh` end to end at several sampling step counts, side by side in one run, on the
profile's inputs (benchmarks/profile_commands.py: a procedural artist-like shape densified, then
split at edge midpoints to the face count): wall time of the whole command (a fresh process each,
the shipped model, every other option at its default), the keypoints and faces it returned, and
the fidelity rounds it needed (its `note:` lines). Steps alternate, each setting run --repeat times.

    PYTHONPATH=src python benchmarks/remesh_steps_time.py --faces 1000 100000 --steps 100 25
"""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_header  # noqa: E402
from profile_commands import remesh_input  # noqa: E402

from pdt.geometry.io import Mesh, save_mesh  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--faces", type=int, nargs="+", default=[1000, 100000])
    ap.add_argument("--steps", type=int, nargs="+", default=[100, 25])
    ap.add_argument("--repeat", type=int, default=1)
    a = ap.parse_args()
    print_header("pdt remesh end to end against sampling steps")
    src = Path(__file__).parents[1] / "src"
    print("\n| input faces | steps | run | wall s | keypoints | output faces | fidelity rounds |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for target in a.faces:
            v, f = remesh_input(target)
            mesh = Path(tmp) / f"in{target}.obj"
            save_mesh(mesh, Mesh(v, f))
            for run in range(a.repeat):
                for steps in a.steps:
                    out = Path(tmp) / f"out{target}_{steps}_{run}.obj"
                    t0 = time.perf_counter()
                    r = subprocess.run([sys.executable, "-m", "pdt.cli", "remesh", str(mesh), "-o", str(out),
                                        "--steps", str(steps), "--quiet"], capture_output=True, text=True,
                                       env={"PYTHONPATH": str(src), "PATH": "/usr/bin:/bin"})
                    wall = time.perf_counter() - t0
                    if r.returncode:
                        print(f"| {len(f)} | {steps} | {run} | failed: {r.stderr.strip()[-200:]} | | | |")
                        continue
                    kp = re.search(r"-> (\d+) keypoints", r.stdout)
                    faces = re.search(r"(\d+) faces", r.stdout)
                    rounds = re.search(r"\((\d+) rounds?\)", r.stderr)
                    print(f"| {len(f)} | {steps} | {run} | {wall:.2f} | {kp.group(1) if kp else '?'} | "
                          f"{faces.group(1) if faces else '?'} | {rounds.group(1) if rounds else 0} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
