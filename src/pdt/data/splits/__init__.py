"""Fixed, committed data splits: which shapes may be trained on, tuned on, and reported.

A split file is JSON: {"name": ..., "rule": ..., "train": [names], "val": [names], "test": [names]},
names relative to the data folder without suffix (`quaternius_glb/animals_pack/Horse`). The files
shipped here were drawn once by `draw_split` and are never redrawn: a model is trained on "train"
only, every design decision (presets, clustering threshold, min cluster size) is taken on "val", and
"test" is reported once per shipped model. A shape under the data folder that a split file does not
list belongs to no part (it is left out, and `split_names` says so).
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from importlib import resources
from pathlib import Path

from pdt.errors import PdtError

PARTS = ("train", "val", "test")


def split_path(name_or_path: str | os.PathLike) -> Path | None:
    """A shipped split by name (e.g. 'rigs-v1') or a JSON file; None when it is neither."""
    p = Path(name_or_path)
    if p.suffix == ".json" and p.is_file():
        return p
    f = resources.files("pdt.data.splits").joinpath(f"{name_or_path}.json")
    return Path(str(f)) if f.is_file() else None


def load_split(name_or_path: str | os.PathLike) -> dict[str, list[str]]:
    """{"train": [...], "val": [...], "test": [...]} of a shipped split name or a split JSON file."""
    p = split_path(name_or_path)
    if p is None:
        shipped = sorted(x.name[:-5] for x in resources.files("pdt.data.splits").iterdir() if x.name.endswith(".json"))
        raise PdtError(f"no split {str(name_or_path)!r}: not a JSON file, nor a shipped split ({', '.join(shipped)})")
    try:
        d = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise PdtError(f"split {p}: not readable JSON ({e})") from None
    if not isinstance(d, dict) or not all(isinstance(d.get(k), list) for k in PARTS):
        raise PdtError(f"split {p}: needs lists 'train', 'val' and 'test'")
    seen: dict[str, str] = {}
    for part in PARTS:
        for n in d[part]:
            if n in seen:
                raise PdtError(f"split {p}: {n!r} is in both {seen[n]} and {part}")
            seen[n] = part
    return {k: [str(n) for n in d[k]] for k in PARTS}


def family(name: str) -> str:
    """Shapes that are variants of one asset (Character / Character_Gun, Snake / Snake_angry) share
    a family, and a split keeps a family on one side so that no variant of a test shape is trained on."""
    return re.sub(r"_(Gun|angry|HumanoidRig)$", "", name)


def draw_split(names: list[str], n_test: int, n_val: int, salt: str) -> dict[str, list[str]]:
    """Families ordered by sha256(salt:family); test takes whole families from the front until it
    holds n_test names, then val the same, train the rest. Deterministic in (names, salt)."""
    fams: dict[str, list[str]] = {}
    for n in sorted(names):
        fams.setdefault(family(n), []).append(n)
    order = sorted(fams, key=lambda f: hashlib.sha256(f"{salt}:{f}".encode()).hexdigest())
    out: dict[str, list[str]] = {k: [] for k in PARTS}
    for f in order:
        part = "test" if len(out["test"]) < n_test else "val" if len(out["val"]) < n_val else "train"
        out[part] += fams[f]
    return {k: sorted(v) for k, v in out.items()}


def split_parts(part: str) -> list[str]:
    """The parts named by `part`: one of train, val, test, or several joined by '+' ('train+val': the
    final refit of a recipe chosen on val, which leaves nothing to validate it on)."""
    parts = part.split("+") if isinstance(part, str) else []
    if not parts or not all(p in PARTS for p in parts) or len(set(parts)) != len(parts):
        raise PdtError(f"split part must be train, val or test, or several of them joined by '+'; got {part!r}")
    return parts


def split_names(names: list[str], split: dict[str, list[str]], part: str) -> list[str]:
    """The names of `part` ('train', or 'train+val' ...), in the order of `names`; names the split
    file does not list are left out."""
    want = {n for p in split_parts(part) for n in split[p]}
    return [n for n in names if n in want]


def split_mesh_paths(root: str | os.PathLike, split_file: str | os.PathLike, part: str) -> list[Path]:
    """The mesh files of `part` of a mesh split (e.g. 'lowpoly-v1'): each name is a path under `root`
    without its suffix, found with any mesh suffix. PdtError naming the first that is missing."""
    from pdt.geometry.io import MESH_SUFFIXES

    parts = split_parts(part)
    root = Path(root)
    if not root.is_dir():
        raise PdtError(f"{root}: a split file needs the data folder its names are relative to")
    out = []
    split = load_split(split_file)
    for n in (n for p in parts for n in split[p]):
        found = [root / f"{n}{s}" for s in MESH_SUFFIXES if (root / f"{n}{s}").is_file()]
        if not found:
            raise PdtError(f"split {split_file}: {n!r} is not under {root} (is --data / data.path the folder the "
                           "split's names start in?)")
        out.append(found[0])
    return out
