"""Remeshing end to end through the CLI on a shipped artist mesh made dense."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from pdt.remesh.app import remesh, snap_to_vertices
from pdt.errors import PdtError
import pdt.api as pdt_api
from pdt.geometry.io import load_mesh, load_points_ply


SRC = Path(__file__).parents[2] / "src"
# The CC0 meshes these tests read (Kenney's castle door and banner, the cushioned bench) are
# committed under tests/fixtures/lowpoly: the same files as in ../shared/data/lowpoly, at the same paths.
LOWPOLY = Path(__file__).parents[1] / "fixtures" / "lowpoly"


def pdt(*args):
    env = dict(os.environ, PYTHONPATH=str(SRC))
    return subprocess.run([sys.executable, "-m", "pdt.cli", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=600)


@pytest.fixture(scope="module")
def artist_and_dense(tmp_path_factory):
    rows = [r for r in csv.DictReader(open(LOWPOLY / "manifest.csv"))
            if r["watertight"] == "1" and r["components"] == "1" and 40 <= int(r["vertex_count"]) <= 200]
    m = load_mesh(LOWPOLY / rows[0]["file"], require_faces=True)
    artist = trimesh.Trimesh(m.vertices, m.faces)  # welds UV-seam duplicates
    dense = artist.subdivide().subdivide()
    path = tmp_path_factory.mktemp("remesh") / "dense.obj"
    dense.export(path)
    return artist, load_mesh(path), path


def _subset(out_vertices, in_vertices, tol):
    d, _ = cKDTree(in_vertices).query(out_vertices)
    return d.max() <= tol


def test_cli_remesh_with_trained_model(trained_tiny, artist_and_dense, tmp_path):
    ckpt, _, _ = trained_tiny
    artist, dense, path = artist_and_dense
    out = tmp_path / "low.obj"
    r = pdt("remesh", path, "--checkpoint", ckpt, "-o", out, "--points", "1024", "--steps", "100", "--quiet")
    assert r.returncode == 0, r.stderr
    low = load_mesh(out, require_faces=True)
    tol = 1e-6 * np.ptp(dense.vertices, axis=0).max()
    assert len(low.faces) > 0 and len(low.vertices) < len(dense.vertices)
    assert _subset(low.vertices, dense.vertices, tol), "output vertices are input vertices"
    tm = trimesh.Trimesh(low.vertices, low.faces, process=False)
    assert tm.is_watertight, "a closed input gives a closed output"
    kp, _ = load_points_ply(tmp_path / "low.keypoints.ply")
    assert len(kp) >= 3
    # every cluster, every keypoint: a superset of what the defaults keep
    more = tmp_path / "more.obj"
    r = pdt("remesh", path, "--checkpoint", ckpt, "-o", more, "--points", "1024", "--steps", "100", "--quiet",
            "--min-cluster", "1", "--all-keypoints")
    assert r.returncode == 0, r.stderr
    kp_more, _ = load_points_ply(tmp_path / "more.keypoints.ply")
    assert len(kp_more) > len(kp)
    r = pdt("remesh", path, "--checkpoint", ckpt, "-o", tmp_path / "bad.obj", "--min-cluster", "0", "--quiet")
    assert r.returncode == 1 and r.stderr.strip().splitlines() == [r.stderr.strip()] and "min-cluster" in r.stderr
    assert not (tmp_path / "bad.obj").exists()


def test_remesh_from_artist_keypoints_recovers_the_artist_mesh(artist_and_dense):
    artist, dense, _ = artist_and_dense
    res = remesh(dense, keypoints=np.asarray(artist.vertices), max_error=0)  # the keypoints alone
    assert len(res.locked) == len(artist.vertices)
    assert len(res.mesh.vertices) <= len(artist.vertices) + max(1, len(artist.vertices) // 50)
    assert _subset(np.asarray(artist.vertices), res.mesh.vertices, 1e-6 * artist.scale)
    out = trimesh.Trimesh(res.mesh.vertices, res.mesh.faces, process=False)
    assert out.is_watertight and abs(out.volume - artist.volume) < 0.02 * abs(artist.volume)


def test_triangle_soup_and_seams_are_welded_before_qem(artist_and_dense, tmp_path):
    """An STL stores a triangle soup (three vertices per face, no sharing): unwelded, every face
    would be its own component and QEM could not collapse anything."""
    artist, dense, _ = artist_and_dense
    path = tmp_path / "dense.stl"
    trimesh.Trimesh(dense.vertices, dense.faces, process=False).export(path)
    soup = load_mesh(path)
    assert len(soup.vertices) == 3 * len(soup.faces)  # stored as a soup, not merged on load
    res = remesh(soup, keypoints=np.asarray(artist.vertices), max_error=0)
    assert any("welded" in n for n in res.notes)
    out = trimesh.Trimesh(res.mesh.vertices, res.mesh.faces, process=False)
    assert out.is_watertight and len(res.mesh.vertices) <= len(artist.vertices) + max(1, len(artist.vertices) // 50)
    # locked indices refer to the input as given: each is a vertex at a keypoint's snapped position
    d, _ = cKDTree(soup.vertices[res.locked]).query(np.asarray(artist.vertices))
    assert d.max() < 1e-6 * artist.scale


def test_snap_deduplicates():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert snap_to_vertices(np.array([[0.1, 0, 0], [-0.1, 0, 0], [0.9, 0, 0]]), v).tolist() == [0, 1]


def test_cli_point_cloud_and_bad_output(trained_tiny, tmp_path):
    ckpt, _, _ = trained_tiny
    cloud = tmp_path / "cloud.xyz"
    np.savetxt(cloud, np.random.default_rng(0).uniform(-1, 1, (500, 3)))
    r = pdt("remesh", cloud, "--checkpoint", ckpt, "-o", tmp_path / "o.obj", "--points", "256", "--steps", "20",
            "--quiet")
    assert r.returncode == 1 and "remeshing needs faces" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o.keypoints.ply").exists() and not (tmp_path / "o.obj").exists()  # refused up front
    r = pdt("remesh", cloud, "-o", tmp_path / "o.txt")
    assert r.returncode == 1 and ".obj, .ply or .glb" in r.stderr
    with pytest.raises(PdtError, match="needs a checkpoint"):  # the API has no default model
        remesh(load_mesh(cloud), model=None)


def test_cli_evaluate_remesh(trained_tiny, tmp_path):
    ckpt, _, _ = trained_tiny
    report = tmp_path / "rep" / "table.md"
    r = pdt("evaluate", "remesh", "--data", LOWPOLY / "kenney" / "Castle_Kit_1.0", "--limit", "2", "--checkpoint",
            ckpt, "--resolution", "32", "--points", "512", "--steps", "20", "-o", report, "--quiet")
    assert r.returncode == 0, r.stderr
    text = report.read_text()
    assert "| method | CD | MMD | COV | 1-NNA | V | F | artist_recall | artist_precision |" in text
    assert all(f"| {m} |" in text for m in ("pdt", "qem", "isotropic", "voxel", "artist")) and "Conventions:" in text
    rows = list(csv.DictReader(open(report.with_suffix(".csv"))))
    assert len(rows) == 10 and {r["method"] for r in rows} == {"pdt", "qem", "isotropic", "voxel", "artist"}
    artist = [r for r in rows if r["method"] == "artist"]
    assert all(float(r["artist_recall"]) == 1.0 and float(r["artist_precision"]) == 1.0 for r in artist)
    ours = {r["shape"]: int(r["F"]) for r in rows if r["method"] == "pdt"}
    qem_f = {r["shape"]: int(r["F"]) for r in rows if r["method"] == "qem"}
    assert all(qem_f[s] <= ours[s] for s in ours), "baselines get PDT's face count"
    assert all(np.isfinite(float(r["CD"])) for r in rows)


# --- the oracle row: PDT's pipeline with a perfect denoiser ----------------------------------------

def test_oracle_keypoints_are_the_artist_vertices_that_enough_points_reach(trained_tiny):
    from pdt import api
    from pdt.remesh.baselines import oracle_keypoints, oracle_reference
    from pdt.geometry.densify import densify
    from pdt.geometry.io import Mesh

    box = trimesh.creation.box(extents=(0.8, 0.6, 0.4))
    artist = np.asarray(box.vertices)
    dense = Mesh(*densify(artist, np.asarray(box.faces), resolution=48))
    kp = oracle_keypoints(dense, artist, threshold=0.02, min_cluster=1, num_points=2048)
    # every corner is some reference point's nearest vertex; the clusters sit exactly on the corners
    assert len(kp) == 8
    np.testing.assert_allclose(np.sort(kp, axis=0), np.sort(artist, axis=0), atol=1e-12)
    # a vertex that fewer than min_cluster points reach is lost, whatever a network would do
    counts = np.bincount(cKDTree(artist).query(oracle_reference(dense, 2048))[1], minlength=8)
    kept = oracle_keypoints(dense, artist, threshold=0.02, min_cluster=int(np.median(counts)) + 1, num_points=2048)
    assert len(kept) == int((counts >= np.median(counts) + 1).sum()) < 8
    # the reference points are those pdt.sample draws with the same seed
    _, model, _ = trained_tiny
    res = api.sample(model, dense, num_points=256, steps=2, seed=3)
    np.testing.assert_allclose(oracle_reference(dense, 256, seed=3), res.reference, atol=1e-9)


def test_cli_evaluate_remesh_oracle_without_a_checkpoint(tmp_path):
    report = tmp_path / "oracle.md"
    r = pdt("evaluate", "remesh", "--data", LOWPOLY / "kenney" / "Castle_Kit_1.0", "--limit", "2", "--baseline", "oracle",
            "--baseline", "qem", "--baseline", "refsnap", "--resolution", "48", "--points", "2048", "--min-cluster", "3", "--threshold", "0.015",
            "--max-error", "0", "-o", report, "--quiet")
    assert r.returncode == 0, r.stderr
    text = report.read_text()
    assert "| oracle |" in text and "perfect denoiser" in text and "at least 3 points" in text
    assert "| refsnap |" in text and "only the keypoints at corners of the input are kept" in text
    rows = list(csv.DictReader(open(report.with_suffix(".csv"))))
    every = tmp_path / "every.md"
    r = pdt("evaluate", "remesh", "--data", LOWPOLY / "kenney" / "Castle_Kit_1.0", "--limit", "2", "--baseline", "refsnap",
            "--resolution", "48", "--points", "2048", "--min-cluster", "3", "--threshold", "0.015", "--all-keypoints",
            "--max-error", "0", "-o", every, "--quiet")
    assert r.returncode == 0, r.stderr
    assert "every keypoint is kept" in every.read_text()
    filtered = {r["shape"]: int(r["V"]) for r in rows if r["method"] == "refsnap"}
    unfiltered = {r["shape"]: int(r["V"]) for r in csv.DictReader(open(every.with_suffix(".csv")))}
    assert all(filtered[s] <= unfiltered[s] for s in filtered) and sum(filtered.values()) < sum(unfiltered.values())
    oracle = {r["shape"]: r for r in rows if r["method"] == "oracle"}
    qem_f = {r["shape"]: int(r["F"]) for r in rows if r["method"] == "qem"}
    assert len(oracle) == 2 and all(qem_f[s] <= int(oracle[s]["F"]) for s in oracle), "QEM gets the oracle's face count"
    # its vertices are input vertices snapped from artist vertices: most lie on one
    assert all(float(r["artist_precision"]) >= 0.9 and float(r["artist_recall"]) >= 0.8 for r in oracle.values()), oracle


def test_builtin_checkpoint_remeshes_a_held_out_mesh(tmp_path):
    """`pdt remesh` without --checkpoint uses the shipped model. It was trained without the test
    split; on a held-out shipped mesh, densified, it must recover artist vertices and beat the
    same pipeline with keypoints drawn at random on the surface."""
    from pdt.shipped import builtin_checkpoint
    from pdt.data.artist import find_meshes, load_artist_mesh, split_by_file
    from pdt.evaluation.metrics import keypoint_recovery
    from pdt.geometry.densify import densify
    from pdt.geometry.io import Mesh, save_mesh

    ckpt = builtin_checkpoint("remesh")
    model = pdt_api.load(ckpt)
    assert model.config.sample.steps == 25 and model.step > 0
    test = split_by_file(find_meshes(LOWPOLY), seed=0, test_fraction=0.1, root=LOWPOLY)["test"]
    shape = load_artist_mesh(next(p for p in test if p.name == "benchCushion.glb"))
    dense = Mesh(*densify(shape.vertices, shape.faces, resolution=64))
    path = tmp_path / "dense.obj"
    save_mesh(path, dense)
    r = pdt("remesh", path, "-o", tmp_path / "low.obj", "--max-error", "0")  # no --checkpoint; keypoints alone
    assert r.returncode == 0, r.stderr
    assert "built-in" in r.stderr
    low = load_mesh(tmp_path / "low.obj", require_faces=True)
    assert _subset(low.vertices, dense.vertices, 1e-6)
    got = keypoint_recovery(low.vertices, shape.targets, 0.02)
    rng = np.random.default_rng(0)
    chance = remesh(dense, keypoints=dense.vertices[rng.choice(len(dense.vertices), len(low.vertices), replace=False)],
                    max_error=0)
    base = keypoint_recovery(chance.mesh.vertices, shape.targets, 0.02)
    print(f"benchCushion: {len(low.vertices)} vertices, {got} against random keypoints {base}")
    assert got["recall"] >= 0.5 and got["recall"] > 2 * base["recall"], (got, base)
    # only keypoints at corners are kept: most output vertices sit on an artist vertex
    assert got["precision"] >= 0.5 and got["precision"] > 2 * base["precision"], (got, base)
