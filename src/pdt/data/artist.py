"""Artist meshes as remeshing training data: load, weld, filter, split and cache.

The remeshing task learns to place an artist's vertices (mesh keypoints) on a surface. An artist
mesh as stored is split at UV / normal seams and across scene nodes, so the same position appears
many times; `weld` merges those copies and the unique positions are the keypoints.

Weld rule. Two vertices are the same keypoint when they lie within tol = tol_rel * extent of each
other (Euclidean), where extent is the largest side of the world-space bounding box; welding
takes the connected components of that "within tol" relation (a KD-tree finds the pairs), so
the result does not depend on where a grid happens to fall. It reproduces the `vertex_count` of
all 243 meshes in ../shared/data/lowpoly/manifest.csv at tol_rel = 1e-5 (so does rounding to a
grid of pitch tol about the origin; plain exact-equality gives 224 of 243; flooring on a grid
anchored at the bounding-box minimum 236). Each unique vertex keeps the coordinates of the first
stored vertex of its group, so keypoints are the artist's positions exactly.

Inputs. `find_meshes` takes
  * a folder: every file below it (recursively) with a suffix in `pdt.geometry.io.MESH_SUFFIXES`
    (.obj .ply .off .stl .glb .gltf, any case), skipping hidden files and folders;
  * a text file listing mesh paths, one a line (absolute, or relative to the list file's
    folder; blank lines and lines starting with '#' are ignored; listed files that do not exist
    are kept, and `preprocess` then rejects them as "file not found"; entries are normalised
    with os.path.normpath, so "a/../b.glb" and "b.glb" are one file);
  * a local Objaverse download: its `glbs/<shard>/<uid>.glb` files are found by the recursive
    search of the download folder (or of its `glbs/` folder); `shape_name` names each such
    shape by its uid alone, so names and splits do not depend on the shard folder;
  * a single mesh file, or a list/tuple of any of the above.

Names. `shape_name(path, root)` is the uid for Objaverse-style paths (parent of the parent
folder called "glbs"), else the path relative to `root` in POSIX form (or the path as given
when `root` is None or does not contain it). Splits are keyed by this name.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from pdt.data.shape import Shape
from pdt.errors import PdtError
from pdt.geometry.io import MESH_SUFFIXES, atomic_write, load_mesh
from pdt.geometry.normalize import fit_unit_box
from pdt.geometry.weld import weld

PREPROCESS_VERSION = 1


# ---------------------------------------------------------------------------------------------
# welding


# ---------------------------------------------------------------------------------------------
# loading and quality


def shape_name(path: str | os.PathLike, root: str | os.PathLike | None = None) -> str:
    """The name of the shape in `path`: the uid for `.../glbs/<shard>/<uid>.glb`, else the path
    relative to `root` (POSIX), else the path as given (POSIX)."""
    p = Path(path)
    if len(p.parts) >= 3 and p.parent.parent.name == "glbs" and p.suffix.lower() == ".glb":
        return p.stem
    if root is not None:
        try:
            return p.resolve().relative_to(Path(root).resolve()).as_posix()
        except ValueError:
            pass
    return p.as_posix()


def load_artist_mesh(path: str | os.PathLike, root: str | os.PathLike | None = None, tol_rel: float = 1e-5) -> Shape:
    """Read an artist mesh (GLB/glTF in world space, OBJ, PLY, OFF, STL), weld it, normalise it.

    Returns a Shape in the unit-box frame: vertices (U, 3) = the welded unique positions,
    faces (F', 3) the non-degenerate welded triangles, targets (U, 3) = the same positions (the
    keypoints), name = `shape_name(path, root)`. Raises PdtError for unreadable files, files
    without faces, and shapes of zero extent.
    """
    mesh = load_mesh(path, require_faces=True)
    unique, faces, _ = weld(mesh.vertices, mesh.faces, tol_rel)
    try:
        norm = fit_unit_box(unique)
    except PdtError as exc:
        raise PdtError(f"{path}: {exc}") from None
    points = norm.apply(unique)
    return Shape(points, faces, points.copy(), shape_name(path, root))


def count_components(faces: np.ndarray) -> int:
    """Connected components of the triangles faces (F, 3), two faces being connected when they
    share an edge that belongs to exactly these two faces (trimesh's `face_adjacency` rule, which
    reproduces the lowpoly manifest's `components` column; faces meeting only at a vertex or at
    a non-manifold edge are separate components)."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n = len(faces)
    if n == 0:
        return 0
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, edge_id, counts = np.unique(edges[:, 0] * (int(faces.max()) + 1) + edges[:, 1], return_inverse=True, return_counts=True)
    edge_id = edge_id.reshape(-1)
    face_id = np.repeat(np.arange(n), 3)
    shared = counts[edge_id] == 2  # manifold edges only, as trimesh's face_adjacency
    size = n + len(counts)  # nodes: faces, then edges
    graph = coo_matrix((np.ones(int(shared.sum())), (face_id[shared], n + edge_id[shared])), shape=(size, size))
    _, labels = connected_components(graph, directed=False)
    return len(np.unique(labels[:n]))


