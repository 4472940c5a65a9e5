"""Reading and writing meshes and point clouds: pdt's one public reader of mesh and point files.

Everything read is checked here, once, so the rest of pdt can trust its arrays: a `Mesh` has
finite float64 vertices (V, 3) and, unless it is a point cloud, int64 triangles (F, 3) indexing
them. Every bad file raises `PdtError` with the path and the problem in the message.

The parts live beside this module and are all importable from here: `pdt.geometry.obj` (the OBJ
reader, `read_obj_records` / `read_obj`), `pdt.geometry.ply` (the PLY header parser and point
files), `pdt.geometry.files` (input checks and `atomic_write`: every file pdt writes goes through
a temporary file in the same directory, renamed over the destination only once complete, so an
interrupted run never leaves a half-written output behind) and `pdt.geometry.mesh` (`Mesh`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import trimesh

from pdt.errors import PdtError
from pdt.geometry.files import (
    OutputSet, atomic_write, check_input_file, make_folder, read_input_bytes, remove_stale_temporaries, temporary_path,
)
from pdt.geometry.mesh import MAX_COORDINATE, Mesh
from pdt.geometry.obj import ObjRecords, read_obj, read_obj_records
from pdt.geometry.ply import (PLY_TYPES, load_points_ply, parse_ply_header, read_ply_header, read_ply_tables,
                              save_points_ply)

__all__ = [
    "MESH_SUFFIXES", "POINT_SUFFIXES", "SAVE_MESH_SUFFIXES", "MAX_COORDINATE", "Mesh", "load_mesh", "save_mesh",
    "ObjRecords", "read_obj", "read_obj_records", "PLY_TYPES", "parse_ply_header", "read_ply_header", "read_ply_tables",
    "load_points_ply", "save_points_ply", "check_input_file", "read_input_bytes", "temporary_path",
    "remove_stale_temporaries", "OutputSet", "make_folder", "atomic_write",
]

MESH_SUFFIXES = (".obj", ".ply", ".off", ".stl", ".glb", ".gltf")
POINT_SUFFIXES = (".npy", ".xyz")
SAVE_MESH_SUFFIXES = (".obj", ".ply", ".glb", ".off", ".stl")


# ---------------------------------------------------------------------------------------------
# loading


def load_mesh(path: str | os.PathLike, require_faces: bool = False) -> Mesh:
    """Read a mesh (OBJ, PLY, OFF, STL, GLB, GLTF) or a point cloud (faceless PLY, XYZ, NPY).

    Scenes (GLB/GLTF, multi-object OBJ) are flattened with their node transforms applied.
    Vertices are kept as stored (no merging). OBJ files are read by `read_obj`: one vertex per `v`
    record, so texture seams do not split vertices (trimesh's OBJ loader splits them, which cut
    a mesh open along its UV seams). Raises PdtError for a missing, empty or
    unparsable file, no vertices, non-finite coordinates, face indices out of range, and, with
    `require_faces`, a file without faces.
    """
    path = check_input_file(path)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        mesh = Mesh(_load_npy(path), None)
    elif suffix == ".xyz":
        mesh = Mesh(_load_xyz(path), None)
    elif suffix == ".obj":
        mesh = read_obj(path)
    elif suffix == ".ply":
        mesh = _load_ply(path)
    elif suffix == ".stl":
        _check_stl(path)
        mesh = _load_trimesh(path)
    elif suffix in MESH_SUFFIXES:
        mesh = _load_trimesh(path)
    else:
        known = ", ".join(MESH_SUFFIXES + POINT_SUFFIXES)
        raise PdtError(f"{path}: unsupported file type {suffix or '(none)'!r}; expected one of {known}")
    _check(path, mesh)
    if require_faces and mesh.is_point_cloud:
        raise PdtError(f"{path}: is a point cloud; this needs a mesh with faces")
    return mesh


def _load_npy(path: Path) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except Exception as exc:  # numpy raises ValueError/OSError/EOFError/UnpicklingError
        raise PdtError(f"{path}: cannot be read as a .npy array ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != 3 or not np.issubdtype(arr.dtype, np.number):
        raise PdtError(f"{path}: expected a numeric (N, 3) array, got {arr.dtype} {arr.shape}")
    return np.asarray(arr, dtype=np.float64)


def _load_xyz(path: Path) -> np.ndarray:
    try:
        arr = np.loadtxt(path, dtype=np.float64, ndmin=2, comments="#")
    except Exception as exc:
        raise PdtError(f"{path}: cannot be parsed as an .xyz point list ({exc})") from None
    if arr.size == 0:
        raise PdtError(f"{path}: has no vertices")
    if arr.shape[1] < 3:
        raise PdtError(f"{path}: expected at least 3 numbers per line, got {arr.shape[1]}")
    return np.ascontiguousarray(arr[:, :3])


def _load_ply(path: Path) -> Mesh:
    """A PLY mesh (trimesh) or, with no face element, a point cloud (`load_points_ply`), checked
    against its header: a file whose body holds fewer vertices or faces than the header declares
    is truncated, not a smaller shape."""
    _, elements, _ = read_ply_header(path)
    counts = {name: count for name, count, _ in elements}
    if "vertex" not in counts:
        raise PdtError(f"{path}: has no vertex element")
    if not counts.get("face"):
        return Mesh(load_points_ply(path)[0], None)
    mesh = _load_trimesh(path)
    got_f = 0 if mesh.faces is None else len(mesh.faces)
    if len(mesh.vertices) != counts["vertex"] or got_f < counts["face"]:
        raise PdtError(f"{path}: truncated or corrupt PLY (the header declares {counts['vertex']} vertices and "
                       f"{counts['face']} faces; read {len(mesh.vertices)} and {got_f})")
    return mesh


def _check_stl(path: Path) -> None:
    """A binary STL's size must match the triangle count in its header (80-byte header, uint32
    count, 50 bytes a triangle); an ASCII one starts with "solid" and holds "facet" records."""
    data = read_input_bytes(path)
    n = int.from_bytes(data[80:84], "little") if len(data) >= 84 else -1
    if len(data) >= 84 and len(data) == 84 + 50 * n:
        return
    head = data[:512].lstrip().lower()
    if head.startswith(b"solid") and (b"facet" in data[:4096].lower() or len(data) < 4096):
        return
    if n >= 0 and not head.startswith(b"solid"):
        raise PdtError(f"{path}: truncated or corrupt binary STL (its header declares {n} triangles, "
                       f"{84 + 50 * n} bytes; the file has {len(data)})")
    raise PdtError(f"{path}: not an STL file (neither a binary STL of the right size nor ASCII 'solid' records)")


def _load_trimesh(path: Path) -> Mesh:
    try:
        loaded = trimesh.load(str(path), process=False)
    except Exception as exc:  # trimesh raises many types for garbage input
        raise PdtError(f"{path}: cannot be parsed as {path.suffix.lower()[1:].upper()} ({type(exc).__name__}: {exc})") from None
    if isinstance(loaded, trimesh.Scene):
        loaded = _flatten_scene(path, loaded)
    if isinstance(loaded, trimesh.Trimesh):
        vertices = np.asarray(loaded.vertices, dtype=np.float64)
        faces = np.asarray(loaded.faces, dtype=np.int64).reshape(-1, 3)
        return Mesh(vertices, faces if len(faces) else None)
    if isinstance(loaded, trimesh.PointCloud):
        return Mesh(np.asarray(loaded.vertices, dtype=np.float64), None)
    raise PdtError(f"{path}: contains no triangles or points (got {type(loaded).__name__})")


def _flatten_scene(path: Path, scene: trimesh.Scene):
    """Concatenate a scene's meshes (or, lacking meshes, its point clouds) in world space."""
    meshes, clouds = [], []
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        geom = scene.geometry[name]
        if isinstance(geom, trimesh.Trimesh) and len(geom.faces):
            meshes.append(geom.copy().apply_transform(transform))
        elif isinstance(geom, (trimesh.Trimesh, trimesh.PointCloud)) and len(geom.vertices):
            clouds.append(trimesh.transform_points(np.asarray(geom.vertices, dtype=np.float64), transform))
    if meshes:
        return trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
    if clouds:
        return trimesh.PointCloud(np.concatenate(clouds))
    raise PdtError(f"{path}: has no vertices (the file holds no geometry)")


