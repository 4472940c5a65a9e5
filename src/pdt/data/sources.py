"""The training data sources: one table, `SOURCES`, of data.source names -> how to load their shapes.

`pdt.config` validates data.source against this table and the trainer loads through `load_shapes`.
Each source's own module is imported only when it is loaded, so reading the table is cheap (no
torch, no trimesh). A loader takes the config's `data` section (a `pdt.config.DataConfig`) and
whether to show progress, and returns a list of `pdt.data.shape.Shape`.
"""
from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pdt.errors import PdtError


@dataclass(frozen=True)
class Source:
    load: Callable[[Any, bool], list]  # (data config, progress) -> shapes
    reads_path: bool = False  # True: the shapes come from files under data.path


def _generated(name: str, maker: Callable[[], Callable[[int, int], list]], count: str = "num_shapes") -> Source:
    """A procedural source: maker() gives make(count, seed); data.cache keeps the result in a .npz
    whose name carries what the shapes depend on, so there is no stale reuse."""

    def load(d, progress: bool) -> list:
        make, n = maker(), getattr(d, count)
        build = lambda: make(n, d.seed)  # noqa: E731
        if d.cache:
            from pdt.data.dataset import cached_shapes

            Path(d.cache).mkdir(parents=True, exist_ok=True)
            return cached_shapes(Path(d.cache) / f"{name}-n{n}-seed{d.seed}.npz", build)
        return build()

    return Source(load)


def _procedural():
    from pdt.data.procedural import procedural_shapes

    return procedural_shapes


def _artist_procedural():
    from pdt.data.artist_procedural import artist_shapes

    return artist_shapes


def _characters():
    from pdt.data.characters import character_shapes

    return character_shapes


def _critters():
    from pdt.data.characters import FEW_JOINT_KINDS, character_shapes

    return lambda n, seed: character_shapes(n, seed, kinds=FEW_JOINT_KINDS)


def _garments():
    from pdt.data.procedural_garments import garment_shapes_procedural

    return garment_shapes_procedural


def _meshes(d, progress: bool) -> list:
    """The artist meshes under data.path (a folder or a list file), split by file or by data.split_file."""
    from pdt.data.artist import find_meshes, preprocess, split_by_file

    root = Path(d.path)
    paths = find_meshes(root)
    if not paths:
        raise PdtError(f"data.path {root}: no meshes found")
    if d.split_file:
        from pdt.data.splits import split_mesh_paths

        part = split_mesh_paths(root, d.split_file, d.split)
    else:
        from pdt.data.splits import split_parts

        by_part = split_by_file(paths, seed=d.seed, test_fraction=d.test_fraction, val_fraction=d.val_fraction,
                                root=root if root.is_dir() else None)
        part = [p for name in split_parts(d.split) for p in by_part[name]]
    cache = Path(d.cache) if d.cache else Path(tempfile.gettempdir()) / "pdt-cache"
    cache.mkdir(parents=True, exist_ok=True)
    shapes, _ = preprocess(part, cache, workers=max(1, d.workers), max_vertices=d.max_vertices,
                           root=root if root.is_dir() else None, progress=progress, densify=d.densify)
    if not shapes:
        raise PdtError(f"data.path {root}: none of the {len(part)} {d.split} meshes passed loading and filtering")
    return shapes


def _rigs(d, progress: bool) -> list:
    from pdt.data.rigged import MERGE_TOL, rigged_characters
    from pdt.data.repose import reposed_variants

    characters = rigged_characters(d.path, split=d.split, seed=d.seed, test_fraction=d.test_fraction,
                                   val_fraction=d.val_fraction, progress=progress, split_file=d.split_file or None)
    shapes = [s for s, _ in characters]
    if d.repose:
        shapes += reposed_variants(characters, d.repose, d.repose_angle, d.seed, MERGE_TOL)
    return shapes


def _garment_files(d, progress: bool) -> list:
    from pdt.data.garments import garment_shapes

    return garment_shapes(d.path, seed=d.seed)


SOURCES: dict[str, Source] = {
    "procedural": _generated("procedural", _procedural),
    "artist-procedural": _generated("artist-procedural", _artist_procedural),
    "meshes": Source(_meshes, reads_path=True),
    "characters": _generated("characters", _characters),
    "critters": _generated("critters", _critters, count="num_critters"),
    "rigs": Source(_rigs, reads_path=True),
    "garments": _generated("garments", _garments),
    "garment-files": Source(_garment_files, reads_path=True),
}


def load_shapes(cfg, progress: bool = False) -> list:
    """The training shapes named by cfg.data.source (several joined by '+'), in the order named; those
    read from data.path repeated data.path_repeat times."""
    d = cfg.data
    shapes = []
    for name in d.source.split("+"):
        if name not in SOURCES:
            raise PdtError(f"data.source must be one of {', '.join(SOURCES)} or several joined by '+'; got {d.source!r}")
        loaded = SOURCES[name].load(d, progress)
        shapes += loaded * (d.path_repeat if SOURCES[name].reads_path else 1)
    return shapes