def check_quality(
    shape: Shape,
    max_vertices: int = 8192,
    max_components: int = 2048,
    max_degenerate_fraction: float = 0.5,
    min_vertices: int = 4,
) -> str | None:
    """Why `shape` (welded, unit-box frame) is unfit for training, or None when it is fit.

    Rejects: fewer than `min_vertices` or more than `max_vertices` keypoints (the paper keeps
    meshes with at most 8192); no faces; zero extent; total area zero or more than
    `max_degenerate_fraction` of the faces of (near) zero area (area < 1e-12 of the unit box,
    i.e. sides around 1e-6); more than `max_components` connected components.
    Default component bound: 2048. Artist kits are legitimately made of many loose parts (the
    shipped lowpoly set has up to 1283 components, median 4), so the bound only catches
    triangle soups and scattered debris; lower it (e.g. 64) for a stricter, Objaverse-style
    curation. None of the 243 shipped meshes is rejected by the defaults.
    """
    n = len(shape.targets)
    if n < min_vertices:
        return f"{n} vertices, fewer than {min_vertices}"
    if n > max_vertices:
        return f"{n} vertices, more than {max_vertices}"
    if len(shape.faces) == 0:
        return "no non-degenerate faces after welding"
    v = shape.vertices
    if not float((v.max(axis=0) - v.min(axis=0)).max()) > 0:
        return "zero extent"
    tri = v[shape.faces]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if not areas.sum() > 0:
        return "zero surface area"
    degenerate = float(np.mean(areas < 1e-12))
    if degenerate > max_degenerate_fraction:
        return f"{degenerate:.0%} of faces have zero area (more than {max_degenerate_fraction:.0%})"
    comps = count_components(shape.faces)
    if comps > max_components:
        return f"{comps} connected components, more than {max_components}"
    return None


# ---------------------------------------------------------------------------------------------
# finding and splitting


def find_meshes(root_or_list: str | os.PathLike | Sequence[str | os.PathLike]) -> list[Path]:
    """Mesh files from a folder, a list file, a mesh file, or a sequence of those (see the
    module docstring). Returns sorted, de-duplicated Paths. Raises PdtError for a path that
    does not exist or an unreadable list file."""
    if isinstance(root_or_list, (list, tuple)):
        found: list[Path] = []
        for item in root_or_list:
            found.extend(find_meshes(item))
        return sorted(set(found))
    src = Path(root_or_list)
    if src.is_dir():
        out = []
        for p in src.rglob("*"):
            rel = p.relative_to(src).parts
            if p.suffix.lower() in MESH_SUFFIXES and p.is_file() and not any(s.startswith(".") for s in rel):
                out.append(p)
        return sorted(out)
    if not src.is_file():
        raise PdtError(f"{src}: no such folder, mesh or list file")
    if src.suffix.lower() in MESH_SUFFIXES:
        return [src]
    try:
        lines = src.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise PdtError(f"{src}: cannot read the list of meshes ({exc})") from None
    out = []
    for line in lines:
        line = line.strip()
        if line and not line.startswith("#"):
            p = Path(line)
            out.append(Path(os.path.normpath(p if p.is_absolute() else src.parent / p)))
    return sorted(set(out))