def _check(path: Path, mesh: Mesh) -> None:
    v = mesh.vertices
    if v.ndim != 2 or v.shape[1] != 3:
        raise PdtError(f"{path}: vertices have shape {v.shape}, expected (V, 3)")
    if len(v) == 0:
        raise PdtError(f"{path}: has no vertices")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise PdtError(f"{path}: {int(bad.sum())} vertices have NaN or infinite coordinates (first is vertex {int(np.argmax(bad))})")
    big = (np.abs(v) > MAX_COORDINATE).any(axis=1)
    if big.any():
        raise PdtError(f"{path}: {int(big.sum())} vertices have coordinates beyond +-{MAX_COORDINATE:.0e} (first is "
                       f"vertex {int(np.argmax(big))}); pdt cannot measure such a shape reliably: rescale it")
    if mesh.faces is not None:
        f = mesh.faces
        if f.min() < 0 or f.max() >= len(v):
            raise PdtError(f"{path}: face indices out of range (min {int(f.min())}, max {int(f.max())}, {len(v)} vertices)")



# ---------------------------------------------------------------------------------------------
# saving


def save_mesh(path: str | os.PathLike, mesh: Mesh) -> Path:
    """Write a mesh as OBJ, PLY, GLB, OFF or STL (format from the suffix), atomically.

    A point cloud (faces None) can only be written as PLY (via `save_points_ply`).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SAVE_MESH_SUFFIXES:
        raise PdtError(f"{path}: cannot write {suffix or 'files without a suffix'}; use one of {', '.join(SAVE_MESH_SUFFIXES)}")
    if mesh.is_point_cloud:
        if suffix != ".ply":
            raise PdtError(f"{path}: a point cloud can only be saved as .ply")
        return save_points_ply(path, mesh.vertices)
    tm = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, process=False)

    def write(tmp: Path) -> None:
        data = tm.export(file_type=suffix[1:])
        with open(tmp, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)

    return atomic_write(path, write)
