"""Rigged characters from disk as training/evaluation shapes (targets = deforming joints).

Accepted under one `data.path`:
  * the ModelsResource-RigNetv1 layout (a folder holding train_final.txt / val_final.txt /
    test_final.txt, obj_remesh/ + rig_info_remesh/, or obj/ + rig_info/): its own split files;
  * a folder of glTF skins (.glb / .gltf, searched recursively, e.g. ../shared/data/rigs):
    split by file with the fixed-seed hash split of the artist loader.
Each character is normalised to the unit box by its mesh; its deforming joints are mapped into that
frame and near-duplicates (closer than 0.0025, RigNet's root_dup joints) merged, as the method
notes prescribe for the ground truth.
"""
from __future__ import annotations

import os
from pathlib import Path

from tqdm import tqdm

from pdt.data.artist import split_by_file
from pdt.data.shape import Shape
from pdt.errors import PdtError
from pdt.geometry.io import Mesh
from pdt.geometry.normalize import fit_unit_box
from pdt.rigging.rig import Rig, merge_close_joints

MERGE_TOL = 0.0025
RIGNET_SPLITS = {"train": "train_final.txt", "val": "val_final.txt", "test": "test_final.txt"}


def is_rignet_layout(root: str | os.PathLike) -> bool:
    root = Path(root)
    return root.is_dir() and any((root / f).is_file() for f in RIGNET_SPLITS.values())


def find_rigged(root: str | os.PathLike, split: str = "train", seed: int = 0, test_fraction: float = 0.1,
                val_fraction: float = 0.0, remesh: bool = True,
                split_file: str | os.PathLike | None = None) -> list[tuple[Path, Path | None]]:
    """(mesh path, rig path or None for glTF skins) of one split of the characters under `root`.
    With `split_file` (a shipped split name such as 'rigs-v1', or a JSON file; pdt.data.splits) the
    part is read from it instead of the hash split of seed/test_fraction/val_fraction."""
    from pdt.rigging.io import rignet_dataset

    root = Path(root)
    if not root.exists():
        raise PdtError(f"{root}: no such folder")
    from pdt.data.splits import split_parts

    parts = None if split == "all" else split_parts(split)
    if is_rignet_layout(root):
        splits = [s for s in RIGNET_SPLITS if (root / RIGNET_SPLITS[s]).is_file()] if split == "all" else parts
        return [(Path(m), Path(r)) for s in splits for m, r in rignet_dataset(root, split=s, remesh=remesh)]
    if root.is_file():
        files = [root]
    else:
        files = sorted(p for p in root.rglob("*") if p.suffix.lower() in (".glb", ".gltf") and p.is_file()
                       and not any(s.startswith(".") for s in p.relative_to(root).parts))
    if not files:
        raise PdtError(f"{root}: no glTF skins (.glb/.gltf) and no RigNet split files (train_final.txt ...)")
    if split == "all":
        return [(p, None) for p in files]
    if split_file:
        from pdt.data.splits import load_split, split_names

        names = {(str(p.relative_to(root).with_suffix("")).replace(os.sep, "/") if root.is_dir() else p.stem): p
                 for p in files}
        return [(names[n], None) for n in split_names(list(names), load_split(split_file), split)]
    by_part = split_by_file(files, seed=seed, test_fraction=test_fraction, val_fraction=val_fraction,
                            root=root if root.is_dir() else None)
    return [(p, None) for part in parts for p in by_part[part]]


def rigged_shape(mesh: Mesh, rig: Rig, name: str) -> tuple[Shape, Rig]:
    """Unit-box Shape (targets = merged deforming joints) and the rig mapped into the same frame."""
    if mesh.faces is None or len(mesh.faces) == 0:
        raise PdtError(f"{name}: the rigged mesh has no faces")
    norm = fit_unit_box(mesh.vertices)
    joints = norm.apply(rig.joints)
    deforming = joints[rig.deforming] if rig.deforming.any() else joints
    targets, _ = merge_close_joints(deforming, MERGE_TOL)
    unit_rig = Rig(rig.names, joints, rig.parents, rig.deforming, rig.weights, dict(rig.meta, normalization=norm.to_dict()))
    return Shape(norm.apply(mesh.vertices), mesh.faces, targets, name), unit_rig


def load_character(mesh_path: str | os.PathLike, rig_path: str | os.PathLike | None = None,
                   name: str | None = None) -> tuple[Shape, Rig]:
    """A character for training or evaluation. A glTF skin is read in its scene frame, the one
    `pdt rig` sees the same file in (`load_mesh`), so that training, evaluation and the command
    agree on which way is up: in bind space most converted characters lie on their back."""
    from pdt.rigging.io import load_rigged_shape

    mesh, rig = load_rigged_shape(mesh_path, rig_path, frame="scene")
    return rigged_shape(mesh, rig, name or Path(mesh_path).stem)


def rigged_characters(path: str | os.PathLike, split: str = "train", seed: int = 0, test_fraction: float = 0.1,
                      val_fraction: float = 0.0, progress: bool = False,
                      split_file: str | os.PathLike | None = None) -> list[tuple[Shape, Rig]]:
    """Every character of one split, loaded; files that fail to load raise (one bad file is a bad dataset)."""
    root = Path(path)
    items = find_rigged(root, split, seed, test_fraction, val_fraction, split_file=split_file)
    out = []
    for mesh_path, rig_path in tqdm(items, desc=f"rigs ({split})", disable=not progress, dynamic_ncols=True):
        rel = mesh_path.relative_to(root) if root.is_dir() and mesh_path.is_relative_to(root) else Path(mesh_path.name)
        out.append(load_character(mesh_path, rig_path, name=str(rel.with_suffix("")).replace(os.sep, "/")))
    if not out:
        raise PdtError(f"{root}: the {split} split is empty")
    return out
