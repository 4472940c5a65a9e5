"""The remeshing fidelity guarantee (`pdt remesh --max-error`, default 1% of the bounding-box diagonal):
the output stays within the bound of its input (two-sided Hausdorff), keeps its pieces and crosses no
faces the input did not, even when the keypoints leave whole parts uncovered.

The sweep runs over every low-poly mesh (the CC0 copies in tests/fixtures on every clone, and every mesh of
../shared/data/lowpoly where it is present), raw and densified, with hostile keypoints: only the
artist's vertices of the upper half of the shape (the failure the guarantee exists for: the network
covering one part and QEM collapsing the other into it). Each output is measured again here with
more samples and another seed than the remesher used."""
import os
from pathlib import Path

import numpy as np
import pytest

from pdt.remesh.app import MAX_ERROR, remesh
from pdt.errors import PdtError
from pdt.geometry.densify import densify
from pdt.remesh.fidelity import _distances, components, hausdorff, self_intersections
from pdt.geometry.io import Mesh, load_mesh
from pdt.geometry.weld import weld
from real_data import FIXTURES, is_shared, roots

DENSIFIED_EVERY = 4  # the suite's share of the densified sweep over the shared meshes
DENSIFY_RESOLUTION = 64  # the sweep's densified inputs (the evaluation's are 128; 64 keeps the suite short)


def _meshes(lowpoly: Path) -> list[Path]:
    return sorted(lowpoly.rglob("*.glb"))


def _upper_half_keypoints(mesh: Mesh) -> np.ndarray:
    y = mesh.vertices[:, 1]
    return mesh.vertices[y >= np.median(y)]


def _check(mesh: Mesh, res, name: str) -> dict:
    v, f, _ = weld(mesh.vertices, mesh.faces, 0.0)
    diag = float(np.linalg.norm(np.ptp(v, axis=0)))
    out = res.mesh
    dev = hausdorff(v, f, out.vertices, out.faces, samples=40000, seed=123)
    crossings_out = len(self_intersections(out.vertices, out.faces))
    crossings_in = len(self_intersections(v, f)) if crossings_out else 0
    return dict(name=name, error=dev.distance / diag, reported=res.error, faces=len(out.faces),
                pieces=(components(f, len(v)), components(out.faces, len(out.vertices))),
                crossings=crossings_out - crossings_in)


def _sweep(lowpoly: Path, densified: bool, every: int = 1):
    failures, rows = [], []
    for path in _meshes(lowpoly)[::every]:
        mesh = load_mesh(path)
        keypoints = _upper_half_keypoints(mesh)  # the artist's vertices of the upper half
        if densified:
            try:
                mesh = Mesh(*densify(mesh.vertices, mesh.faces, resolution=DENSIFY_RESOLUTION))
            except PdtError:  # an open sheet: thickened, as the evaluation does
                mesh = Mesh(*densify(mesh.vertices, mesh.faces, resolution=DENSIFY_RESOLUTION, shell=1))
        res = remesh(mesh, keypoints=keypoints)
        row = _check(mesh, res, path.relative_to(lowpoly).as_posix())
        rows.append(row)
        # 10% slack over the bound: both measurements are sampled, and differ by that much at worst seen
        if row["error"] > MAX_ERROR * 1.1 or row["pieces"][1] < row["pieces"][0] or row["crossings"] > 0:
            failures.append(row)
    assert not failures, f"{len(failures)} of {len(rows)} outputs break the guarantee: {failures[:5]}"
    return rows


@pytest.mark.parametrize("lowpoly", roots("lowpoly"))
def test_guarantee_on_every_raw_lowpoly_mesh(lowpoly):
    rows = _sweep(lowpoly, densified=False)
    assert len(rows) == len(_meshes(lowpoly)) >= (200 if is_shared(lowpoly) else 9)


@pytest.mark.parametrize("lowpoly", roots("lowpoly"))
def test_guarantee_on_densified_lowpoly_meshes(lowpoly):
    """All of tests/fixtures; every DENSIFIED_EVERY-th shared mesh (every one with PDT_FULL_SWEEP=1:
    about 12 minutes on 2 cores)."""
    every = 1 if os.environ.get("PDT_FULL_SWEEP") == "1" or not is_shared(lowpoly) else DENSIFIED_EVERY
    rows = _sweep(lowpoly, densified=True, every=every)
    assert len(rows) == len(_meshes(lowpoly)[::every])


