"""PLY files: pdt's one PLY header parser (`parse_ply_header`, `read_ply_header`) and one body reader
(`read_ply_tables`), which every reader of PLY files in pdt goes through (`load_mesh`,
`load_points_ply`, `pdt.lines.polyline_io`, `pdt.viz.file_layers`; faces are read by trimesh), and
the point files pdt writes and reads back (`save_points_ply`, `load_points_ply`: a vertex element
with any scalar properties, ASCII or binary).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.files import atomic_write, read_input_bytes
from pdt.geometry.mesh import MAX_COORDINATE

__all__ = ["PLY_TYPES", "parse_ply_header", "read_ply_header", "read_ply_tables", "load_points_ply", "save_points_ply"]

PLY_TYPES = {
    "char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4", "uint": "u4",
    "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1", "int16": "i2", "uint16": "u2",
    "int32": "i4", "uint32": "u4", "float32": "f4", "float64": "f8",
}


def parse_ply_header(path: Path, data: bytes, allow_lists: bool = True):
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
            if len(words) != 3 or words[1] not in PLY_TYPES:
                raise PdtError(f"{path}: bad PLY property line {line!r}")
            elements[-1][2].append((words[2], words[1]))
        else:
            raise PdtError(f"{path}: bad PLY header line {line!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise PdtError(f"{path}: unknown PLY format {fmt!r}")
    return fmt, elements, data[body_start:]


def read_ply_header(path: str | os.PathLike, allow_lists: bool = True):
    """`parse_ply_header` of the file at `path` (`read_input_bytes`: PdtError for a missing, empty or
    unreadable file)."""
    path = Path(path)
    return parse_ply_header(path, read_input_bytes(path), allow_lists)


def read_ply_tables(path: str | os.PathLike, elements: int | None = None,
                    allow_lists: bool = False) -> dict[str, np.ndarray]:
    """pdt's one PLY body reader: the first `elements` elements of the file (None: all), each a
    structured array of its scalar properties (ASCII or binary, native byte order), by element name.
    The elements read must have no list properties (`allow_lists` lets later, unread ones have
    them). A body shorter than the header declares, or rows that do not parse, is a PdtError."""
    path = Path(path)
    fmt, declared, body = read_ply_header(path, allow_lists)
    tables: dict[str, np.ndarray] = {}
    rows = [r.split() for r in body.decode("ascii", errors="replace").split("\n") if r.strip()] \
        if fmt == "ascii" else None
    offset = 0
    for name, count, props in declared[:elements]:
        if not props:
            raise PdtError(f"{path}: PLY element {name!r} has no properties")
        dtype = np.dtype([(p, PLY_TYPES[t]) for p, t in props])
        try:
            if fmt == "ascii":
                chunk = rows[offset:offset + count]
                if len(chunk) != count or any(len(r) < len(props) for r in chunk):
                    raise ValueError(f"expected {count} lines of {len(props)} values for element {name!r}")
                table = np.array([tuple(r[: len(props)]) for r in chunk], dtype=dtype) if count else np.zeros(0, dtype)
                offset += count
            else:
                dtype = dtype.newbyteorder("<" if fmt == "binary_little_endian" else ">")
                size = count * dtype.itemsize
                if len(body) < offset + size:
                    raise ValueError(f"the file is truncated in element {name!r} ({len(body) - offset} bytes of {size})")
                table = np.frombuffer(body, dtype=dtype, count=count, offset=offset)
                offset += size
        except (ValueError, TypeError) as exc:
            raise PdtError(f"{path}: truncated or corrupt PLY; cannot read its {name} element ({exc})") from None
        tables[name] = table.astype(table.dtype.newbyteorder("="))
    return tables


def load_points_ply(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read the vertex element of a PLY file (ASCII or binary, any scalar properties).

    Returns points (N, 3) float64 and a dict of every other vertex property, name -> (N,)
    array in its stored dtype. Reads back exactly what `save_points_ply` writes.
    """
    path = Path(path)
    _, elements, _ = read_ply_header(path)
    if not elements or elements[0][0] != "vertex":
        raise PdtError(f"{path}: the first PLY element must be 'vertex'")
    names = [name for name, _ in elements[0][2]]
    if not {"x", "y", "z"} <= set(names):
        raise PdtError(f"{path}: vertex element lacks x, y, z properties")
    table = read_ply_tables(path, elements=1, allow_lists=True)["vertex"]
    points = np.stack([table[c].astype(np.float64) for c in "xyz"], axis=1)
    extra = {n: table[n] for n in names if n not in ("x", "y", "z")}
    if not np.isfinite(points).all():
        raise PdtError(f"{path}: points have NaN or infinite coordinates")
    if len(points) and np.abs(points).max() > MAX_COORDINATE:
        raise PdtError(f"{path}: points have coordinates beyond +-{MAX_COORDINATE:.0e}; rescale them")
    return points, extra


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
