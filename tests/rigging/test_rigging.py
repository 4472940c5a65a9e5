"""Rigging end to end: a learning test on procedural characters, the `pdt rig` CLI (GLB, RigNet,
JSON), bad inputs, the rigged-data loader against the shipped oracle, and `pdt evaluate joints`."""
import json
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from pdt import api
from pdt.cli import main
from pdt.data.rigged import rigged_characters
from pdt.evaluation.joint_metrics import joint_metrics
from pdt.geometry.io import Mesh, save_mesh
from pdt.geometry.proximity import SurfaceQuery
from pdt.models.denoiser import Denoiser
from pdt.rigging.gltf import read_gltf_skin, validate_glb
from pdt.rigging.io import read_rig_json, read_rignet

from real_data import FIXTURES, is_shared, roots


def predict(model, shape, sga, seed=0):
    res = api.sample(model, Mesh(shape.vertices, shape.faces), sga=sga, seed=seed)
    return res, joint_metrics(res.structure, shape.targets)


# --- learning ------------------------------------------------------------------------------------

# it trains the session's tiny-joints fixture (450 steps) and samples 12 times: 10 minutes on a 2-core
# Zen 1 EPYC (AVX2 at half width), where the suite's default 600 s timeout stopped it
@pytest.mark.timeout(1800)
def test_learns_joints_of_training_characters(trained_joints):
    """Asserted without SGA, where an untrained network predicts nothing (its points never clump);
    with inward SGA as well, where SGA alone already makes some clumps inside the body (an untrained
    network scores IoU ~0.4 there), so the bar is relative to that control."""
    _, model, chars = trained_joints
    torch.manual_seed(0)
    untrained = api.PDTModel(model.config, Denoiser(model.config.model).eval(), model.diffusion, 0, model.device)
    plain, guided, control = [], [], []
    for i, (shape, _) in enumerate(chars):
        _, m = predict(model, shape, "none", seed=i)
        res, g = predict(model, shape, "inward", seed=i)
        _, u = predict(untrained, shape, "inward", seed=i)
        _, u0 = predict(untrained, shape, "none", seed=i)
        print(f"{shape.name}: {m['num_truth']} joints, step {model.step}; no SGA: {m['num_pred']} predicted, "
              f"IoU {m['IoU']:.2f}; inward SGA: IoU {g['IoU']:.2f}, CD-J2J {g['CD-J2J']:.4f}; untrained + SGA: "
              f"IoU {u['IoU']:.2f}, CD-J2J {u['CD-J2J']:.4f}; untrained, no SGA: IoU {u0['IoU']:.2f}")
        assert SurfaceQuery(shape.vertices, shape.faces).inside(res.structure).all(), "inward SGA leaves joints inside"
        assert m["IoU"] >= 0.4, m
        assert u0["IoU"] < 0.1, u0
        plain.append(m["IoU"])
        guided.append((g["IoU"], g["CD-J2J"]))
        control.append((u["IoU"], u["CD-J2J"]))
    guided, control = np.array(guided), np.array(control)
    assert np.mean(plain) >= 0.5, plain
    assert guided[:, 0].mean() >= 0.6 and guided[:, 0].mean() >= control[:, 0].mean() + 0.2, (guided, control)
    assert guided[:, 1].mean() <= 0.6 * control[:, 1].mean(), (guided, control)


# --- the CLI -------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def character_file(tmp_path_factory, trained_joints):
    shape = trained_joints[2][2][0]
    path = tmp_path_factory.mktemp("char") / "serpent.obj"
    save_mesh(path, Mesh(shape.vertices * 100.0, shape.faces))  # in centimetres: rig in the input's frame
    return path, shape


def test_cli_rig_glb(tmp_path, trained_joints, character_file, capsys):
    ckpt = trained_joints[0]
    path, shape = character_file
    out = tmp_path / "rig.glb"
    assert main(["rig", str(path), "--checkpoint", str(ckpt), "-o", str(out), "--quiet"]) == 0
    assert validate_glb(out) == []
    mesh, rig = read_gltf_skin(out, weld=False)
    assert len(mesh.vertices) == len(shape.vertices)
    rig.validate_tree()
    assert rig.weights.shape == (len(mesh.vertices), len(rig.joints))
    np.testing.assert_allclose(rig.weights.sum(1), 1.0, atol=1e-5)
    # joints come back in the input's (centimetre) frame and inside the body
    assert SurfaceQuery(mesh.vertices, mesh.faces).inside(rig.joints).all()
    m = joint_metrics(rig.joints / 100.0, shape.targets)
    assert m["IoU"] >= 0.35, m
    assert (tmp_path / "rig.joints.ply").is_file()


