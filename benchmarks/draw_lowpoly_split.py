"""Draw the fixed remeshing split `lowpoly-v1` (src/pdt/data/splits/lowpoly-v1.json), once.

Names are paths under the shared data folder without suffix (`lowpoly/kenney/Graveyard_Kit_0.2/
gravestoneCrossLarge`, `lowpoly_extra/quaternius/crops_pack/Carrot`). The rule:
- unseen: the meshes of ../shared/data/lowpoly that the shipped remeshing model (remesh-tiny) never
  trained on (it trained on the train part of the hash split, data.seed 0 and data.test_fraction 0.1,
  with data.max_vertices 300: so the hash split's test part and every mesh with more than 300
  vertices, by the manifest), less the 8 meshes of README's test-list.txt, on which every remeshing
  decision so far was judged (they go to validation); and every mesh of ../shared/data/lowpoly_extra;
- `draw_split` orders the families (name variants differing by a trailing number stay together) of
  each of three pools (lowpoly Kenney, lowpoly Quaternius, lowpoly_extra) by a salted hash and takes
  16, 16 and 12 names for test, then as many for val; every other mesh is train.
Run: python benchmarks/draw_lowpoly_split.py ../shared/data > src/pdt/data/splits/lowpoly-v1.json
(tests/data/test_splits.py checks that the committed file is what this rule draws)."""
from __future__ import annotations

import csv
import json
import re
import sys
from pathlib import Path

from pdt.data.artist import split_by_file
from pdt.data.splits import draw_split

SALT = "pdt-lowpoly-v1"
SIZES = {"kenney": 16, "quaternius": 16, "extra": 12}
SHIPPED_MAX_VERTICES = 300


def family(name: str) -> str:
    return re.sub(r"[_\- ]?\d+$", "", name)


def _manifest(folder: Path) -> dict[str, int]:
    with open(folder / "manifest.csv", newline="") as f:
        return {row["file"]: int(row["vertex_count"]) for row in csv.DictReader(f)}


def draw(data: Path) -> dict:
    lowpoly, extra = data / "lowpoly", data / "lowpoly_extra"
    low, ext = _manifest(lowpoly), _manifest(extra)
    name = lambda root, f: f"{root}/{Path(f).with_suffix('').as_posix()}"  # noqa: E731
    held = {p.relative_to(lowpoly).as_posix() for p in split_by_file([lowpoly / f for f in low], 0, 0.1,
                                                                       root=lowpoly)["test"]}
    eight = [f for f in low if f in held and low[f] <= SHIPPED_MAX_VERTICES]
    eight = sorted(eight, key=lambda f: [p.relative_to(lowpoly).as_posix() for p in
                                         split_by_file([lowpoly / g for g in low], 0, 0.1, root=lowpoly)["test"]].index(f))[:8]
    unseen = [f for f in low if (f in held or low[f] > SHIPPED_MAX_VERTICES) and f not in eight]
    pools = {"kenney": [name("lowpoly", f) for f in unseen if f.startswith("kenney/")],
             "quaternius": [name("lowpoly", f) for f in unseen if f.startswith("quaternius/")],
             "extra": [name("lowpoly_extra", f) for f in ext]}
    test, val = [], [name("lowpoly", f) for f in eight]
    for pool, names in pools.items():
        fam: dict[str, list[str]] = {}
        for n in names:
            fam.setdefault(family(n), []).append(n)
        d = draw_split(list(fam), SIZES[pool], SIZES[pool], f"{SALT}:{pool}")
        test += [n for f in d["test"] for n in fam[f]]
        val += [n for f in d["val"] for n in fam[f]]
    everything = [name("lowpoly", f) for f in low] + [name("lowpoly_extra", f) for f in ext]
    taken = set(test) | set(val)
    return {"name": "lowpoly-v1", "rule": "see benchmarks/draw_lowpoly_split.py", "eight_mesh_list": [
        name("lowpoly", f) for f in eight], "train": sorted(n for n in everything if n not in taken),
        "val": sorted(val), "test": sorted(test)}


if __name__ == "__main__":
    print(json.dumps(draw(Path(sys.argv[1])), indent=1))
