"""How much the fidelity bound (`pdt remesh --max-error`) costs in faces and QEM rounds, over the
shared low-poly meshes, with the hostile keypoints of tests/remesh/test_remesh_fidelity.py (the
artist's vertices of the upper half only, so that QEM alone would lose the lower half).

Prints one line per run: meshes, wall time, output faces summed (fewer is better: every output is
within the bound), QEM rounds (mean, max), outputs that are the input itself, and the largest
reported error (a fraction of the diagonal). Run it on two checkouts to compare fidelity-loop versions:

    python benchmarks/fidelity_sweep.py --densified --every 8
    PYTHONPATH=/path/to/other/checkout/src python benchmarks/fidelity_sweep.py --densified --every 8
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_header  # noqa: E402

import pdt.remesh.app as app  # noqa: E402
from pdt.errors import PdtError  # noqa: E402
from pdt.geometry.densify import densify  # noqa: E402
from pdt.geometry.io import Mesh, load_mesh  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[1].parent / "shared" / "data" / "lowpoly"))
    ap.add_argument("--densified", action="store_true", help="densify each mesh first (resolution 64, as the test)")
    ap.add_argument("--every", type=int, default=1, help="every k-th mesh (sorted by path)")
    a = ap.parse_args()
    print_header(f"fidelity sweep: {'densified' if a.densified else 'raw'} meshes of {a.data}, every {a.every}; "
                 f"pdt from {Path(app.__file__).resolve().parents[2]}")
    rounds = []
    original = app.bounded_qem

    def counted(*args, **kwargs):
        out = original(*args, **kwargs)
        rounds.append(out[2].rounds)
        return out

    app.bounded_qem = counted
    paths = sorted(Path(a.data).rglob("*.glb"))[::a.every]
    if not paths:
        sys.exit(f"error: no .glb under {a.data}")
    faces, inputs, errors, start = [], [], [], time.perf_counter()
    for path in paths:
        mesh = load_mesh(path)
        keypoints = mesh.vertices[mesh.vertices[:, 1] >= np.median(mesh.vertices[:, 1])]
        if a.densified:
            try:
                mesh = Mesh(*densify(mesh.vertices, mesh.faces, resolution=64))
            except PdtError:  # an open sheet: thickened, as the evaluation does
                mesh = Mesh(*densify(mesh.vertices, mesh.faces, resolution=64, shell=1))
        res = app.remesh(mesh, keypoints=keypoints)
        faces.append(len(res.mesh.faces))
        inputs.append(len(mesh.faces))
        errors.append(res.error)
    faces, inputs = np.array(faces), np.array(inputs)
    print(f"{len(paths)} meshes, {time.perf_counter() - start:.0f} s: output faces {faces.sum()} (inputs {inputs.sum()}); "
          f"QEM rounds mean {np.mean(rounds):.2f}, max {max(rounds)}; the input itself {int((faces == inputs).sum())}; "
          f"largest error {max(errors):.4f} of the diagonal")


if __name__ == "__main__":
    main()
