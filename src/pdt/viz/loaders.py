"""Loading pdt's outputs into a `pdt.viz.scene.Scene`.

`load_scene(files)` turns pdt's output files into layers, recognising each by its content:

- a `pdt sample` output directory (points.ply, structure.ply [, trajectory.npz, structure.json]):
  "reference points" (ref_x/ref_y/ref_z), "transformed points" (coloured by cluster), "structure
  points" (sized by cluster size), "trajectory"; and the "input mesh" that structure.json names,
  when that file still exists and no mesh was given;
- a mesh (.obj/.ply/.off/.stl/.glb/.gltf) -> "mesh", plus its sibling OUT.keypoints.ply
  ("keypoints", what `pdt remesh` writes beside OUT);
- a skinned .glb/.gltf (what `pdt rig -o X.glb` writes) -> "mesh", "joints", "bones";
- a rig .json or RigNet .txt -> "joints", "bones" (plus the mesh OUT.obj that `pdt rig` writes
  beside a .txt);
- feature lines (OBJ with `l` elements and no faces, PLY with edges, JSON) -> "feature lines";
- a points PLY / .npy / .xyz -> a point layer ("keypoints" / "joints" for *.keypoints.ply /
  *.joints.ply); a bare trajectory.npz -> "trajectory"; a structure.json -> "structure points".

Each file is one *group*. When several groups hold a mesh (an input and its remeshed result),
every mesh group after the first gets an x offset that puts it beside the previous ones; layers
keep their offset in `layer.offset`, applied by `Scene.bounds(side_by_side=True)`, by the viewer's
"side by side" toggle and by `render(..., layout="side")`; groups without a mesh stay at the origin.
Layer names are unique: a repeated name gets the file name appended.

The layers of each file are read by `pdt.viz.file_layers` (`load_layers`, `rig_layers`,
`polyline_layer`, importable from here too); this module puts them together.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.viz.file_layers import load_layers, polyline_layer, rig_layers
from pdt.viz.scene import MESH_COLOR, SECOND_MESH_COLOR, Layer, MeshLayer, Scene

__all__ = ["load_scene", "load_layers", "to_scene", "rig_layers", "polyline_layer"]

# =============================================================================================
# loading


def to_scene(obj, **kw) -> Scene:
    """A Scene from a Scene (returned as is), a pdt Mesh, a path, or a list of paths."""
    if isinstance(obj, Scene):
        return obj
    from pdt.geometry.io import Mesh

    if isinstance(obj, Mesh):
        s = Scene()
        if obj.is_point_cloud:
            s.add_points("points", obj.vertices)
        else:
            s.add_mesh("mesh", obj.vertices, obj.faces)
        return s
    if isinstance(obj, (str, os.PathLike)):
        obj = [obj]
    return load_scene(list(obj), **kw)


def _check_coordinates(path: Path, layers: list[Layer]) -> None:
    """PdtError when a layer read from `path` holds NaN, infinite or absurdly large coordinates (readers
    of rigs and polylines do not all go through load_mesh's check): a picture of them would be empty or
    an HTML page with inf in it."""
    from pdt.geometry.io import MAX_COORDINATE

    for layer in layers:
        for name, value in vars(layer).items():
            if isinstance(value, np.ndarray) and value.dtype.kind == "f" and value.size:
                if not np.isfinite(value).all() or np.abs(value).max() > MAX_COORDINATE:
                    raise PdtError(f"{path}: {layer.name} ({name}) has NaN, infinite or coordinates beyond "
                                   f"+-{MAX_COORDINATE:.0e}")


def load_scene(files, layout: str = "side", siblings: bool = True, title: str | None = None) -> Scene:
    """Load pdt outputs (paths: files or `pdt sample` directories) into one Scene.

    layout: "side" puts every mesh group after the first beside the previous ones (offset
    along x), "overlay" keeps all at their coordinates (the offsets are still recorded, so the
    viewer can switch). siblings: also load OUT.keypoints.ply beside a mesh OUT, the mesh
    OUT.obj beside a RigNet OUT.txt, and the input mesh a sample's structure.json names.
    """
    if layout not in ("side", "overlay"):
        raise PdtError(f"layout {layout!r}: use 'side' or 'overlay'")
    paths = [Path(f) for f in files]
    if not paths:
        raise PdtError("no files to show")
    given = {p.resolve() for p in paths}
    groups: list[list[Layer]] = []
    for g, path in enumerate(paths):
        layers = load_layers(path, siblings=siblings, exclude=given)
        _check_coordinates(path, layers)
        for layer in layers:
            layer.group = g
            layer.source = layer.source or str(path)
        groups.append(layers)
    # an input mesh named by a sample's structure.json only when no mesh was given at all
    if any(isinstance(layer, MeshLayer) and not getattr(layer, "_implied", False) for grp in groups for layer in grp):
        groups = [[layer for layer in grp if not getattr(layer, "_implied", False)] for grp in groups]
    _place_side_by_side(groups)
    scene = Scene(title=title if title is not None else ", ".join(p.name or str(p) for p in paths))
    # a name that several files give (two meshes) gets each file's name appended
    from collections import Counter

    counts = Counter(layer.name for grp in groups for layer in grp)
    for g, grp in enumerate(groups):
        for layer in grp:
            if counts[layer.name] > 1:
                layer.name = f"{layer.name} ({paths[g].name or paths[g]})"
            scene.add(layer)
    if not scene.layers:
        raise PdtError(f"{', '.join(map(str, paths))}: nothing to show")
    return scene


def _place_side_by_side(groups: list[list[Layer]]) -> None:
    mesh_groups = [g for g in groups if any(isinstance(layer, MeshLayer) for layer in g)]
    if len(mesh_groups) < 2:
        return
    boxes = []
    for g in mesh_groups:
        p = np.concatenate([layer.coordinates() for layer in g])
        boxes.append((p.min(axis=0), p.max(axis=0)))
    gap = 0.15 * max(float(np.max(hi - lo)) for lo, hi in boxes)
    right = boxes[0][1][0]
    for k, g in enumerate(mesh_groups[1:], 1):
        lo, hi = boxes[k]
        dx = right + gap - lo[0]
        for layer in g:
            layer.offset = np.array([dx, 0.0, 0.0])
        right = hi[0] + dx
    # later mesh groups get another mesh colour
    for g in mesh_groups[1:]:
        for layer in g:
            if isinstance(layer, MeshLayer) and layer.color == MESH_COLOR:
                layer.color = SECOND_MESH_COLOR

