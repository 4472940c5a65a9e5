"""`pdt rig` on a 1M-face character in centimetres: wall time, peak memory, GLB validity.

A procedural biped (resolution 96) is scaled to centimetres and subdivided (midpoints) past one
million faces, then rigged through the CLI, with a joints checkpoint (PDT with inward SGA) or, without
one, from the character's own joints (skeleton assembly and skin weights only).

Run from the repository root:
  PYTHONPATH=src .venv/bin/python benchmarks/rig_large.py [--checkpoint runs/joints/checkpoint.safetensors]
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import print_header  # noqa: E402
from pdt.data.characters import random_character  # noqa: E402
from pdt.geometry.io import Mesh, save_mesh  # noqa: E402
from pdt.rigging.gltf import validate_glb  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--faces", type=int, default=1_000_000)
    a = p.parse_args()
    print_header("rig_large: pdt rig on a 1M-face character in centimetres")
    shape, _ = random_character(np.random.default_rng(5), kind="biped", resolution=96)
    v, f = shape.vertices * 180.0, shape.faces
    while len(f) < a.faces:
        v, f = trimesh.remesh.subdivide(v, f)
    with tempfile.TemporaryDirectory() as tmp:
        mesh, out = Path(tmp) / "big.obj", Path(tmp) / "big.glb"
        save_mesh(mesh, Mesh(v, f))
        cmd = [sys.executable, "-m", "pdt.cli", "rig", str(mesh), "-o", str(out), "--quiet"]
        if a.checkpoint:
            cmd += ["--checkpoint", a.checkpoint]
        else:
            np.save(Path(tmp) / "joints.npy", shape.targets * 180.0)
            cmd += ["--joints", str(Path(tmp) / "joints.npy")]
        print(f"mesh: {len(v)} vertices, {len(f)} faces; joints from {'PDT' if a.checkpoint else 'the generator'}")
        t = time.time()
        r = subprocess.run(cmd, capture_output=True, text=True)
        secs = time.time() - t
        print(f"exit {r.returncode} in {secs:.0f} s: {r.stdout.strip()} {r.stderr.strip()[-300:]}")
        print(f"peak memory of pdt rig: {resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**20:.2f} GiB")
        if r.returncode == 0:
            print(f"validate_glb: {validate_glb(out) or 'valid'}")


if __name__ == "__main__":
    main()
