"""The public functions: `train`, `export`, `load`, `sample`, `remesh`, `rig`, `extract_lines`, the writers of
their results (`write_transform`, `save_remesh`, `save_rig`, `save_lines`) and the pictures of them
(`view`, `render`). The CLI's verbs call these.

`load`, `sample` and the model container live in `pdt.pipeline` (below the applications) and are
re-exported here; `train` imports the trainer only when called, so inference never loads it.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pdt.config import Config, load_config
from pdt.geometry.io import Mesh, load_mesh
from pdt.lines.app import LINE_FORMATS, extract_lines as _extract
from pdt.pipeline import PDTModel, Transform, check_sample_options, load, sample
from pdt.remesh.app import remesh as _remesh
from pdt.rigging.app import rig as _rig, rig_format

__all__ = ["LINE_FORMATS", "PDTModel", "Transform", "check_sample_options", "export", "extract_lines", "load",
           "remesh", "render", "rig", "rig_format", "sample", "save_lines", "save_remesh", "save_rig", "train", "view",
           "write_transform"]


def remesh(model: "PDTModel | None", shape: Mesh | str | Path, **kwargs):
    """Remesh a dense mesh (see `pdt.remesh.app.remesh`); `model` None needs keypoints=..."""
    mesh = shape if isinstance(shape, Mesh) else load_mesh(shape)
    return _remesh(mesh, model=model, **kwargs)


def rig(model: "PDTModel | None", shape: Mesh | str | Path, **kwargs):
    """Rig a character mesh (see `pdt.rigging.app.rig`); `model` None needs joints=..."""
    mesh = shape if isinstance(shape, Mesh) else load_mesh(shape)
    return _rig(mesh, model=model, **kwargs)


def extract_lines(model: "PDTModel | None", shape: Mesh | str | Path, **kwargs):
    """Feature lines of a garment mesh (see `pdt.lines.app.extract_lines`); `model` None needs points=..."""
    mesh = shape if isinstance(shape, Mesh) else load_mesh(shape)
    return _extract(mesh, model=model, **kwargs)


def train(config: Config | str, out_dir: str | Path, *, overrides: list[str] | None = None, resume: bool = False,
          device: str = "cpu", progress: bool = True) -> Path:
    """Train a model; returns the path of the final checkpoint (out_dir/checkpoint.safetensors)."""
    from pdt.training import Trainer

    cfg = load_config(config, overrides) if isinstance(config, (str, Path)) else config.override(overrides or [])
    return Trainer(cfg, out_dir, device=device, resume=resume, progress=progress).fit()


def write_transform(res: Transform, out: Path, extra: dict | None = None) -> list[Path]:
    """Write a Transform into directory `out`: points.ply, structure.ply, structure.json [, trajectory.npz]."""
    from pdt.geometry.io import atomic_write, make_folder, save_points_ply

    make_folder(out)
    paths = []
    p = out / "points.ply"
    save_points_ply(p, res.points, {"ref_x": res.reference[:, 0], "ref_y": res.reference[:, 1],
                                    "ref_z": res.reference[:, 2], "cluster": res.labels})
    paths.append(p)
    p = out / "structure.ply"
    save_points_ply(p, res.structure, {"size": res.cluster_sizes})
    paths.append(p)
    doc = dict(extra or {}, structure=res.structure.tolist(), cluster_sizes=res.cluster_sizes.tolist(),
               num_points=len(res.points), notes=res.notes, normalization=res.normalization.to_dict())
    p = out / "structure.json"
    atomic_write(p, lambda tmp: tmp.write_text(json.dumps(doc, indent=1)))
    paths.append(p)
    if res.trajectory_x:
        p = out / "trajectory.npz"
        arrays = dict(t=np.asarray(res.trajectory_t), x=np.stack(res.trajectory_x).astype(np.float32),
                      x0=np.stack(res.trajectory_x0).astype(np.float32), reference=res.reference.astype(np.float32))

        def write_npz(tmp: Path) -> None:
            with open(tmp, "wb") as f:  # a file object: np.savez would append ".npz" to a name
                np.savez_compressed(f, **arrays)

        atomic_write(p, write_npz)
        paths.append(p)
    return paths


def save_remesh(res, out: Path, keypoints_path: Path) -> list[Path]:
    """Write a remesh result, all or nothing: the mesh to `out`, its keypoints to `keypoints_path` (PLY)."""
    from pdt.geometry.io import OutputSet, save_mesh, save_points_ply

    out, keypoints_path = Path(out), Path(keypoints_path)
    with OutputSet() as tx:
        tx.mkdir(out.parent)
        save_points_ply(keypoints_path, res.keypoints)
        save_mesh(out, res.mesh)
    return [out, keypoints_path]


def save_rig(res, out: Path, fmt: str | None, joints_path: Path) -> list[Path]:
    """Write a rig result, all or nothing: the rig to `out` (GLB, RigNet text + OBJ, or JSON; see
    `pdt.rigging.app.write_rig`), its joints to `joints_path` (PLY). Returns the rig's files, then the joints'."""
    from pdt.rigging.app import write_rig
    from pdt.geometry.io import OutputSet, save_points_ply

    out, joints_path = Path(out), Path(joints_path)
    with OutputSet() as tx:
        tx.mkdir(out.parent)
        save_points_ply(joints_path, res.joints)
        written = write_rig(res, out, fmt)
    return [*written, joints_path]


def save_lines(res, out: Path, points_path: Path) -> list[Path]:
    """Write a feature-lines result, all or nothing: the polylines to `out` (OBJ, PLY or JSON), the
    line points to `points_path` (PLY)."""
    from pdt.geometry.io import OutputSet, save_points_ply
    from pdt.lines.polyline_io import write_polylines

    out, points_path = Path(out), Path(points_path)
    with OutputSet() as tx:
        tx.mkdir(out.parent)
        save_points_ply(points_path, res.points)
        write_polylines(out, res.polylines)
    return [out, points_path]


def export(checkpoint: str | Path, out: str | Path, overrides: list[str] | None = None, *, half: bool = False,
           recipe: str = "", data: str = "", average: list[str | Path] | None = None) -> Path:
    """Write the EMA weights of a training checkpoint, with its config (changed by `overrides`), to `out`
    (see `pdt.checkpoint.export_weights`; `average`: more checkpoints of the same network whose weights
    are averaged with it); all or nothing."""
    from pdt.checkpoint import export_weights
    from pdt.geometry.io import OutputSet

    with OutputSet() as tx:
        tx.mkdir(Path(out).parent)
        return export_weights(checkpoint, out, overrides or [], half=half, recipe=recipe, data=data, average=average)


def view(files: list[str | Path], out: str | Path, *, layout: str = "side", title: str | None = None) -> Path:
    """One self-contained HTML page showing pdt outputs (see `pdt.viz.viewer.view`); all or nothing."""
    from pdt.geometry.io import OutputSet
    from pdt.viz.viewer import view as _view

    with OutputSet() as tx:
        tx.mkdir(Path(out).parent)
        return _view(files, out, layout=layout, title=title)


def render(files: list[str | Path], out: str | Path, *, view: str = "iso", size: str = "800x600",
           layout: str = "side", x0: bool = False, fit: str = "final", compare: bool = False) -> Path:
    """A PNG (or a trajectory GIF) of pdt outputs; with `compare`, one panel per file side by side
    (see `pdt.viz.render`); all or nothing."""
    from pdt.geometry.io import OutputSet
    from pdt.viz.render import compare as _compare, render as _render

    with OutputSet() as tx:
        tx.mkdir(Path(out).parent)
        if compare:
            return _compare([(Path(f).name, [f]) for f in files], out, view=view, size=size)
        return _render(files, out, view=view, size=size, layout=layout, x0=x0, fit=fit)
