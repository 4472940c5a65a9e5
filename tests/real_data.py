"""Where the tests find real meshes: the tiny CC0 copies committed under tests/fixtures (always there),
plus ../shared/data beside the repository when it is present.

A test of an invariant over real data is parametrised over `roots(kind)`: its `fixtures` case runs on
every clone, its `shared` case only where ../shared/data exists. No case skips for want of data.
tests/fixtures/README.md names the source and licence of every committed file."""
import csv
from pathlib import Path

import numpy as np
import pytest

FIXTURES = Path(__file__).parent / "fixtures"
SHARED = Path(__file__).parents[2] / "shared" / "data"


def has_shared(kind: str) -> bool:
    """True when ../shared/data/<kind> (lowpoly, lowpoly_extra, rigs, garments) is here."""
    return (SHARED / kind / "manifest.csv").is_file()


def roots(kind: str) -> list:
    """pytest params over the data folders of `kind` ('lowpoly' or 'rigs'): tests/fixtures/<kind>
    (id 'fixtures') and, when present, ../shared/data/<kind> (id 'shared')."""
    out = [pytest.param(FIXTURES / kind, id="fixtures")]
    if has_shared(kind):
        out.append(pytest.param(SHARED / kind, id="shared"))
    return out


def is_shared(root: Path) -> bool:
    return Path(root).resolve().is_relative_to(SHARED.resolve())


def manifest(root: Path) -> list[dict]:
    with open(Path(root) / "manifest.csv", newline="") as fh:
        return list(csv.DictReader(fh))


# ---------------------------------------------------------------------------------------------
# garments: the shared GarmentCode garments may not be redistributed here (generated meshes, no
# stated licence, megabytes each), so the plain-clone case writes procedural garments in the same
# layout: <name>/<name>_boxmesh.obj, <name>_sim_segmentation.txt (seam vertices first, one
# `stitch_<k>` id per seam line through the vertex, else a panel name), and a manifest.csv with
# the counts the generator knows by construction.

GARMENT_KINDS = ("skirt", "trousers", "top")


def write_procedural_garments(folder: Path, kinds=GARMENT_KINDS, seed: int = 5) -> Path:
    """Write one procedural garment of each kind under `folder` in the shared garments' layout."""
    from pdt.data.procedural_garments import random_garment_mesh

    folder = Path(folder)
    rng = np.random.default_rng(seed)
    rows = []
    for i, kind in enumerate(kinds):
        g = random_garment_mesh(rng, kind)
        name = f"proc_{i}_{kind}"
        labels = [[] for _ in range(len(g.vertices))]
        for k, seam in enumerate(g.seams):
            for v in dict.fromkeys(seam.tolist()):
                labels[v].append(f"stitch_{k}")
        seam_first = np.array(sorted(range(len(labels)), key=lambda v: (not labels[v], v)))
        new_index = np.empty(len(seam_first), np.int64)
        new_index[seam_first] = np.arange(len(seam_first))
        vertices, faces = g.vertices[seam_first] * 100.0, new_index[g.faces]  # centimetres, like GarmentCode
        (folder / name).mkdir(parents=True)
        obj = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
        obj += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
        (folder / name / f"{name}_boxmesh.obj").write_text("\n".join(obj) + "\n")
        seg = [",".join(labels[v]) if labels[v] else f"panel_{kind}" for v in seam_first]
        (folder / name / f"{name}_sim_segmentation.txt").write_text("\n".join(seg) + "\n")
        boundary = np.unique(np.concatenate(g.openings))
        rows.append({"name": name, "origin": "pdt.data.procedural_garments (tests/real_data.py)",
                     "vertices": len(vertices), "faces": len(faces),
                     "seam_vertices": sum(1 for lab in labels if lab), "boundary_vertices": len(boundary)})
    with open(folder / "manifest.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return folder


def garment_roots() -> list:
    """pytest params for garment folders: 'procedural' (written by the `garments` fixture of the
    test module into a temporary folder: the value here is None) and, when present, 'shared'."""
    out = [pytest.param(None, id="procedural")]
    if has_shared("garments"):
        out.append(pytest.param(SHARED / "garments", id="shared"))
    return out
