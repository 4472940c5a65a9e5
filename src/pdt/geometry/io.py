"""Reading and writing meshes and point clouds.

Everything read is checked here, once, so the rest of pdt can trust its arrays: a `Mesh` has
finite float64 vertices (V, 3) and, unless it is a point cloud, int64 triangles (F, 3) indexing
them. Every bad file raises `PdtError` with the path and the problem in the message.

Every file pdt writes goes through `atomic_write`: a temporary file in the same directory,
renamed over the destination only once complete, so an interrupted run never leaves a
half-written output behind.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from pdt.errors import PdtError

MESH_SUFFIXES = (".obj", ".ply", ".off", ".stl", ".glb", ".gltf")
POINT_SUFFIXES = (".npy", ".xyz")
SAVE_MESH_SUFFIXES = (".obj", ".ply", ".glb", ".off", ".stl")
MAX_COORDINATE = 1e12  # |x| beyond this: squared distances overflow float32 work and extents lose precision


@dataclass
class Mesh:
    """A triangle mesh or, when `faces` is None, a point cloud.

    vertices: (V, 3) float64, finite.
    faces: (F, 3) int64 indices into `vertices`, or None for a point cloud.
    """

    vertices: np.ndarray
    faces: np.ndarray | None = None

    @property
    def is_point_cloud(self) -> bool:
        return self.faces is None


# ---------------------------------------------------------------------------------------------
# loading


def check_input_file(path: str | os.PathLike) -> Path:
    """The path of an existing, non-empty regular file; PdtError naming the path otherwise."""
    path = Path(path)
    if not path.exists():
        raise PdtError(f"{path}: file not found")
    if not path.is_file():
        raise PdtError(f"{path}: not a regular file")
    if path.stat().st_size == 0:
        raise PdtError(f"{path}: file is empty")
    return path


def read_input_bytes(path: str | os.PathLike) -> bytes:
    """The bytes of an existing, non-empty regular file (`check_input_file`)."""
    path = check_input_file(path)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise PdtError(f"{path}: cannot be read ({exc.strerror or exc})") from None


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


def read_obj(path: str | os.PathLike) -> Mesh:
    """The vertices (one per `v` record, in file order) and triangles (`f` records, polygons
    fan-triangulated; texture and normal indices ignored; negative indices relative to the
    vertices defined so far) of an OBJ file. Groups and objects are concatenated. A file with no
    `f` record gives a point cloud (faces None). Raises PdtError for unreadable records, no
    vertices and face indices out of range."""
    path = Path(path)
    text = read_input_bytes(path).decode("utf-8", errors="replace")  # comments may be in any encoding
    v_rows, f_rows, f_base = [], [], []
    for line in text.splitlines():
        head = line[:2]
        if head == "v " or head == "v\t":
            v_rows.append(line)
        elif head == "f " or head == "f\t":
            f_rows.append(line)
            f_base.append(len(v_rows))
    try:
        vertices = _obj_vertices(v_rows)
        faces = _obj_faces(f_rows, np.asarray(f_base, dtype=np.int64))
    except ValueError as exc:
        raise PdtError(f"{path}: cannot be parsed as OBJ ({exc})") from None
    if not len(vertices):
        raise PdtError(f"{path}: has no vertices")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise PdtError(f"{path}: face indices out of range (min {int(faces.min()) + 1}, max {int(faces.max()) + 1}, "
                       f"{len(vertices)} vertices)")
    return Mesh(vertices, faces if len(faces) else None)


def _obj_vertices(rows: list[str]) -> np.ndarray:
    """`v x y z [w or colours...]` records -> (V, 3) float64."""
    if not rows:
        return np.zeros((0, 3))
    tokens = [row.split() for row in rows]
    for number, t in enumerate(tokens, start=1):
        if len(t) < 4:
            raise ValueError(f"vertex record {number} has fewer than 3 coordinates")
    width = len(tokens[0])
    if all(len(t) == width for t in tokens):
        return np.array(tokens, dtype=object)[:, 1:4].astype(np.float64)
    return np.array([t[1:4] for t in tokens], dtype=np.float64)


def _obj_faces(rows: list[str], base: np.ndarray) -> np.ndarray:
    """`f a[/t[/n]] b c ...` records -> (F, 3) int64 zero-based fan triangles. base[i] is the number
    of vertices defined before record i (negative indices count back from there)."""
    if not rows:
        return np.zeros((0, 3), dtype=np.int64)
    tokens = [row.split()[1:] for row in rows]
    if all(len(t) == 3 for t in tokens):  # all triangles: vectorised
        corners = np.char.partition(np.array(tokens, dtype=str), "/")[..., 0]
        idx = corners.astype(np.int64)
        owner = base[:, None]
    else:
        tris, owners = [], []
        for number, t in enumerate(tokens):
            if len(t) < 3:
                raise ValueError(f"face record {number + 1} has fewer than 3 vertices")
            c = [int(tok.split("/", 1)[0]) for tok in t]
            tris.extend([c[0], c[k], c[k + 1]] for k in range(1, len(c) - 1))
            owners.extend([base[number]] * (len(c) - 2))
        idx = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
        owner = np.asarray(owners, dtype=np.int64)[:, None]
    if (idx == 0).any():
        raise ValueError("a face uses vertex index 0 (OBJ indices start at 1)")
    return np.where(idx > 0, idx - 1, owner + idx)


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
    data = read_input_bytes(path)
    _, elements, _ = _parse_ply_header(path, data)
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


def load_points_ply(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read the vertex element of a PLY file (ASCII or binary, any scalar properties).

    Returns points (N, 3) float64 and a dict of every other vertex property, name -> (N,)
    array in its stored dtype. Reads back exactly what `save_points_ply` writes.
    """
    path = Path(path)
    data = read_input_bytes(path)
    fmt, elements, body = _parse_ply_header(path, data)
    if not elements or elements[0][0] != "vertex":
        raise PdtError(f"{path}: the first PLY element must be 'vertex'")
    _, count, props = elements[0]
    names = [name for name, _ in props]
    if not {"x", "y", "z"} <= set(names):
        raise PdtError(f"{path}: vertex element lacks x, y, z properties")
    dtype = np.dtype([(name, _PLY_TYPES[t]) for name, t in props])
    try:
        if fmt == "ascii":
            lines = body.decode("ascii").split("\n")
            rows = [line.split() for line in lines if line.strip()][:count]
            table = np.array([tuple(r[: len(props)]) for r in rows], dtype=dtype) if count else np.zeros(0, dtype)
            if len(table) != count:
                raise ValueError(f"expected {count} vertex lines, found {len(table)}")
        else:
            dtype = dtype.newbyteorder("<" if fmt == "binary_little_endian" else ">")
            if len(body) < count * dtype.itemsize:
                raise ValueError(f"file is truncated ({len(body)} bytes of {count * dtype.itemsize})")
            table = np.frombuffer(body, dtype=dtype, count=count)
    except (ValueError, TypeError, UnicodeDecodeError) as exc:
        raise PdtError(f"{path}: truncated or corrupt PLY; cannot read its vertices ({exc})") from None
    points = np.stack([table[c].astype(np.float64) for c in "xyz"], axis=1)
    extra = {n: table[n].astype(table[n].dtype.newbyteorder("=")) for n in names if n not in ("x", "y", "z")}
    if not np.isfinite(points).all():
        raise PdtError(f"{path}: points have NaN or infinite coordinates")
    if len(points) and np.abs(points).max() > MAX_COORDINATE:
        raise PdtError(f"{path}: points have coordinates beyond +-{MAX_COORDINATE:.0e}; rescale them")
    return points, extra


