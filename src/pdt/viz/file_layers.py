"""The layers of one pdt output file (or `pdt sample` directory), recognised by its content; see
`pdt.viz.loaders` for what each kind of file gives and how the files' layers become one Scene.

Mesh, point and polyline files are read by pdt's own readers (`pdt.geometry.io`: `load_mesh`,
`load_points_ply`, the OBJ and PLY readers `read_obj_records` / `read_ply_header`;
`pdt.lines.polyline_io.read_polylines`), rigs by `pdt.rigging`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.viz.scene import (
    BONE_COLOR, JOINT_COLOR, KEYPOINT_COLOR, LINE_COLOR, REFERENCE_COLOR, STRUCTURE_COLOR, Layer, MeshLayer,
    PointLayer, SegmentLayer, TrajectoryLayer, cluster_colors, position_colors,
)

__all__ = ["load_layers", "rig_layers", "polyline_layer"]


def load_layers(path, siblings: bool = True, exclude: set | None = None) -> list[Layer]:
    """The layers of one pdt output (a file or a `pdt sample` directory), detected by content.
    `exclude`: resolved paths not to load again as siblings (they were given themselves)."""
    path = Path(path)
    exclude = exclude or set()
    if not path.exists():
        raise PdtError(f"{path}: file not found")
    if path.is_dir():
        return _load_sample_dir(path, siblings)
    if path.stat().st_size == 0:
        raise PdtError(f"{path}: file is empty")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return [_load_trajectory(path)]
    if suffix == ".json":
        return _load_json(path)
    if suffix == ".txt":
        return _load_rignet(path, siblings, exclude)
    if suffix in (".glb", ".gltf"):
        return _load_gltf(path, siblings, exclude)
    if suffix == ".ply":
        return _load_ply(path, siblings, exclude)
    if suffix == ".obj":
        if _obj_is_polylines(path):
            return [_load_polylines(path)]
        return _load_mesh_file(path, siblings, exclude)
    if suffix in (".off", ".stl", ".npy", ".xyz"):
        return _load_mesh_file(path, siblings, exclude)
    raise PdtError(f"{path}: cannot show {suffix or 'a file without a suffix'}; expected a pdt sample "
                   "directory, a mesh (.obj .ply .off .stl .glb .gltf), points (.ply .npy .xyz), "
                   "a trajectory .npz, a rig (.glb .json .txt) or feature lines (.obj .ply .json)")


# --- pdt sample --------------------------------------------------------------------------------


def _load_sample_dir(path: Path, siblings: bool) -> list[Layer]:
    from pdt.geometry.io import load_points_ply

    pts_file, struct_file, traj_file = path / "points.ply", path / "structure.ply", path / "trajectory.npz"
    if not pts_file.is_file() and not struct_file.is_file():
        raise PdtError(f"{path}: a directory, but not a `pdt sample` output (no points.ply or structure.ply)")
    layers: list[Layer] = []
    labels = None
    if pts_file.is_file():
        pts, extra = load_points_ply(pts_file)
        labels = extra.get("cluster")
        if all(k in extra for k in ("ref_x", "ref_y", "ref_z")):
            ref = np.stack([extra["ref_x"], extra["ref_y"], extra["ref_z"]], axis=1).astype(np.float64)
            layers.append(PointLayer(name="reference points", points=ref, color=REFERENCE_COLOR, size=0.8,
                                     source=str(pts_file)))
        colors = cluster_colors(labels) if labels is not None else None
        layers.append(PointLayer(name="transformed points", points=pts, colors=colors, labels=labels,
                                 source=str(pts_file)))
    if traj_file.is_file():
        traj = _load_trajectory(traj_file)
        if traj.colors is None and labels is not None and len(labels) == traj.x.shape[1]:
            traj.colors = cluster_colors(labels)
        layers.append(traj)
        # with a trajectory, the final points are its last record: start with them hidden
        for layer in layers:
            if layer.name in ("reference points", "transformed points"):
                layer.visible = False
    if struct_file.is_file():  # last: drawn over the points
        layers.append(_structure_layer(struct_file))
    if siblings and (path / "structure.json").is_file():
        mesh = _implied_input_mesh(path / "structure.json")
        if mesh is not None:
            layers.insert(0, mesh)
    return layers


def _structure_layer(path: Path) -> PointLayer:
    from pdt.geometry.io import load_points_ply

    pts, extra = load_points_ply(path)
    sizes = None
    if "size" in extra and len(pts):
        s = np.asarray(extra["size"], dtype=np.float64)
        sizes = np.clip(np.sqrt(s / max(float(s.mean()), 1e-12)), 0.6, 2.5)
    return PointLayer(name="structure points", points=pts, sizes=sizes, color=STRUCTURE_COLOR, size=2.0,
                      style="spheres", source=str(path))


def _implied_input_mesh(path: Path) -> MeshLayer | None:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    name = doc.get("input") if isinstance(doc, dict) else None
    if not isinstance(name, str):
        return None
    for cand in (Path(name), path.parent / name, path.parent / Path(name).name, path.parent.parent / Path(name).name):
        if cand.is_file():
            try:
                layers = _load_mesh_file(cand, siblings=False, exclude=set())
            except PdtError:
                return None
            mesh = next((layer for layer in layers if isinstance(layer, MeshLayer)), None)
            if mesh is not None:
                mesh.name = "input mesh"
                mesh._implied = True  # dropped when the user gives a mesh
            return mesh
    return None


def _load_trajectory(path: Path) -> TrajectoryLayer:
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:
        raise PdtError(f"{path}: cannot be read as a .npz archive ({exc})") from None
    if "x" not in arrays:
        raise PdtError(f"{path}: not a pdt trajectory (no array 'x'; has {', '.join(arrays) or 'nothing'})")
    x = arrays["x"]
    t = arrays.get("t", np.arange(len(x))[::-1])
    ref = arrays.get("reference")
    colors = position_colors(ref) if ref is not None and ref.shape == x.shape[1:] else None
    try:
        return TrajectoryLayer(name="trajectory", t=t, x=x, x0=arrays.get("x0"), colors=colors, source=str(path))
    except PdtError as exc:
        raise PdtError(f"{path}: {exc}") from None


# --- meshes and points ---------------------------------------------------------------------------


def _ply_header(path: Path) -> tuple[dict[str, int], list[str]]:
    """Element counts and the vertex properties of a PLY file (pdt's PLY header parser)."""
    from pdt.geometry.io import read_ply_header

    _, elements, _ = read_ply_header(path)
    counts = {name: count for name, count, _ in elements}
    props = [name for element, _, found in elements if element == "vertex" for name, _ in found]
    return counts, props


def _load_ply(path: Path, siblings: bool, exclude: set) -> list[Layer]:
    from pdt.geometry.io import load_points_ply

    counts, props = _ply_header(path)
    if counts.get("face", 0) > 0:
        return _load_mesh_file(path, siblings, exclude)
    if counts.get("edge", 0) > 0:
        return [_load_polylines(path)]
    if {"ref_x", "ref_y", "ref_z"} <= set(props):  # a sample's points.ply on its own
        pts, extra = load_points_ply(path)
        labels = extra.get("cluster")
        return [PointLayer(name="transformed points", points=pts, labels=labels,
                           colors=cluster_colors(labels) if labels is not None else None, source=str(path))]
    if "size" in props:
        return [_structure_layer(path)]
    return _load_mesh_file(path, siblings, exclude)


def _point_name(path: Path) -> tuple[str, dict]:
    name = path.name.lower()
    if name.endswith(".keypoints.ply"):
        return "keypoints", dict(color=KEYPOINT_COLOR, size=1.8, style="spheres")
    if name.endswith(".joints.ply"):
        return "joints", dict(color=JOINT_COLOR, size=1.8, style="spheres", xray=True)
    return "points", {}


def _load_mesh_file(path: Path, siblings: bool, exclude: set) -> list[Layer]:
    from pdt.geometry.io import load_mesh, load_points_ply

    mesh = load_mesh(path)
    if mesh.is_point_cloud:
        name, kw = _point_name(path)
        if name == "points" and path.suffix.lower() == ".ply":
            _, extra = load_points_ply(path)
            if "cluster" in extra:
                kw["colors"] = cluster_colors(extra["cluster"])
        return [PointLayer(name=name, points=mesh.vertices, source=str(path), **kw)]
    layers: list[Layer] = [MeshLayer(name="mesh", vertices=mesh.vertices, faces=mesh.faces, source=str(path))]
    if siblings:
        kp = path.with_suffix(".keypoints.ply")
        if kp.is_file() and kp.resolve() not in exclude:
            layers += _load_mesh_file(kp, False, exclude)
    return layers


# --- rigs ----------------------------------------------------------------------------------------


def rig_layers(rig, source: str = "") -> list[Layer]:
    """"joints" (spheres) and "bones" (segments) of a pdt.rigging Rig."""
    joints = np.asarray(rig.joints, dtype=np.float64).reshape(-1, 3)
    bones = np.asarray(rig.bones, dtype=np.int64).reshape(-1, 2)
    return [
        SegmentLayer(name="bones", points=joints, segments=bones, color=BONE_COLOR, xray=True, joints=True,
                     source=source),
        PointLayer(name="joints", points=joints, color=JOINT_COLOR, size=1.8, style="spheres", xray=True,
                   source=source),
    ]


def _load_gltf(path: Path, siblings: bool, exclude: set) -> list[Layer]:
    if _gltf_has_skin(path):
        try:
            from pdt.rigging.gltf import read_gltf_skin
        except ImportError as exc:
            raise PdtError(f"{path}: a skinned glTF, but the rig reader is unavailable ({exc})") from None
        mesh, rig = read_gltf_skin(path, frame="scene")  # standing as load_mesh (and pdt rig) see the file
        layers: list[Layer] = []
        if mesh is not None and mesh.faces is not None and len(mesh.faces):
            layers.append(MeshLayer(name="mesh", vertices=mesh.vertices, faces=mesh.faces, source=str(path)))
        return layers + rig_layers(rig, str(path))
    return _load_mesh_file(path, siblings, exclude)


def _gltf_has_skin(path: Path) -> bool:
    import struct

    data = path.read_bytes()
    try:
        if data[:4] == b"glTF":
            length, kind = struct.unpack_from("<II", data, 12)
            if kind != 0x4E4F534A:  # "JSON"
                return False
            doc = json.loads(data[20:20 + length].decode("utf-8"))
        else:
            doc = json.loads(data.decode("utf-8"))
    except (ValueError, struct.error, UnicodeDecodeError):
        return False
    return isinstance(doc, dict) and bool(doc.get("skins"))


def _load_rignet(path: Path, siblings: bool, exclude: set) -> list[Layer]:
    head = path.read_text(errors="replace").split(None, 1)
    if not head or head[0] not in ("joints", "root", "hier", "skin"):
        raise PdtError(f"{path}: a .txt file that is not a RigNet rig (lines 'joints', 'root', 'hier', 'skin')")
    from pdt.rigging.io import read_rignet

    layers: list[Layer] = []
    mesh_file = path.with_suffix(".obj")
    if siblings and mesh_file.is_file() and mesh_file.resolve() not in exclude:
        layers += [layer for layer in _load_mesh_file(mesh_file, False, exclude) if isinstance(layer, MeshLayer)]
    return layers + rig_layers(read_rignet(path), str(path))


def _load_json(path: Path) -> list[Layer]:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise PdtError(f"{path}: cannot be parsed as JSON ({exc})") from None
    if isinstance(doc, dict) and "structure" in doc:  # a sample's structure.json
        pts = np.asarray(doc["structure"], dtype=np.float64).reshape(-1, 3)
        sizes = doc.get("cluster_sizes")
        if sizes is not None and len(sizes) == len(pts) and len(pts):
            s = np.asarray(sizes, dtype=np.float64)
            sizes = np.clip(np.sqrt(s / max(float(s.mean()), 1e-12)), 0.6, 2.5)
        else:
            sizes = None
        return [PointLayer(name="structure points", points=pts, sizes=sizes, color=STRUCTURE_COLOR, size=2.0,
                           style="spheres", source=str(path))]
    if isinstance(doc, dict) and "joints" in doc:
        try:
            from pdt.rigging.io import read_rig_json
        except ImportError as exc:
            raise PdtError(f"{path}: a rig JSON, but the rig JSON reader is unavailable ({exc})") from None
        return rig_layers(read_rig_json(path), str(path))
    return [_load_polylines(path)]


# --- feature lines -------------------------------------------------------------------------------


def _obj_is_polylines(path: Path) -> bool:
    """An OBJ file with `l` records and no `f` record (pdt's OBJ reader, counting only)."""
    from pdt.geometry.io import read_obj_records

    counts = read_obj_records(path, parse="").counts
    return counts["l"] > 0 and counts["f"] == 0


def polyline_layer(polylines, name: str = "feature lines", source: str = "") -> SegmentLayer:
    """A segment layer from polylines: objects with `.points` (k, 3) and `.closed`, or (k, 3)
    arrays (open); each polyline gets its own colour."""
    pts, segs, cols = [], [], []
    base = 0
    palette = cluster_colors(np.arange(len(polylines)))
    for i, pl in enumerate(polylines):
        p = np.asarray(getattr(pl, "points", pl), dtype=np.float64).reshape(-1, 3)
        closed = bool(getattr(pl, "closed", False))
        k = len(p)
        if k < 2:
            continue
        idx = np.arange(k)
        s = np.stack([idx[:-1], idx[1:]], axis=1)
        if closed and k > 2:
            s = np.vstack([s, [[k - 1, 0]]])
        pts.append(p)
        segs.append(s + base)
        cols.append(np.repeat(palette[i][None], len(s), axis=0))
        base += k
    if not pts:
        return SegmentLayer(name=name, points=np.zeros((0, 3)), segments=np.zeros((0, 2)), source=source)
    return SegmentLayer(name=name, points=np.concatenate(pts), segments=np.concatenate(segs),
                        colors=np.concatenate(cols), color=LINE_COLOR, source=source)


def _load_polylines(path: Path) -> SegmentLayer:
    from pdt.lines.polyline_io import read_polylines

    return polyline_layer(read_polylines(path), source=str(path))