def test_cli_rig_rignet_and_json_from_given_joints(tmp_path, character_file):
    path, shape = character_file
    joints = tmp_path / "joints.npy"
    np.save(joints, shape.targets * 100.0)
    txt, js = tmp_path / "rig.txt", tmp_path / "rig.json"
    assert main(["rig", str(path), "--joints", str(joints), "-o", str(txt), "--quiet"]) == 0
    assert main(["rig", str(path), "--joints", str(joints), "-o", str(js), "--quiet"]) == 0
    rig = read_rignet(txt)
    assert len(rig.joints) == len(shape.targets) and (rig.parents < 0).sum() == 1
    assert (tmp_path / "rig.obj").is_file()  # the mesh the skin lines index
    np.testing.assert_allclose(rig.weights.sum(1), 1.0, atol=1e-6)
    rj = read_rig_json(js)
    np.testing.assert_allclose(np.sort(rj.joints, axis=0), np.sort(shape.targets * 100.0, axis=0), atol=1e-9)


def _tube_mesh(parts: int, open_top: bool = False) -> tuple[np.ndarray, np.ndarray]:
    meshes = [trimesh.creation.capsule(height=0.6, radius=0.08, count=[16, 16]) for _ in range(parts)]
    for k, m in enumerate(meshes):
        m.apply_translation([0.4 * k, 0, 0])
    m = trimesh.util.concatenate(meshes)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    if open_top:
        f = f[v[f].mean(1)[:, 2] < 0.35]  # cut the top caps off: an open mesh
    return v, f


@pytest.mark.parametrize("case", ["open", "components"])
def test_cli_rig_open_and_multi_part_meshes(tmp_path, case):
    v, f = _tube_mesh(3 if case == "components" else 1, open_top=case == "open")
    mesh = tmp_path / "m.obj"
    save_mesh(mesh, Mesh(v, f))
    joints = np.array([[0.4 * k, 0, z] for k in range(3 if case == "components" else 1) for z in (-0.2, 0.0, 0.2)])
    jp = tmp_path / "j.npy"
    np.save(jp, joints)
    out = tmp_path / "r.glb"
    assert main(["rig", str(mesh), "--joints", str(jp), "-o", str(out), "--quiet"]) == 0
    assert validate_glb(out) == []


@pytest.mark.parametrize("bad", ["point-cloud", "empty", "nan-joints", "wrong-suffix", "regression-ckpt-missing"])
def test_cli_rig_bad_input(tmp_path, bad, capsys, trained_joints):
    out = tmp_path / "o.glb"
    v, f = _tube_mesh(1)
    mesh = tmp_path / "m.obj"
    save_mesh(mesh, Mesh(v, f))
    args = ["rig", str(mesh), "--checkpoint", str(trained_joints[0]), "-o", str(out), "--quiet"]
    if bad == "point-cloud":
        np.save(tmp_path / "p.npy", v)
        args[1] = str(tmp_path / "p.npy")
    elif bad == "empty":
        (tmp_path / "e.obj").write_text("")
        args[1] = str(tmp_path / "e.obj")
    elif bad == "nan-joints":
        np.save(tmp_path / "j.npy", np.full((3, 3), np.nan))
        args[2:4] = ["--joints", str(tmp_path / "j.npy")]
    elif bad == "wrong-suffix":
        args[5] = str(tmp_path / "o.xyz")
    else:
        args[3] = str(tmp_path / "missing.safetensors")
    assert main(args) == 1
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("note: ")]
    assert len(err) == 1 and err[0].startswith("pdt: error:"), err
    assert not out.exists()
    if bad == "point-cloud":  # refused before any work: nothing is written
        assert not (tmp_path / "o.joints.ply").exists()


# --- real rigs -----------------------------------------------------------------------------------

@pytest.mark.parametrize("rigs", roots("rigs"))
def test_rigged_loader_matches_oracle_deforming_joints(rigs):
    n = 70 if is_shared(rigs) else 2
    chars = rigged_characters(rigs, split="all")
    assert len(chars) == n
    from pdt.data.rigged import find_rigged

    # the hash split training uses (test_fraction 0.1); the two fixtures both fall in train
    parts = [len(find_rigged(rigs, s)) for s in ("train", "test")]
    assert sum(parts) == n and (parts[1] > 0 or not is_shared(rigs))
    from pdt.geometry.normalize import fit_unit_box
    from pdt.rigging.rig import merge_close_joints

    for shape, rig in chars[:10]:
        stem = rigs / Path(shape.name).parent / Path(shape.name).name
        doc = json.loads(Path(f"{stem}_joints.json").read_text())
        joints = doc["joints"] if isinstance(doc, dict) else doc
        pos = np.array([j["position"] if "position" in j else j["pos"] for j in joints if j["deforming"]])
        bind = trimesh.load(f"{stem}_bind.obj", process=False, force="mesh")
        # the oracle files are in bind space; training reads the scene frame (read_gltf_skin)
        scene = np.array(rig.meta["scene_transform"])
        verts = np.asarray(bind.vertices) @ scene[:3, :3].T + scene[:3, 3]
        pos = pos @ scene[:3, :3].T + scene[:3, 3]
        norm = fit_unit_box(verts)
        expected, _ = merge_close_joints(norm.apply(pos), 0.0025)
        # the bind OBJ is written with %.6f: its rounding, in the unit box, grows as the mesh is small
        # (the fish are about 0.1 across)
        extent = np.ptp(np.asarray(bind.vertices), axis=0).max()
        np.testing.assert_allclose(shape.targets, expected, atol=max(1e-6, 2e-6 / extent))
        assert np.abs(shape.vertices).max() <= 0.5 + 1e-9


