"""Rigging file formats: RigNet rig text, rig JSON, and the ModelsResource-RigNetv1 dataset
layout (glTF 2.0 skins are in `pdt.rigging.gltf`).

Every reader checks what it reads and raises `PdtError` (one line, naming the file and the
problem) for a file it cannot use; every writer goes through `atomic_write`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.io import Mesh, atomic_write, load_mesh
from pdt.rigging.checks import checked_weights, cycle_member, normalise_rows
from pdt.rigging.rig import Rig

__all__ = [
    "read_rignet",
    "write_rignet",
    "write_rig_json",
    "read_rig_json",
    "rignet_dataset",
    "load_rigged_shape",
]


# =============================================================================================
# RigNet rig text


def read_rignet(path: str | os.PathLike, num_vertices: int | None = None) -> Rig:
    """Read a RigNet rig file (`joints`, `root`, `skin`, `hier` lines).

    Joints keep their file order. Parents come from the `hier` lines; a joint that no `hier`
    line names as child gets parent -1 (the `root` joint, plus any further roots a multi-root
    artist rig has; the `root` line's name is kept in `rig.meta["root"]`). When skin lines are
    present, `rig.weights` is a dense (V, J) float64 matrix with V = `num_vertices`, or
    1 + the largest vertex index; rows are renormalised to sum 1 (a vertex without a skin line
    keeps a zero row) and `rig.deforming` marks the joints with some non-zero weight. Without
    skin lines `weights` is None and every joint counts as deforming.

    Raises PdtError for a missing or empty file, an unknown line tag, malformed numbers, NaN
    or infinite values, a duplicate joint, a missing or repeated root line, a `hier` or `skin`
    line naming an unknown joint, a joint with two parents, a cycle, a negative weight, and a
    vertex index out of range.
    """
    path = Path(path)
    text = _read_text(path)
    names: list[str] = []
    index: dict[str, int] = {}
    pos: list[tuple[float, float, float]] = []
    root_name = None
    hier: list[tuple[str, str, int]] = []
    skin: list[tuple[int, list[tuple[str, float]], int]] = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        words = raw.split()
        if not words or words[0].startswith("#"):
            continue
        tag = words[0]
        where = f"{path}: line {lineno}"
        if tag == "joints":
            if len(words) != 5:
                raise PdtError(f"{where}: expected 'joints <name> <x> <y> <z>', got {raw.strip()!r}")
            name = words[1]
            if name in index:
                raise PdtError(f"{where}: joint {name!r} is defined twice")
            xyz = tuple(_float(where, w) for w in words[2:5])
            index[name] = len(names)
            names.append(name)
            pos.append(xyz)
        elif tag == "root":
            if len(words) != 2:
                raise PdtError(f"{where}: expected 'root <name>', got {raw.strip()!r}")
            if root_name is not None:
                raise PdtError(f"{where}: a second root line ({words[1]!r}; the root is {root_name!r})")
            root_name = words[1]
        elif tag == "hier":
            if len(words) != 3:
                raise PdtError(f"{where}: expected 'hier <parent> <child>', got {raw.strip()!r}")
            hier.append((words[1], words[2], lineno))
        elif tag == "skin":
            if len(words) < 2 or len(words) % 2:
                raise PdtError(f"{where}: expected 'skin <vertex> <joint> <weight> ...', got {raw.strip()!r}")
            try:
                vid = int(words[1])
            except ValueError:
                raise PdtError(f"{where}: vertex index {words[1]!r} is not an integer") from None
            if vid < 0:
                raise PdtError(f"{where}: negative vertex index {vid}")
            pairs = [(words[k], _float(where, words[k + 1])) for k in range(2, len(words), 2)]
            skin.append((vid, pairs, lineno))
        else:
            raise PdtError(f"{where}: unknown line tag {tag!r} (expected joints, root, skin or hier)")
    if not names:
        raise PdtError(f"{path}: no 'joints' lines (not a RigNet rig file?)")
    if root_name is None:
        raise PdtError(f"{path}: no 'root' line")
    if root_name not in index:
        raise PdtError(f"{path}: the root {root_name!r} is not a joint")
    j = len(names)
    parents = np.full(j, -1, dtype=np.int64)
    for parent, child, lineno in hier:
        for n in (parent, child):
            if n not in index:
                raise PdtError(f"{path}: line {lineno}: hier names unknown joint {n!r}")
        c = index[child]
        if parents[c] >= 0:
            raise PdtError(f"{path}: line {lineno}: joint {child!r} has a second parent {parent!r}")
        if child == root_name:
            raise PdtError(f"{path}: line {lineno}: the root {root_name!r} cannot have a parent")
        parents[c] = index[parent]
    cyc = cycle_member(parents)
    if cyc is not None:
        raise PdtError(f"{path}: the hier lines form a cycle through joint {names[cyc]!r}")
    weights = None
    deforming = None
    if skin:
        vmax = max(v for v, _, _ in skin)
        nv = vmax + 1 if num_vertices is None else int(num_vertices)
        if vmax >= nv:
            raise PdtError(f"{path}: skin line for vertex {vmax}, but the mesh has {nv} vertices")
        weights = np.zeros((nv, j))
        seen = np.zeros(nv, dtype=bool)
        for vid, pairs, lineno in skin:
            if seen[vid]:
                raise PdtError(f"{path}: line {lineno}: vertex {vid} has a second skin line")
            seen[vid] = True
            for name, w in pairs:
                if name not in index:
                    raise PdtError(f"{path}: line {lineno}: skin names unknown joint {name!r}")
                if w < 0:
                    raise PdtError(f"{path}: line {lineno}: negative skin weight {w}")
                weights[vid, index[name]] += w
        weights = normalise_rows(weights)
        deforming = (weights > 0).any(axis=0)
    return Rig(names, np.array(pos), parents, deforming, weights, meta={"root": root_name, "source": str(path)})


def write_rignet(path: str | os.PathLike, rig: Rig) -> Path:
    """Write `rig` as a RigNet rig file, atomically.

    Coordinates and weights are written with repr() precision (exact float64 round trip).
    The root line names `rig.meta["root"]` when that is a parentless joint, else the first
    parentless joint; further roots simply have no hier line (as in the oracle files).
    Skin lines are written when `rig.weights` is set: one per vertex, rows normalised, zero
    weights skipped (an all-zero row gives a bare `skin <i>` line so the vertex count survives).
    Joint names must be non-empty and free of whitespace.
    """
    path = Path(path)
    _check_names_for_text(path, rig)
    roots = np.flatnonzero(rig.parents < 0)
    if len(roots) == 0:
        raise PdtError(f"{path}: the rig has no root joint (every joint has a parent)")
    cyc = cycle_member(rig.parents)
    if cyc is not None:
        raise PdtError(f"{path}: the rig's hierarchy has a cycle through joint {rig.names[cyc]!r}")
    root = rig.meta.get("root")
    if root not in rig.names or rig.parents[rig.names.index(root)] >= 0:
        root = rig.names[int(roots[0])]
    lines = [f"joints {n} {_fmt(x)} {_fmt(y)} {_fmt(z)}" for n, (x, y, z) in zip(rig.names, rig.joints)]
    lines.append(f"root {root}")
    if rig.weights is not None:
        w = normalise_rows(checked_weights(path, rig))
        for i, row in enumerate(w):
            nz = np.flatnonzero(row > 0)
            lines.append(" ".join([f"skin {i}"] + [f"{rig.names[k]} {_fmt(row[k])}" for k in nz]))
    for c in range(len(rig.names)):
        p = rig.parents[c]
        if p >= 0:
            lines.append(f"hier {rig.names[p]} {rig.names[c]}")
    text = "\n".join(lines) + "\n"
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _fmt(x: float) -> str:
    return repr(float(x))


def _float(where: str, word: str) -> float:
    try:
        x = float(word)
    except ValueError:
        raise PdtError(f"{where}: {word!r} is not a number") from None
    if not np.isfinite(x):
        raise PdtError(f"{where}: {word!r} is not a finite number")
    return x


def _read_text(path: Path) -> str:
    if not path.exists():
        raise PdtError(f"{path}: file not found")
    if not path.is_file():
        raise PdtError(f"{path}: not a regular file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise PdtError(f"{path}: not a UTF-8 text file") from None
    if not text.strip():
        raise PdtError(f"{path}: file is empty")
    return text


def _check_names_for_text(path: Path, rig: Rig) -> None:
    for n in rig.names:
        if not n or any(ch.isspace() for ch in n):
            raise PdtError(f"{path}: joint name {n!r} is empty or contains whitespace; RigNet files cannot hold it")


# =============================================================================================
# rig JSON


def write_rig_json(path: str | os.PathLike, rig: Rig) -> Path:
    """Write the rig as JSON, atomically.

    {"format": "pdt-rig", "version": 1, "joints": [{"name", "position": [x, y, z],
    "parent": name or null, "deforming": bool}, ...], "bones": [[parent, child], ...]}
    (names). Skin weights are not stored (use write_rignet or write_glb for them).
    """
    path = Path(path)
    if cycle_member(rig.parents) is not None:
        raise PdtError(f"{path}: the rig's hierarchy has a cycle")
    joints = [
        {"name": n, "position": [float(x) for x in p],
         "parent": rig.names[int(q)] if q >= 0 else None, "deforming": bool(d)}
        for n, p, q, d in zip(rig.names, rig.joints, rig.parents, rig.deforming)
    ]
    bones = [[rig.names[int(p)], rig.names[int(c)]] for p, c in rig.bones]
    text = json.dumps({"format": "pdt-rig", "version": 1, "joints": joints, "bones": bones}, indent=1) + "\n"
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def read_rig_json(path: str | os.PathLike) -> Rig:
    """Read a rig JSON written by `write_rig_json` (also the `_joints.json` oracle files,
    whose joints carry "pos" instead of "position").

    Parents are joint names (or null); "bones", when present, must agree with them.
    Raises PdtError for a missing or unparsable file, missing fields, unknown or duplicate
    names, non-finite positions and cycles.
    """
    path = Path(path)
    text = _read_text(path)
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise PdtError(f"{path}: not valid JSON ({exc})") from None
    items = doc.get("joints") if isinstance(doc, dict) else None
    if not isinstance(items, list) or not items:
        raise PdtError(f"{path}: no 'joints' list")
    names, pos, par, deform = [], [], [], []
    for k, j in enumerate(items):
        if not isinstance(j, dict) or "name" not in j or ("position" not in j and "pos" not in j):
            raise PdtError(f"{path}: joint {k} lacks a name or a position")
        p = j.get("position", j.get("pos"))
        try:
            p = [float(x) for x in p]
        except (TypeError, ValueError):
            raise PdtError(f"{path}: joint {j['name']!r} position {p!r} is not 3 numbers") from None
        if len(p) != 3 or not np.isfinite(p).all():
            raise PdtError(f"{path}: joint {j['name']!r} position {p!r} is not 3 finite numbers")
        names.append(str(j["name"]))
        pos.append(p)
        par.append(j.get("parent"))
        deform.append(bool(j.get("deforming", True)))
    index = {n: i for i, n in enumerate(names)}
    if len(index) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise PdtError(f"{path}: joint name {dup!r} appears twice")
    parents = np.full(len(names), -1, dtype=np.int64)
    for i, p in enumerate(par):
        if p is None:
            continue
        if p not in index:
            raise PdtError(f"{path}: joint {names[i]!r} has unknown parent {p!r}")
        parents[i] = index[p]
    if cycle_member(parents) is not None:
        raise PdtError(f"{path}: the joint parents form a cycle")
    if isinstance(doc.get("bones"), list):
        given = {tuple(b) for b in doc["bones"] if isinstance(b, list)}
        implied = {(names[p], names[c]) for c, p in enumerate(parents) if p >= 0}
        if given != implied:
            raise PdtError(f"{path}: 'bones' disagree with the joints' parents")
    return Rig(names, np.array(pos), parents, np.array(deform), None, meta={"source": str(path)})


# =============================================================================================
# ModelsResource-RigNetv1 layout


_SPLITS = {"train": "train_final.txt", "val": "val_final.txt", "test": "test_final.txt"}


def rignet_dataset(root: str | os.PathLike, split: str = "train", remesh: bool = True) -> list[tuple[Path, Path]]:
    """(mesh .obj, rig .txt) pairs of one split of ModelsResource-RigNetv1 under `root`.

    Layout: `obj/<id>.obj` + `rig_info/<id>.txt`, or with `remesh` `obj_remesh/<id>.obj` +
    `rig_info_remesh/<id>.txt`; split lists `train_final.txt`, `val_final.txt`,
    `test_final.txt` (one id a line) in `root`. Raises PdtError for an unknown split, a missing
    folder or split file, an empty split, and ids without their files (how many, and the first).
    """
    root = Path(root)
    if split not in _SPLITS:
        raise PdtError(f"split {split!r}: expected one of {', '.join(_SPLITS)}")
    if not root.is_dir():
        raise PdtError(f"{root}: dataset folder not found")
    mesh_dir, rig_dir = (root / "obj_remesh", root / "rig_info_remesh") if remesh else (root / "obj", root / "rig_info")
    for d in (mesh_dir, rig_dir):
        if not d.is_dir():
            raise PdtError(f"{d}: folder not found (is {root} a ModelsResource-RigNetv1 copy?)")
    split_file = root / _SPLITS[split]
    if not split_file.is_file():
        raise PdtError(f"{split_file}: split file not found")
    ids = [line.strip() for line in split_file.read_text(encoding="utf-8").splitlines() if line.strip()]
    if not ids:
        raise PdtError(f"{split_file}: lists no ids")
    pairs, missing = [], []
    for i in ids:
        m, r = mesh_dir / f"{i}.obj", rig_dir / f"{i}.txt"
        if m.is_file() and r.is_file():
            pairs.append((m, r))
        else:
            missing.append(m if not m.is_file() else r)
    if missing:
        raise PdtError(f"{split_file}: {len(missing)} of {len(ids)} ids lack their files (first missing: {missing[0]})")
    return pairs


def load_rigged_shape(mesh_path: str | os.PathLike, rig_path: str | os.PathLike | None = None,
                      frame: str = "bind") -> tuple[Mesh, Rig]:
    """Load a rigged shape: a .glb/.gltf with a skin (rig_path must be None), or a mesh file
    (.obj, ...) with a RigNet .txt or rig .json file (required). RigNet skin weights must
    cover the mesh's vertices. frame: of a glTF skin, "bind" (as stored) or "scene" (as `load_mesh`
    places it; `read_gltf_skin`); a mesh file with a rig file has one frame."""
    mesh_path = Path(mesh_path)
    if mesh_path.suffix.lower() in (".glb", ".gltf"):
        if rig_path is not None:
            raise PdtError(f"{rig_path}: {mesh_path.name} carries its own skin; do not pass a rig file")
        from pdt.rigging.gltf import read_gltf_skin

        return read_gltf_skin(mesh_path, frame=frame)
    if rig_path is None:
        raise PdtError(f"{mesh_path}: a {mesh_path.suffix or 'suffix-less'} mesh needs a rig file (RigNet .txt or .json)")
    rig_path = Path(rig_path)
    # load_mesh keeps one vertex per OBJ `v` record (texture seams do not split vertices), so the
    # vertex numbering the skin lines refer to holds.
    mesh = load_mesh(mesh_path, require_faces=True)
    suffix = rig_path.suffix.lower()
    if suffix == ".txt":
        rig = read_rignet(rig_path, num_vertices=len(mesh.vertices))
    elif suffix == ".json":
        rig = read_rig_json(rig_path)
    else:
        raise PdtError(f"{rig_path}: unknown rig file type {suffix or '(none)'!r}; expected .txt (RigNet) or .json")
    if rig.weights is not None and len(rig.weights) != len(mesh.vertices):
        raise PdtError(f"{rig_path}: skin weights for {len(rig.weights)} vertices, {mesh_path.name} has {len(mesh.vertices)}")
    return mesh, rig

