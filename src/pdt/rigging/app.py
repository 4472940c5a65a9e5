"""Rigging (paper 5.2, and beyond it): character mesh -> PDT joints inside the body -> a skeleton
with skin weights that a user can animate.

1. PDT with inward SGA (points pushed along reverse normals and kept inside by generalised winding
   number, so open and multi-part meshes work) and clustering -> joints (unit-box frame);
2. `connect_joints`: a minimum spanning tree whose edge cost penalises segments leaving the body,
   rooted at the most central joint;
3. `skin_weights`: bone heat (Pinocchio) -> per-vertex weights on the joints;
4. everything is mapped back to the input's coordinates (a character in centimetres stays in cm).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.io import Mesh
from pdt.geometry.normalize import fit_unit_box
from pdt.pipeline import sample
from pdt.rigging.rig import Rig

RIG_FORMATS = ("glb", "rignet", "json")


@dataclass
class RigResult:
    joints: np.ndarray  # (J, 3) predicted (or given) joints, input coordinates
    rig: Rig | None  # skeleton + skin weights in input coordinates (None for a point cloud)
    mesh: Mesh  # the input mesh
    notes: list[str] = field(default_factory=list)


def rig(mesh: Mesh, *, model=None, joints: np.ndarray | None = None, num_points: int | None = None,
        steps: int | None = None, threshold: float | None = None, min_cluster: int | None = None, seed: int = 0,
        weights: str = "heat", progress: bool = False) -> RigResult:
    """Rig `mesh` from PDT joints (a loaded joints model) or from given `joints` (J, 3, input coordinates)."""
    from pdt.rigging.bones import connect_joints
    from pdt.rigging.skinning import skin_weights

    notes: list[str] = []
    if joints is None:
        if model is None:
            raise PdtError("rigging needs a checkpoint (--checkpoint) or joints (--joints)")
        res = sample(model, mesh, num_points=num_points, steps=steps, sga="inward", threshold=threshold,
                     min_cluster=min_cluster, seed=seed, progress=progress)
        joints, notes = res.structure, list(res.notes)
    else:
        joints = np.asarray(joints, dtype=np.float64).reshape(-1, 3)
        if not np.all(np.isfinite(joints)):
            raise PdtError("joints must be finite")
    if mesh.faces is None or len(mesh.faces) == 0:
        return RigResult(joints, None, mesh,
                         notes + ["the input is a point cloud: a skeleton and skin weights need faces; only joints were predicted"])
    if len(joints) == 0:
        raise PdtError("no joints were predicted (is the checkpoint a trained joints model?)")
    norm = fit_unit_box(mesh.vertices)
    verts = norm.apply(mesh.vertices)
    unit = connect_joints(norm.apply(joints), verts, mesh.faces)
    w = skin_weights(verts, mesh.faces, unit, method=weights)
    out = Rig(unit.names, norm.undo(unit.joints), unit.parents, unit.deforming, w, dict(unit.meta))
    return RigResult(out.joints, out, mesh, notes)


def rig_format(path, fmt: str | None) -> str:
    """The output format: --format, else from the suffix (.glb/.gltf -> glb, .txt -> rignet, .json)."""
    from pathlib import Path

    if fmt:
        if fmt not in RIG_FORMATS:
            raise PdtError(f"unknown rig format {fmt!r}; use one of {', '.join(RIG_FORMATS)}")
        return fmt
    suffix = Path(path).suffix.lower()
    by_suffix = {".glb": "glb", ".txt": "rignet", ".json": "json"}
    if suffix not in by_suffix:
        raise PdtError(f"{path}: cannot tell the rig format from the suffix; use .glb, .txt or .json, or --format")
    return by_suffix[suffix]


def write_rig(result: RigResult, path, fmt: str | None = None) -> list:
    """Write the rig as GLB (skinned mesh + armature), RigNet text (+ the mesh as OBJ beside it,
    since RigNet's skin lines index its vertices) or JSON (joints and bones). Atomic."""
    from pathlib import Path

    from pdt.geometry.io import save_mesh
    from pdt.rigging.gltf import write_glb
    from pdt.rigging.io import write_rig_json, write_rignet

    path = Path(path)
    fmt = rig_format(path, fmt)
    if result.rig is None:
        raise PdtError("no skeleton to write (the input was a point cloud); the joints alone can be saved as PLY")
    if fmt == "glb":
        if path.suffix.lower() != ".glb":
            raise PdtError(f"{path}: GLB output needs a .glb file name")
        return [write_glb(path, result.mesh.vertices, result.mesh.faces, result.rig)]
    if fmt == "json":
        return [write_rig_json(path, result.rig)]
    mesh_path = path.with_suffix(".obj")
    return [write_rignet(path, result.rig), save_mesh(mesh_path, result.mesh)]