_PLY_TYPES = {
    "char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4", "uint": "u4",
    "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1", "int16": "i2", "uint16": "u2",
    "int32": "i4", "uint32": "u4", "float32": "f4", "float64": "f8",
}


def _parse_ply_header(path: Path, data: bytes, allow_lists: bool = True):
    """Split a PLY file into (format, [(element, count, [(prop, type)])], body bytes).

    List properties of non-vertex elements are skipped (faces are read by trimesh), unless
    allow_lists is False: then any list property is an error (readers that lay out every element
    as a fixed-size table)."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise PdtError(f"{path}: not a PLY file (no 'ply' magic or no end_header)")
    body_start = data.find(b"\n", end) + 1
    header = data[:end].decode("ascii", errors="replace").splitlines()
    fmt, elements = None, []
    for line in header[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            if words[1] == "list":
                if elements[-1][0] == "vertex" or not allow_lists:
                    raise PdtError(f"{path}: list properties on {elements[-1][0]} are not supported")
                continue
            if len(words) != 3 or words[1] not in _PLY_TYPES:
                raise PdtError(f"{path}: bad PLY property line {line!r}")
            elements[-1][2].append((words[2], words[1]))
        else:
            raise PdtError(f"{path}: bad PLY header line {line!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise PdtError(f"{path}: unknown PLY format {fmt!r}")
    return fmt, elements, data[body_start:]


# ---------------------------------------------------------------------------------------------
# saving


_TMP_MARK = ".pdt-tmp-"  # temporary files: .<name>.pdt-tmp-<pid>-<random><suffix>


def temporary_path(path: str | os.PathLike) -> Path:
    """A new, empty temporary file beside `path`, named `.<name>.pdt-tmp-<pid>-<random><suffix>`: hidden,
    with the destination's suffix (for writers that infer the format) and the writing process's id, so
    that `remove_stale_temporaries` can tell a dead writer's leftovers from a live one's. Stale leftovers
    of the same destination are removed first. PdtError when the folder is missing or not writable."""
    path = Path(path)
    if not path.parent.is_dir():
        raise PdtError(f"{path}: directory {path.parent} does not exist")
    remove_stale_temporaries(path.parent, path.name)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}{_TMP_MARK}{os.getpid()}-",
                                   suffix=path.suffix)
    except OSError as exc:
        raise PdtError(f"{path}: cannot write in {path.parent} ({exc.strerror or exc})") from None
    os.close(fd)
    return Path(tmp)


def remove_stale_temporaries(folder: str | os.PathLike, name: str | None = None) -> list[Path]:
    """Remove the temporary files (see `temporary_path`) in `folder` whose writing process is gone:
    what a killed run left behind. With `name`, only those of that destination. Returns them."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        head, mark, rest = e.name.partition(_TMP_MARK)
        if not mark or not head.startswith(".") or (name is not None and head != f".{name}"):
            continue
        pid = rest.split("-", 1)[0]
        if not pid.isdigit() or _alive(int(pid)):
            continue
        try:
            os.unlink(e.path)
            removed.append(Path(e.path))
        except OSError:
            pass
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


