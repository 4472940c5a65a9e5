"""Typed configs: presets, dotted overrides, validation messages, JSON round trips."""
import json

import pytest

from pdt.config import Config, load_config, preset_names
from pdt.errors import PdtError


def test_presets_load_and_match_the_paper():
    assert {"tiny", "small", "paper-remesh", "paper-joints", "paper-lines"} <= set(preset_names())
    r = load_config("paper-remesh")
    assert (r.model.depth, r.model.heads, r.model.width, r.data.num_points) == (24, 12, 768, 8192)
    for name in ("paper-joints", "paper-lines"):
        c = load_config(name)
        assert (c.model.depth, c.model.heads, c.model.width, c.data.num_points) == (8, 8, 512, 2048)
    assert load_config("paper-joints").sample.sga == "inward"
    assert r.diffusion.schedule == "exponential" and r.diffusion.timesteps == 1000


@pytest.mark.parametrize("name", ["tiny", "small", "paper-remesh", "paper-joints", "paper-lines"])
def test_round_trip(name):
    c = load_config(name)
    assert Config.from_dict(json.loads(c.to_json())) == c
    assert c.preset == name


def test_overrides():
    c = load_config("tiny", ["train.steps=12", "diffusion.schedule=linear", "model.pvcnn_channels=[8,8]",
                             "train.precision=bfloat16", "data.rotate_up=true", "train.lr=0.01"])
    assert c.train.steps == 12 and c.diffusion.schedule == "linear" and c.model.pvcnn_channels == (8, 8)
    assert c.train.precision == "bfloat16" and c.data.rotate_up is True and c.train.lr == 0.01


@pytest.mark.parametrize("override,message", [
    ("train.steps=0", "train.steps must be >= 1"),
    ("model.heads=5", "divisible"),
    ("train.nope=1", "unknown config key 'train.nope'"),
    ("nope.x=1", "must be one of"),
    ("train.steps", "section.key=value"),
    ("train.steps=abc", "train.steps must be an integer"),
    ("diffusion.schedule=cosine", "diffusion.schedule must be one of"),
    ("diffusion.timesteps=10", "no geometric schedule"),
    ("data.rotate_up=1", "must be true or false"),
    ("model.output=x0", "model.output must be one of eps, ref-precond"),
    ("model.output=ref-offset", "model.output=ref-offset was removed"),
    ("train.loss_weighting=precond", "needs model.output=ref-precond"),
    ("data.densify=64", "data.densify applies to data.source meshes only"),
    ("data.densify=4", "data.densify must be 0"),
])
def test_validation_messages(override, message):
    with pytest.raises(PdtError, match=message):
        load_config("tiny", [override])


@pytest.mark.parametrize("section,key,default,other", [
    ("model", "attention_bias", "none", "distance"), ("model", "distance_max", 1000.0, 50.0),
    ("model", "attention_offsets", False, True), ("model", "pos_gate", False, True),
    ("model", "encoder_depth", 0, 2), ("model", "local_normals", 0, 16), ("train", "input_perturbation", 0.0, 0.1)])
def test_removed_keys_at_their_default_are_dropped_and_otherwise_refused(section, key, default, other):
    """The probes removed after git tag probes-last: a stored config (an older checkpoint's) carrying
    one at its default loads as if it were absent; any other value is a PdtError naming the key."""
    base = load_config("tiny")
    d = base.to_dict()
    assert key not in d[section]
    d[section][key] = default
    assert Config.from_dict(d) == base
    assert load_config("tiny", [f"{section}.{key}={json.dumps(default)}"]) == base
    d[section][key] = other
    with pytest.raises(PdtError, match=rf"{section}\.{key}=.* was removed .*probes-last"):
        Config.from_dict(d)
    with pytest.raises(PdtError, match=rf"{section}\.{key}"):
        load_config("tiny", [f"{section}.{key}={json.dumps(other)}"])


def test_config_file(tmp_path):
    p = tmp_path / "mine.json"
    p.write_text(json.dumps({"model": {"width": 64, "heads": 4}, "train": {"steps": 3}}))
    c = load_config(str(p))
    assert c.model.width == 64 and c.train.steps == 3 and c.preset == "mine"
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(PdtError, match="not valid JSON"):
        load_config(str(tmp_path / "bad.json"))
    with pytest.raises(PdtError, match="no preset or config file"):
        load_config("does-not-exist")