@pytest.mark.parametrize("lowpoly", roots("lowpoly"))
def test_without_the_bound_the_same_keypoints_lose_parts(lowpoly):
    """The control: the same hostile keypoints with max_error=0 (QEM alone) stray far beyond 1% on
    most meshes, so the sweep above tests the guarantee, not easy inputs."""
    over = []
    for path in _meshes(lowpoly)[:: 10 if is_shared(lowpoly) else 1]:
        mesh = load_mesh(path)
        res = remesh(mesh, keypoints=_upper_half_keypoints(mesh), max_error=0)
        over.append(_check(mesh, res, path.name)["error"] > 5 * MAX_ERROR)
    assert np.mean(over) > 0.5, f"{sum(over)} of {len(over)}"


def test_gravestone_keeps_its_base_with_the_shipped_model(tmp_path):
    """The report that started this: the shipped model's keypoints all lie on the cross, and plain
    constrained QEM collapsed the stepped base into the shaft (31% of the diagonal off). With the
    default bound the output stays within 1% and keeps the base; the control (max_error=0) loses it."""
    from pdt import api
    from pdt.shipped import builtin_checkpoint

    # Kenney's CC0 gravestone, committed under tests/fixtures (the same file as ../shared/data/lowpoly's)
    path = FIXTURES / "lowpoly" / "kenney" / "Graveyard_Kit_0.2" / "gravestoneCrossLarge.glb"
    mesh = load_mesh(path)
    model = api.load(builtin_checkpoint("remesh"))
    bare = remesh(mesh, model=model, steps=100, max_error=0)
    bounded = remesh(mesh, model=model, steps=100)
    lost, kept = _check(mesh, bare, "bare"), _check(mesh, bounded, "bounded")
    assert lost["error"] > 0.1, lost
    assert kept["error"] <= MAX_ERROR * 1.1 and kept["crossings"] == 0, kept
    assert abs(bounded.error - kept["error"]) < 0.25 * MAX_ERROR, (bounded.error, kept)
    base = mesh.vertices[:, 1] <= np.percentile(mesh.vertices[:, 1], 10)
    d = _distances(mesh.vertices[base], bounded.mesh.vertices, bounded.mesh.faces).max()
    assert d <= MAX_ERROR * np.linalg.norm(np.ptp(mesh.vertices, axis=0)) * 1.1


def test_a_mesh_is_at_distance_zero_from_itself():
    import trimesh

    m = trimesh.creation.annulus(r_min=0.5, r_max=1.0, height=0.3)
    d = hausdorff(m.vertices, m.faces, m.vertices, m.faces, samples=2000)
    assert d.distance < 1e-9
    moved = m.vertices + [0, 0, 0.25]
    d = hausdorff(m.vertices, m.faces, moved, m.faces, samples=2000)
    assert abs(d.forward - 0.25) < 1e-9 and abs(d.backward - 0.25) < 1e-9


def test_locking_grows_only_where_the_output_keeps_straying():
    """bounded_qem's extra locks: a stray point seen for the first or second time locks its nearest
    unlocked vertex; one that strayed in earlier rounds too locks a ball that doubles with each
    repeat; no vertex far from every stray point is locked (a radius grown for every stray point
    each round once locked a whole 125k-face input)."""
    from scipy.spatial import cKDTree

    from pdt.remesh.app import _lock_more

    g = np.linspace(0.0, 1.0, 21)
    vertices = np.stack(np.meshgrid(g, g, [0.0], indexing="ij"), axis=-1).reshape(-1, 3)  # spacing 0.05
    tree = cKDTree(vertices)
    unlocked = np.arange(len(vertices))
    bound = 0.06
    pts = np.array([[0.1, 0.1, 0.01], [0.9, 0.9, 0.01]])
    new = _lock_more(vertices, tree, pts, np.array([1, 0]), np.zeros(0, dtype=np.int64), unlocked, bound)
    assert sorted(map(tuple, vertices[new, :2].round(3))) == [(0.1, 0.1), (0.9, 0.9)]
    for seen, radius in ((2, bound), (3, 2 * bound), (4, 4 * bound)):
        new = _lock_more(vertices, tree, pts, np.array([seen, 0]), np.zeros(0, dtype=np.int64), unlocked, bound)
        d0 = np.linalg.norm(vertices[new] - pts[0], axis=1)
        far = d0 > radius
        # the ball around the repeated stray point, and only the nearest vertex of the new one
        assert np.sum(d0 <= radius) == np.sum(np.linalg.norm(vertices - pts[0], axis=1) <= radius)
        assert far.sum() == 1 and np.allclose(vertices[new[far]], [0.9, 0.9, 0.0])
    # every vertex near a new stray point already locked: the search widens until it adds something
    locked = np.flatnonzero(np.linalg.norm(vertices - pts[1], axis=1) < 0.2)
    new = _lock_more(vertices, tree, pts[1:], np.array([0]), locked, np.setdiff1d(unlocked, locked), bound)
    assert len(new) and not np.isin(new, locked).any()


