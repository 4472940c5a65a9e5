"""pdt's one OBJ reader: `read_obj_records` reads the `v`, `f` and `l` records of a file once, and
every reader of OBJ files in pdt goes through it (`read_obj` and `load_mesh` for meshes,
`pdt.lines.polyline_io` for polylines, `pdt.viz.file_layers` to tell the two apart).

A record is a line that starts with `v`, `f` or `l` followed by a space or a tab (an indented line
is not one, nor are `vt`, `vn` and the rest). One vertex per `v` record, in file order (texture
seams do not split vertices); its first three numbers are the coordinates, further ones (w,
colours) are ignored. Indices of `f` and `l` records are 1-based, a negative one counts back from
the vertices defined before the record, and texture and normal indices (`a/t/n`) are ignored.
Groups and objects are concatenated.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.files import read_input_bytes
from pdt.geometry.mesh import Mesh

__all__ = ["ObjRecords", "read_obj_records", "read_obj"]

_RECORDS = {"v ": "v", "v\t": "v", "f ": "f", "f\t": "f", "l ": "l", "l\t": "l"}


@dataclass
class ObjRecords:
    """What `read_obj_records` read. counts: the number of `v`, `f` and `l` records in the file,
    parsed or not. vertices: (V, 3) float64. faces: (F, 3) int64 zero-based triangles (polygons
    fan-triangulated). lines: one (k,) int64 array of zero-based indices per `l` record, as
    written. Each is None when its kind was not asked for."""

    counts: dict[str, int]
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    lines: list[np.ndarray] | None = None


def read_obj_records(path: str | os.PathLike, parse: str = "vf", strict_text: bool = False) -> ObjRecords:
    """The records of an OBJ file (see the module docstring). `parse` names the kinds to parse
    ("v", "f", "l"; the indices of "f" and "l" are checked against the vertices, so they go with
    "v"); the others are only counted and never fail. strict_text: a file that is not UTF-8 is an
    error (otherwise undecodable bytes, such as comments in another encoding, are replaced).

    Raises PdtError for a missing, empty or unreadable file, unparsable records and indices out of
    range. A file without vertices is not an error here (`read_obj` makes it one, and reports a file
    with faces but no vertices as such rather than as indices out of range)."""
    path = Path(path)
    data = read_input_bytes(path)
    try:
        text = data.decode("utf-8", errors="strict" if strict_text else "replace")
    except UnicodeDecodeError:
        raise PdtError(f"{path}: not a text OBJ file") from None
    rows: dict[str, list[str]] = {"v": [], "f": [], "l": []}
    base: dict[str, list[int]] = {"f": [], "l": []}  # vertices defined before each f / l record
    for line in text.splitlines():
        kind = _RECORDS.get(line[:2])
        if kind is None:
            continue
        if kind != "v":
            base[kind].append(len(rows["v"]))
        rows[kind].append(line)
    out = ObjRecords({kind: len(r) for kind, r in rows.items()})
    try:
        if "v" in parse:
            out.vertices = _obj_vertices(rows["v"])
        if "f" in parse:
            out.faces = _obj_faces(rows["f"], np.asarray(base["f"], dtype=np.int64))
        if "l" in parse:
            out.lines = _obj_lines(rows["l"], base["l"])
    except ValueError as exc:
        raise PdtError(f"{path}: cannot be parsed as OBJ ({exc})") from None
    count = 0 if out.vertices is None else len(out.vertices)
    faces = out.faces
    if faces is not None and len(faces) and count and (faces.min() < 0 or faces.max() >= count):
        raise PdtError(f"{path}: face indices out of range (min {int(faces.min()) + 1}, max {int(faces.max()) + 1}, "
                       f"{count} vertices)")
    if any(idx.min() < 0 or idx.max() >= count for idx in out.lines or ()):
        raise PdtError(f"{path}: an l element indexes a vertex out of range ({count} vertices)")
    return out


def read_obj(path: str | os.PathLike) -> Mesh:
    """The vertices and triangles of an OBJ file (`read_obj_records`); `l` records are ignored.
    A file with no `f` record gives a point cloud (faces None). Raises PdtError for unreadable
    records, no vertices and face indices out of range."""
    path = Path(path)
    records = read_obj_records(path, "vf")
    if not len(records.vertices):
        raise PdtError(f"{path}: has no vertices")
    return Mesh(records.vertices, records.faces if len(records.faces) else None)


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
    return _zero_based(idx, owner, "a face")


def _obj_lines(rows: list[str], base: list[int]) -> list[np.ndarray]:
    """`l a[/t] b ...` records -> one (k,) int64 array of zero-based indices each."""
    out = []
    for number, row in enumerate(rows):
        tokens = row.split()[1:]
        if not tokens:
            raise ValueError(f"l record {number + 1} needs at least one index")
        idx = np.array([int(tok.split("/", 1)[0]) for tok in tokens], dtype=np.int64)
        out.append(_zero_based(idx, base[number], "an l element"))
    return out


def _zero_based(idx: np.ndarray, owner, what: str) -> np.ndarray:
    """1-based OBJ indices -> zero-based; negative ones count back from `owner` vertices."""
    if (idx == 0).any():
        raise ValueError(f"{what} uses vertex index 0 (OBJ indices start at 1)")
    return np.where(idx > 0, idx - 1, owner + idx)
