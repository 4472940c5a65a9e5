"""Polyline files: `write_polylines` / `read_polylines`, the format from the suffix, written
atomically, every reader checking what it reads.

- .obj: `v x y z` lines and one `l i j k ...` element per polyline (1-based); a closed polyline
  repeats its first index at the end.
- .ply: binary little-endian, element vertex (double x, y, z) and element edge (int vertex1,
  vertex2); each polyline owns its vertices, written in order, and a closed one has the edge from
  its last vertex back to its first.
- .json: a list of {"points": [[x, y, z], ...], "closed": bool}.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.io import atomic_write, read_input_bytes, read_obj_records, read_ply_tables
from pdt.lines.polylines import Polyline

POLYLINE_SUFFIXES = (".obj", ".ply", ".json")

__all__ = ["POLYLINE_SUFFIXES", "read_polylines", "write_polylines"]


# ---------------------------------------------------------------------------------------------
# files


def _as_polylines(polylines, path: Path) -> list[Polyline]:
    out = []
    for i, item in enumerate(polylines):
        line = item if isinstance(item, Polyline) else Polyline(np.asarray(item), False)
        pts = np.asarray(line.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
            raise PdtError(f"{path}: polyline {i} must have shape (k, 3) with k >= 1, got {pts.shape}")
        if not np.isfinite(pts).all():
            raise PdtError(f"{path}: refusing to write polyline {i}: NaN or infinite points")
        out.append(Polyline(pts, line.closed))
    return out


def write_polylines(path: str | os.PathLike, polylines) -> Path:
    """Write polylines (Polyline objects, or (k, 3) arrays taken as open) as OBJ, PLY or JSON
    (from the suffix; formats in the module docstring), atomically. Returns the path."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in POLYLINE_SUFFIXES:
        raise PdtError(f"{path}: cannot write polylines as {suffix or 'a file without a suffix'}; use one of {', '.join(POLYLINE_SUFFIXES)}")
    lines = _as_polylines(polylines, path)
    if suffix == ".obj":
        write = _obj_writer(lines)
    elif suffix == ".ply":
        write = _ply_writer(lines)
    else:
        write = _json_writer(lines)
    return atomic_write(path, write)


def _obj_writer(lines: list[Polyline]):
    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="ascii") as fh:
            fh.write(f"# pdt polylines: {len(lines)} ({sum(line.closed for line in lines)} closed)\n")
            for line in lines:
                for x, y, z in line.points.tolist():
                    fh.write(f"v {x!r} {y!r} {z!r}\n")
            start = 1
            for line in lines:
                idx = list(range(start, start + len(line)))
                if line.closed:
                    idx.append(start)
                fh.write("l " + " ".join(map(str, idx)) + "\n")
                start += len(line)

    return write


def _ply_edges(lines: list[Polyline]) -> tuple[np.ndarray, np.ndarray]:
    vertices, edges, start = [], [], 0
    for line in lines:
        k = len(line)
        vertices.append(line.points)
        idx = np.arange(start, start + k)
        e = np.stack([idx[:-1], idx[1:]], axis=1)
        if line.closed:
            e = np.concatenate([e, [[idx[-1], idx[0]]]])
        edges.append(e)
        start += k
    v = np.concatenate(vertices) if vertices else np.zeros((0, 3))
    e = np.concatenate(edges).astype(np.int64) if edges else np.zeros((0, 2), dtype=np.int64)
    return v, e


def _ply_writer(lines: list[Polyline]):
    v, e = _ply_edges(lines)
    header = "\n".join([
        "ply", "format binary_little_endian 1.0", f"comment pdt polylines: {len(lines)}",
        f"element vertex {len(v)}", "property double x", "property double y", "property double z",
        f"element edge {len(e)}", "property int vertex1", "property int vertex2", "end_header",
    ]) + "\n"

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            fh.write(header.encode("ascii"))
            fh.write(np.ascontiguousarray(v, dtype="<f8").tobytes())
            fh.write(np.ascontiguousarray(e, dtype="<i4").tobytes())

    return write


def _json_writer(lines: list[Polyline]):
    data = [{"points": line.points.tolist(), "closed": line.closed} for line in lines]

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(data, fh)
            fh.write("\n")

    return write


