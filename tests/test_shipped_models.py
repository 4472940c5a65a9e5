"""The joints and lines models that ship with pdt: their provenance, `pdt rig` / `pdt lines` with no
--checkpoint end to end on procedural shapes none of them trained on (training uses seed 0), a bar
on what they learned, the refusal of another task's checkpoint, and `pdt demo`."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from safetensors import safe_open

from pdt import api
from pdt.checkpoint import checkpoint_info
from pdt.shipped import BUILTIN, builtin_checkpoint, checkpoint_task
from pdt.data.characters import characters
from pdt.data.procedural_garments import garment_shapes_procedural
from pdt.evaluation.joint_metrics import joint_metrics
from pdt.evaluation.line_metrics import line_metrics
from pdt.geometry.io import Mesh, load_points_ply, save_mesh
from pdt.lines.polyline_io import read_polylines
from pdt.rigging.gltf import read_gltf_skin, validate_glb

SRC = Path(__file__).parents[1] / "src"
UNSEEN = 1_000_000  # procedural seeds far from training's seed 0


def pdt(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="2")
    return subprocess.run([sys.executable, "-m", "pdt.cli", *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=900)


@pytest.mark.parametrize("task", ["rig", "lines"])
def test_shipped_checkpoint_provenance(task):
    path = builtin_checkpoint(task)
    assert path.stat().st_size < 20e6
    model = api.load(path)
    assert checkpoint_task(model.config) == task
    info = checkpoint_info(path)
    assert info["precision"] == "float16" and info["step"] == model.step > 0
    assert info["recipe"].startswith("pdt train ") and f"train.steps={model.step}" in info["recipe"]
    assert "max_minutes" not in info["recipe"]  # fixed step counts, never a time budget
    assert info["data"] and info["commit"] and info["wall_s"] > 0 and np.isfinite(info["final_loss"])
    with safe_open(str(path), framework="pt") as f:
        dtypes = {str(f.get_tensor(k).dtype) for k in f.keys()}
    assert "torch.float16" in dtypes and "torch.float32" not in dtypes


@pytest.fixture(scope="module")
def unseen_characters():
    return [characters(1, UNSEEN + 7, kinds=[k])[0] for k in ("biped", "quadruped")]


def test_pdt_rig_without_checkpoint(unseen_characters, tmp_path):
    """The shipped model rigs unseen procedural characters with its default settings: a valid GLB
    and joints close to the true ones (IoU at 0.1 well above the third that random
    points inside the body score)."""
    ious = []
    for i, (shape, truth) in enumerate(unseen_characters):
        mesh = tmp_path / f"char{i}.obj"
        save_mesh(mesh, Mesh(shape.vertices * 50.0, shape.faces))  # not in the unit box: outputs come back here
        out = tmp_path / f"char{i}.glb"
        r = pdt("rig", mesh, "-o", out)
        assert r.returncode == 0, r.stderr
        assert "built-in" in r.stderr
        assert validate_glb(out) == []
        joints, _ = load_points_ply(out.with_suffix(".joints.ply"))
        m = joint_metrics(joints / 50.0, shape.targets, tolerance=0.1)
        print(f"{shape.name}: {len(joints)} joints for {len(shape.targets)}, IoU {m['IoU']:.2f}, "
              f"precision {m['precision']:.2f}, recall {m['recall']:.2f}")
        ious.append(m["IoU"])
        _, skinned = read_gltf_skin(out)
        assert len(skinned.joints) == len(joints)
        root = joints[0] / 50.0  # the joints file lists the rig's joints, root first
        hips = truth.joints[truth.names.index("hips")]
        # not asserted: on predicted joints the pelvis rule can pick a joint beside the hips (the
        # rule itself is tested on true joints in test_skin_locality.py)
        print(f"  root {np.linalg.norm(root - hips):.3f} from the hips")
    assert min(ious) >= 0.35 and np.mean(ious) >= 0.5, ious  # measured: 0.78 (biped), 0.50 (quadruped) with joints-realmix-tv at threshold 0.015 (0.78, 0.52 at 0.01; 0.70, 0.45 with joints-realmix)


def test_pdt_lines_without_checkpoint(tmp_path):
    """The shipped model finds the seams of unseen procedural garments with its defaults: through the
    CLI on one, and on four (API) the network's points alone beat the sharp-edge baseline's mean
    F@0.02; the default pipeline (with the mesh's own boundaries) does better still."""
    from pdt.lines.baselines import sharp_edge_lines

    garments = [garment_shapes_procedural(1, UNSEEN + s)[0] for s in (3, 4, 5, 6)]
    g = garments[2]
    mesh = tmp_path / "garment.obj"
    save_mesh(mesh, Mesh(g.vertices, g.faces))
    out = tmp_path / "lines.obj"
    r = pdt("lines", mesh, "-o", out)
    assert r.returncode == 0, r.stderr
    assert "built-in" in r.stderr
    assert len(read_polylines(out)) >= 3
    pts, _ = load_points_ply(out.with_suffix(".points.ply"))
    f_cli = line_metrics(pts, g.targets, (0.02,))["F@0.02"]  # the garment is in the unit box already
    model = api.load(builtin_checkpoint("lines"))
    ours, net, sharp = [], [], []
    for g in garments:
        res = api.extract_lines(model, Mesh(g.vertices, g.faces))
        ours.append(line_metrics(res.points, g.targets, (0.02,))["F@0.02"])
        net.append(line_metrics(res.network_points, g.targets, (0.02,))["F@0.02"])
        base = sharp_edge_lines(g.vertices, g.faces, angle_deg=30.0, samples=2048, rng=0)
        sharp.append(line_metrics(base, g.targets, (0.02,))["F@0.02"])
    print(f"F@0.02 pdt {np.round(ours, 3)} (CLI {f_cli:.3f}), network alone {np.round(net, 3)}, "
          f"sharp {np.round(sharp, 3)}")
    assert abs(f_cli - ours[2]) < 1e-6  # the CLI and the API agree (same seed, same defaults)
    assert np.mean(net) >= 0.5 and np.mean(net) > np.mean(sharp) + 0.05, (net, sharp)
    assert np.mean(ours) > np.mean(net), (ours, net)


def test_another_tasks_checkpoint_is_refused(unseen_characters, tmp_path):
    shape, _ = unseen_characters[0]
    mesh = tmp_path / "c.obj"
    save_mesh(mesh, Mesh(shape.vertices, shape.faces))
    for verb, other, out in (("rig", "remesh", "o.glb"), ("lines", "rig", "o.obj"), ("remesh", "lines", "o.obj")):
        r = pdt(verb, mesh, "--checkpoint", builtin_checkpoint(other), "-o", tmp_path / out, "--quiet")
        lines = [s for s in r.stderr.strip().splitlines() if s.strip()]
        assert r.returncode == 1 and len(lines) == 1 and lines[0].startswith("pdt: error:"), r.stderr
        assert "model" in lines[0] and "needs" in lines[0]
        assert not (tmp_path / out).exists()


def test_builtin_table_names_existing_files():
    for task in BUILTIN:
        assert builtin_checkpoint(task).is_file()


def test_demo_runs_the_three_shipped_models(tmp_path):
    out = tmp_path / "demo"
    r = pdt("demo", "-o", out, "--steps", "10", "--quiet")
    assert r.returncode == 0, r.stderr
    for name in ("remeshed.obj", "remeshed.keypoints.ply", "character_rigged.glb", "character_rigged.joints.ply",
                 "garment_lines.obj", "garment_lines.points.ply", "demo.html", "demo.png",
                 "inputs/dense_shape.obj", "inputs/character.obj", "inputs/garment.obj"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert validate_glb(out / "character_rigged.glb") == []
    assert (out / "demo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = (out / "demo.html").read_text()
    for layer in ('"name":"mesh (remeshed.obj)"', '"name":"keypoints"', '"name":"joints"', '"name":"bones"',
                  '"name":"feature lines"'):
        assert layer in html, layer
    assert str(out / "demo.html") in r.stdout