class OutputSet:
    """All of one command's outputs, or none: inside `with OutputSet():`, every `atomic_write` leaves
    its complete temporary file in place and registers it; leaving the block normally renames them all
    onto their destinations, leaving it by an exception removes them (and the folders made with
    `mkdir`), so a failure after the first output was computed leaves nothing behind.

    With `defer=False` (a command that reads its own outputs back, such as `pdt demo`) each output is
    renamed into place at once, and a failure removes the outputs that did not exist before.
    """

    _active: "OutputSet | None" = None

    def __init__(self, defer: bool = True) -> None:
        self.defer = defer
        self.staged: list[tuple[Path, Path]] = []
        self.created: list[Path] = []
        self.made: list[Path] = []

    def mkdir(self, folder: str | os.PathLike) -> Path:
        """Make `folder` (and missing parents), removed again if the command fails."""
        folder = Path(folder)
        missing = [d for d in [folder, *folder.parents] if not d.exists()]
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise PdtError(f"{folder}: cannot make the folder ({exc.strerror or exc})") from None
        self.made += missing
        return folder

    def __enter__(self) -> "OutputSet":
        if OutputSet._active is not None:
            raise RuntimeError("OutputSet blocks do not nest")
        OutputSet._active = self
        return self

    def __exit__(self, kind, exc, tb) -> bool:
        OutputSet._active = None
        if kind is None:
            try:
                for tmp, path in self.staged:
                    os.replace(tmp, path)
                return False
            except OSError as e:
                self._rollback()
                raise PdtError(f"cannot write the outputs ({e.strerror or e}: {e.filename})") from None
        self._rollback()
        return False

    def _rollback(self) -> None:
        for tmp in [t for t, _ in self.staged] + self.created:
            Path(tmp).unlink(missing_ok=True)
        for d in self.made:  # deepest first
            try:
                d.rmdir()
            except OSError:
                pass