def read_polylines(path: str | os.PathLike) -> list[Polyline]:
    """Read polylines back from OBJ (`v` and `l` elements), PLY (vertex and edge elements,
    disjoint polylines) or JSON, as written by `write_polylines`. Raises PdtError for a missing or
    malformed file."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in POLYLINE_SUFFIXES:
        raise PdtError(f"{path}: cannot read polylines from {suffix or 'a file without a suffix'}; use one of {', '.join(POLYLINE_SUFFIXES)}")
    if suffix == ".obj":
        lines = _read_obj(path)
    elif suffix == ".ply":
        lines = _read_ply(path)
    else:
        lines = _read_json(path, read_input_bytes(path))
    for i, line in enumerate(lines):
        if not np.isfinite(line.points).all():
            raise PdtError(f"{path}: polyline {i} has NaN or infinite coordinates")
    return lines


def _read_obj(path: Path) -> list[Polyline]:
    """The `l` records of an OBJ file (pdt's OBJ reader, `read_obj_records`; `f` records are not
    read); an element that ends on its first index is a closed polyline."""
    records = read_obj_records(path, "vl", strict_text=True)
    v = records.vertices
    lines = []
    for idx in records.lines:
        closed = len(idx) >= 2 and idx[0] == idx[-1]
        lines.append(Polyline(v[idx[:-1] if closed else idx], closed))
    return lines


def _read_ply(path: Path) -> list[Polyline]:
    tables = read_ply_tables(path)
    if "vertex" not in tables or not {"x", "y", "z"} <= set(tables["vertex"].dtype.names):
        raise PdtError(f"{path}: PLY has no vertex element with x, y, z")
    vt = tables["vertex"]
    v = np.stack([vt[c].astype(np.float64) for c in "xyz"], axis=1)
    if "edge" in tables:
        et = tables["edge"]
        if not {"vertex1", "vertex2"} <= set(et.dtype.names):
            raise PdtError(f"{path}: PLY edge element lacks vertex1, vertex2")
        e = np.stack([et["vertex1"].astype(np.int64), et["vertex2"].astype(np.int64)], axis=1)
    else:
        e = np.zeros((0, 2), dtype=np.int64)
    if len(e) and (e.min() < 0 or e.max() >= len(v)):
        raise PdtError(f"{path}: PLY edges index vertices out of range ({len(v)} vertices)")
    return _chains(path, v, e)


def _chains(path: Path, v: np.ndarray, e: np.ndarray) -> list[Polyline]:
    """Disjoint paths and cycles from an edge list; every vertex has at most two edge ends."""
    n = len(v)
    nbrs: list[list[int]] = [[] for _ in range(n)]
    succ = [-1] * n  # the written direction: vertex1 -> vertex2
    for a, b in e.tolist():
        nbrs[a].append(b)
        nbrs[b].append(a)
        if succ[a] < 0:
            succ[a] = b
    if any(len(nb) > 2 for nb in nbrs):
        raise PdtError(f"{path}: a vertex is used by more than two edges; expected disjoint polylines")
    seen = np.zeros(n, dtype=bool)
    starts = []
    for i in range(n):  # open chains (and lone points) first found from their lower-index end
        if len(nbrs[i]) < 2 and not seen[i]:
            chain = _follow(i, nbrs[i][0] if nbrs[i] else -1, nbrs)
            seen[chain] = True
            starts.append((chain[0], Polyline(v[chain], False)))
    for i in range(n):  # what is left are cycles
        if not seen[i]:
            first = succ[i] if succ[i] >= 0 else min(nbrs[i])
            chain = _follow(i, first, nbrs, closed=True)
            seen[chain] = True
            starts.append((chain[0], Polyline(v[chain], True)))
    starts.sort(key=lambda item: item[0])
    return [line for _, line in starts]


def _follow(start: int, first: int, nbrs: list[list[int]], closed: bool = False) -> list[int]:
    chain = [start]
    if first < 0 or first == start:  # a lone point, or a one-point closed loop (self edge)
        return chain
    prev, cur = start, first
    while cur != start:
        chain.append(cur)
        rest = list(nbrs[cur])
        rest.remove(prev)
        if not rest:
            break
        prev, cur = cur, rest[0]
    return chain


def _read_json(path: Path, data: bytes) -> list[Polyline]:
    try:
        items = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PdtError(f"{path}: cannot be parsed as JSON ({exc})") from None
    if not isinstance(items, list):
        raise PdtError(f"{path}: expected a JSON list of {{points, closed}} objects")
    lines = []
    for i, item in enumerate(items):
        if not isinstance(item, dict) or "points" not in item:
            raise PdtError(f"{path}: item {i} is not an object with 'points'")
        try:
            pts = np.asarray(item["points"], dtype=np.float64)
        except (TypeError, ValueError):
            raise PdtError(f"{path}: item {i}: points are not a list of numbers") from None
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
            raise PdtError(f"{path}: item {i}: points must have shape (k, 3) with k >= 1, got {pts.shape}")
        closed = item.get("closed", False)
        if not isinstance(closed, bool):
            raise PdtError(f"{path}: item {i}: 'closed' must be true or false")
        lines.append(Polyline(pts, closed))
    return lines