def _unit_hash(text: str) -> float:
    """A number in [0, 1) from the sha256 of `text` (stable across runs and platforms)."""
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:8], "big") / 2.0**64


def split_by_file(
    paths: Iterable[str | os.PathLike],
    seed: int = 0,
    test_fraction: float = 0.1,
    val_fraction: float = 0.0,
    root: str | os.PathLike | None = None,
) -> dict[str, list[Path]]:
    """Split files into {"train", "val", "test"} lists (each in input order).

    File p goes to test when u < test_fraction, to val when u < test_fraction + val_fraction,
    else to train, with u = sha256(f"{seed}:{shape_name(p, root)}") mapped to [0, 1). Each
    file's side depends only on the seed and its own name, so adding or removing files never
    moves another file; the sizes are the fractions only in expectation. Pass `root` (the data
    folder) so names, hence splits, do not depend on where the data lives.
    """
    if not (0 <= test_fraction and 0 <= val_fraction and test_fraction + val_fraction <= 1):
        raise PdtError(f"split: need fractions >= 0 summing to at most 1, got test {test_fraction}, val {val_fraction}")
    out: dict[str, list[Path]] = {"train": [], "val": [], "test": []}
    for p in paths:
        p = Path(p)
        u = _unit_hash(f"{int(seed)}:{shape_name(p, root)}")
        side = "test" if u < test_fraction else "val" if u < test_fraction + val_fraction else "train"
        out[side].append(p)
    return out


# ---------------------------------------------------------------------------------------------
# preprocessing


def _process_one(path: str, name: str, options: dict) -> tuple[str, Shape | None, str | None]:
    """Load, weld and check one file: (name, shape or None, rejection reason or None)."""
    try:
        mesh = load_mesh(path, require_faces=True)
        unique, faces, _ = weld(mesh.vertices, mesh.faces, options["tol_rel"])
        if len(unique) > options["max_vertices"]:  # cheap early exit before normalising
            return name, None, f"{len(unique)} vertices, more than {options['max_vertices']}"
        norm = fit_unit_box(unique)
        points = norm.apply(unique)
        shape = Shape(points, faces, points.copy(), name)
        reason = check_quality(shape, **{k: options[k] for k in _QUALITY_KEYS})
        if reason or not options.get("densify"):
            return name, (None if reason else shape), reason
        # the surface a user would bring (winding number + marching cubes, as `pdt evaluate remesh`
        # makes its inputs), normalised on its own as `pdt.sample` normalises it; the targets stay
        # the artist's vertices, in the same frame
        from pdt.geometry.densify import densify_closed_or_shell

        dense_v, dense_f = densify_closed_or_shell(unique, faces, options["densify"])
        norm = fit_unit_box(dense_v)
        return name, Shape(norm.apply(dense_v), dense_f, norm.apply(unique), name), None
    except PdtError as exc:
        return name, None, str(exc)
    except Exception as exc:  # a bug, but one bad file must not end a long run
        return name, None, f"{path}: unexpected error ({type(exc).__name__}: {exc})"


_QUALITY_KEYS = ("max_vertices", "max_components", "max_degenerate_fraction", "min_vertices")