def make_folder(folder: str | os.PathLike) -> Path:
    """mkdir -p, through the active `OutputSet` (removed again if its command fails) if there is one."""
    if OutputSet._active is not None:
        return OutputSet._active.mkdir(folder)
    Path(folder).mkdir(parents=True, exist_ok=True)
    return Path(folder)


def atomic_write(path: str | os.PathLike, write_fn: Callable[[Path], None]) -> Path:
    """Call `write_fn(tmp_path)` on a temporary file beside `path` (`temporary_path`), then rename it
    onto `path`; inside an `OutputSet` block the rename waits for the block's end.

    If `write_fn` raises, the temporary file is removed, `path` is left untouched, and the
    exception propagates (an OSError as PdtError). Returns `path` as a Path.
    """
    path = Path(path)
    if path.is_dir():
        raise PdtError(f"{path}: is a folder; give a file name")
    tmp = temporary_path(path)
    try:
        write_fn(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        active = OutputSet._active
        if active is not None and active.defer:
            active.staged.append((tmp, path))
        else:
            if active is not None and not path.exists():
                active.created.append(path)
            os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise PdtError(f"{path}: cannot be written ({exc.strerror or exc})") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def save_points_ply(
    path: str | os.PathLike,
    points: np.ndarray,
    extra: dict[str, np.ndarray] | None = None,
    binary: bool = True,
) -> Path:
    """Write a vertex-only PLY: x, y, z as float32, plus one property per `extra` entry.

    points: (N, 3) finite. extra: name -> (N,) array; floats are stored as float32,
    integers and booleans as int32. binary=True writes binary little endian, else ASCII.
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise PdtError(f"{path}: points must have shape (N, 3), got {points.shape}")
    if not np.isfinite(points).all():
        raise PdtError(f"{path}: refusing to write NaN or infinite points")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    columns = {"x": points[:, 0], "y": points[:, 1], "z": points[:, 2]}
    for name, values in (extra or {}).items():
        values = np.asarray(values)
        if not name.isidentifier() or name in columns:
            raise PdtError(f"{path}: bad or duplicate PLY property name {name!r}")
        if values.shape != (len(points),):
            raise PdtError(f"{path}: property {name!r} has shape {values.shape}, expected ({len(points)},)")
        if np.issubdtype(values.dtype, np.floating):
            fields.append((name, "<f4"))
        elif np.issubdtype(values.dtype, np.integer) or values.dtype == bool:
            fields.append((name, "<i4"))
        else:
            raise PdtError(f"{path}: property {name!r} has unsupported dtype {values.dtype}")
        columns[name] = values
    table = np.empty(len(points), dtype=fields)
    for name in columns:
        table[name] = columns[name]
    type_names = {"<f4": "float", "<i4": "int"}
    header = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0", f"element vertex {len(points)}"]
    header += [f"property {type_names[t]} {n}" for n, t in fields]
    header = ("\n".join(header + ["end_header"]) + "\n").encode("ascii")

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            fh.write(header)
            if binary:
                fh.write(table.tobytes())
            else:
                fmt = " ".join("%.9g" if t == "<f4" else "%d" for _, t in fields)
                np.savetxt(fh, table, fmt=fmt)

    return atomic_write(path, write)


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