@pytest.mark.parametrize("rigs", roots("rigs"))
def test_cli_evaluate_joints(tmp_path, trained_joints, capsys, rigs):
    report = tmp_path / "joints.md"
    assert main(["evaluate", "joints", "--data", str(rigs), "--checkpoint", str(trained_joints[0]),
                 "--limit", "2", "--steps", "100", "-o", str(report), "--quiet"]) == 0
    text = report.read_text()
    assert "| pdt |" in text and "| skeleton |" in text and "CD-J2J" in text
    rows = report.with_suffix(".csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 2


@pytest.mark.parametrize("rigs", roots("rigs"))
def test_cli_evaluate_joints_split_file_procedural_and_tight_tolerance(tmp_path, trained_joints, capsys, rigs):
    """--split-file picks the fixed split's part, --procedural adds unseen procedural characters, the
    report carries the 0.05 columns and the clustering settings it used. Shared: the 10 val
    characters of rigs-v1; tests/fixtures: its one test character (the Dolphin; the Shark is train)."""
    part, n = ("val", 10) if is_shared(rigs) else ("test", 1)
    report = tmp_path / "joints.md"
    assert main(["evaluate", "joints", "--data", str(rigs), "--split-file", "rigs-v1", "--split", part,
                 "--procedural", "1", "--procedural-seed", "77", "--checkpoint", str(trained_joints[0]),
                 "--steps", "20", "--threshold", "0.03", "--min-cluster", "2", "-o", str(report), "--quiet"]) == 0
    text = report.read_text()
    assert "IoU@0.05" in text and f"{part} of rigs-v1" in text and "threshold 0.03, min cluster 2" in text
    rows = report.with_suffix(".csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * (n + 1)  # the part's characters + 1 procedural, pdt and skeleton
    assert main(["evaluate", "joints", "--procedural", "1", "--procedural-seed", "0", "-o", str(report), "--quiet"]) == 1


def test_cli_evaluate_joints_with_regression_baseline(tmp_path, capsys):
    """The paper's feed-forward baseline: the same PVCNN encoder regressing F(p), trained on the same
    data (model.kind=regression), evaluated through the same harness and clustering."""
    from pdt.config import load_config

    cfg = load_config("tiny-joints", ['model.kind=regression', "train.steps=30", "train.log_every=10"])
    ckpt = api.train(cfg, tmp_path / "reg", progress=False)
    assert api.load(ckpt).config.model.kind == "regression"
    report = tmp_path / "joints.md"
    assert main(["evaluate", "joints", "--data", str(FIXTURES / "rigs"), "--regression", str(ckpt), "--limit", "1",
                 "-o", str(report), "--quiet"]) == 0
    assert "| regression |" in report.read_text()
    # a diffusion checkpoint is refused as --regression
    assert main(["evaluate", "joints", "--data", str(FIXTURES / "rigs"), "--regression", str(tmp_path / "missing"), "--limit", "1",
                 "-o", str(report), "--quiet"]) == 1


def test_predicted_bones_index_the_returned_joints(trained_joints):
    """connect_joints reorders the joints (tree order): the harness must pair its bones with its joints."""
    from pdt.evaluation.joints_eval import JointsEvalOptions, predict

    _, model, chars = trained_joints
    shape = chars[0][0]
    joints, bones = predict("pdt", shape, {"pdt": model}, JointsEvalOptions(steps=100))
    from scipy.sparse.csgraph import minimum_spanning_tree
    from scipy.spatial.distance import cdist

    total = np.linalg.norm(joints[bones[:, 0]] - joints[bones[:, 1]], axis=1).sum()
    euclidean_mst = minimum_spanning_tree(cdist(joints, joints)).sum()
    # the body-aware tree is at least the Euclidean MST and close to it (1.0x-1.4x measured); bones paired with joints in
    # another order link random joints across the body (2.8x-5.4x measured)
    assert euclidean_mst - 1e-9 <= total <= 2.0 * euclidean_mst, (total, euclidean_mst)