def preprocess(
    paths: Iterable[str | os.PathLike],
    cache_dir: str | os.PathLike,
    workers: int = 2,
    max_vertices: int = 8192,
    max_components: int = 2048,
    max_degenerate_fraction: float = 0.5,
    min_vertices: int = 4,
    tol_rel: float = 1e-5,
    root: str | os.PathLike | None = None,
    progress: bool = True,
    densify: int = 0,
) -> tuple[list[Shape], dict[str, str]]:
    """Load, weld and filter artist meshes in parallel; cache the accepted shapes.

    Returns the accepted Shapes (sorted by name, see `shape_name(path, root)`) and
    rejected: {path as given (str): reason}. Unreadable files are rejected with their
    PdtError message; a second file with an already used name is rejected as a duplicate.
    workers: processes (0 or 1: in this process). The accepted shapes are stored with
    `pdt.data.dataset.cached_shapes` in cache_dir/artist-<key>.npz beside
    artist-<key>.rejected.json; key = sha256 of the options, this module's version and, per
    file, its name, resolved path, size and mtime, so a changed set of files or options builds
    a new cache rather than reusing a stale one. When nothing is accepted, nothing is cached.
    densify: 0 keeps each artist mesh as its surface; R > 0 replaces the surface by a dense remake
    at grid resolution R (`pdt.geometry.densify.densify_closed_or_shell`, the inputs of
    `pdt evaluate remesh`), normalised on its own, with the artist's vertices as the targets.
    """
    from pdt.data.dataset import cached_shapes  # here, so that worker processes need no torch

    options = {
        "max_vertices": int(max_vertices), "max_components": int(max_components),
        "max_degenerate_fraction": float(max_degenerate_fraction), "min_vertices": int(min_vertices),
        "tol_rel": float(tol_rel),
    }
    if densify:  # only then, so that the keys of caches built before the option stay valid
        options["densify"] = int(densify)
    items, rejected, seen = [], {}, set()
    for p in paths:
        name = shape_name(p, root)
        if name in seen:
            rejected[str(p)] = f"{p}: duplicate name {name!r}"
            continue
        seen.add(name)
        items.append((str(p), name))
    items.sort(key=lambda item: item[1])
    entries = []
    for p, name in items:
        try:
            st = os.stat(p)
            entries.append([name, str(Path(p).resolve()), st.st_size, st.st_mtime_ns])
        except OSError:
            entries.append([name, str(Path(p).resolve()), -1, -1])
    blob = json.dumps({"version": PREPROCESS_VERSION, "options": options, "files": entries}, sort_keys=True)
    key = hashlib.sha256(blob.encode("utf-8")).hexdigest()[:20]
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    npz, side = cache_dir / f"artist-{key}.npz", cache_dir / f"artist-{key}.rejected.json"
    if npz.exists() and side.exists():
        try:
            rejected.update(json.loads(side.read_text()))
        except (OSError, ValueError) as exc:
            raise PdtError(f"{side}: unreadable rejection list ({exc}); delete it to rebuild") from None
        return cached_shapes(npz, lambda: []), rejected
    npz.unlink(missing_ok=True)

    results = _run(items, options, workers, progress) if items else []
    shapes, built = [], {}
    for (p, _), (_, shape, reason) in zip(items, results):
        if shape is None:
            built[p] = reason or "rejected"
        else:
            shapes.append(shape)
    rejected.update(built)
    if shapes:  # the rejection list first: the .npz is only trusted beside it
        atomic_write(side, lambda tmp: tmp.write_text(json.dumps(built, indent=0, sort_keys=True)))
        shapes = cached_shapes(npz, lambda: shapes)
    return shapes, rejected


def _run(items: list[tuple[str, str]], options: dict, workers: int, progress: bool) -> list:
    """Results of `_process_one` for items [(path, name)], in order, with a tqdm bar."""
    from tqdm import tqdm

    bar = tqdm(total=len(items), desc="preprocess", unit="mesh", disable=not progress)
    try:
        if workers <= 1 or len(items) <= 1:
            out = []
            for p, name in items:
                out.append(_process_one(p, name, options))
                bar.update(1)
            return out
        # the platform's default start method (fork on Linux: works from scripts without a
        # `__main__` guard; workers run no torch code, so forking a torch-holding parent is safe)
        with concurrent.futures.ProcessPoolExecutor(max_workers=int(workers)) as pool:
            futures = [pool.submit(_process_one, p, name, options) for p, name in items]
            for fut in concurrent.futures.as_completed(futures):
                bar.update(1)
            return [fut.result() for fut in futures]
    finally:
        bar.close()