def test_a_dense_input_is_simplified_not_returned_whole():
    """The profile's 125k-face input (benchmarks/profile_commands.py, remesh_input(100000)) with the
    shipped model at 25 sampling steps: the stray regions move from round to round as locks change
    QEM's collapse order, and growing every lock radius each round once locked all 62,594 vertices
    and returned the input whole. Now it must come back simplified and within the bound."""
    import trimesh

    from pdt import api
    from pdt.data.artist_procedural import artist_shapes
    from pdt.shipped import builtin_checkpoint

    s = artist_shapes(1, seed=7)[0]
    v, f = densify(s.vertices, s.faces, resolution=48)
    while len(f) < 50000:
        v, f = trimesh.remesh.subdivide(v, f)
    res = remesh(Mesh(v, f), model=api.load(builtin_checkpoint("remesh")), steps=25)
    assert len(res.mesh.faces) < 0.1 * len(f), (len(res.mesh.faces), len(f), res.notes)
    row = _check(Mesh(v, f), res, "profile input")
    assert row["error"] <= MAX_ERROR * 1.1 and row["crossings"] == 0 and row["pieces"][1] >= row["pieces"][0], row


def test_when_the_added_locks_stray_the_given_ones_alone_are_tried_before_the_whole_input(monkeypatch):
    """On this densified shape (the profile's, at 38k faces) with the artist's own vertices as
    keypoints, decimated on its exact positions (JITTER 0: the exactly collinear vertices of its
    split flat parts, on which OpenMesh's Hausdorff module does not hold its tolerance), the added
    locks kept the output over the bound for all ten rounds (each lone locked vertex pulls long faces
    over air) and the input came back whole. The given locks alone with the last round's tolerance
    hold the bound: the output must come back simplified. With the default jitter the first round
    holds it."""
    import trimesh
    from scipy.spatial import cKDTree

    import pdt.geometry.qem as qem_module
    from pdt.data.artist_procedural import artist_shapes
    from pdt.remesh import app

    s = artist_shapes(1, seed=7)[0]
    v, f = densify(s.vertices, s.faces, resolution=27)
    for _ in range(2):
        v, f = trimesh.remesh.subdivide(v, f)
    v, f, _ = weld(v, f, 0.0)
    keys = np.unique(cKDTree(v).query(s.vertices)[1])
    diag = float(np.linalg.norm(np.ptp(v, axis=0)))
    bound = app.BOUND_MARGIN * MAX_ERROR * diag
    default = app.bounded_qem(v, f, keys, bound=bound)
    assert default[2].rounds == 1 and len(default[0].faces) < 0.1 * len(f), default[2]
    monkeypatch.setattr(qem_module, "JITTER", 0.0)
    q, locked, fid = app.bounded_qem(v, f, keys, bound=bound)
    assert len(q.faces) < 0.1 * len(f) and fid.rounds == app.MAX_ROUNDS + 1 and fid.added == 0, (len(q.faces), fid)
    assert np.array_equal(np.sort(locked), np.sort(keys))
    dev = hausdorff(v, f, q.vertices, q.faces, samples=40000, seed=5)
    assert dev.distance <= bound * 1.1 and len(self_intersections(q.vertices, q.faces)) == 0, dev.distance / diag
