"""Fixed data splits (pdt.data.splits): the shipped rigs-v1 split, its rule, and its use in training
and evaluation."""
import json
from pathlib import Path

import pytest

from pdt.data.splits import draw_split, family, load_split, split_names
from pdt.errors import PdtError
from real_data import FIXTURES, SHARED, has_shared, is_shared, roots


def test_rigs_v1_parts_are_disjoint_and_keep_families_together():
    s = load_split("rigs-v1")
    assert (len(s["train"]), len(s["val"]), len(s["test"])) == (38, 10, 22)
    side = {n: part for part, names in s.items() for n in names}
    assert len(side) == 70
    fams = {}
    for n, part in side.items():
        fams.setdefault(family(n), set()).add(part)
    assert all(len(parts) == 1 for parts in fams.values())
    assert side["quaternius_glb/platformer_game_pack/Character"] == side["quaternius_glb/platformer_game_pack/Character_Gun"]


def test_rigs_v1_is_what_its_rule_draws():
    """The committed file is the output of the rule it states, so nobody can have edited it by hand."""
    s = load_split("rigs-v1")
    names = sorted(n for part in s.values() for n in part)
    assert draw_split(names, n_test=22, n_val=10, salt="pdt-rigs-v1") == {k: sorted(v) for k, v in s.items()}


def test_split_files_are_checked(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"train": ["a"], "val": ["a"], "test": []}))
    with pytest.raises(PdtError, match="both"):
        load_split(bad)
    with pytest.raises(PdtError, match="no split"):
        load_split("no-such-split")
    ok = tmp_path / "ok.json"
    ok.write_text(json.dumps({"train": ["a", "b"], "val": [], "test": ["c"]}))
    assert split_names(["c", "x", "b", "a"], load_split(ok), "train") == ["b", "a"]


@pytest.mark.parametrize("rigs", roots("rigs"))
def test_rigged_loader_reads_the_split(rigs):
    """Every shared character lands in its part; the two under tests/fixtures in theirs (Shark train, Dolphin test)."""
    from pdt.data.rigged import find_rigged

    s = load_split("rigs-v1")
    here = {str(p.relative_to(rigs).with_suffix("")) for p in rigs.rglob("*.glb")}
    assert len(here) == (70 if is_shared(rigs) else 2)
    for part in ("train", "val", "test"):
        got = find_rigged(rigs, part, split_file="rigs-v1")
        assert sorted(str(p.relative_to(rigs).with_suffix("")) for p, _ in got) == sorted(here & set(s[part]))


def test_lowpoly_v1_parts_are_disjoint_and_the_eight_meshes_are_validation():
    s = load_split("lowpoly-v1")
    side = {n: part for part, names in s.items() for n in names}
    assert len(side) == sum(len(v) for v in s.values())
    assert len(s["test"]) >= 30 and len(s["val"]) >= 30
    test = s["test"]
    assert sum(n.startswith("lowpoly/kenney/") for n in test) >= 5
    assert sum("/quaternius/" in n for n in test) >= 20
    doc = json.loads((Path(__file__).parents[2] / "src/pdt/data/splits/lowpoly-v1.json").read_text())
    assert len(doc["eight_mesh_list"]) == 8 and all(side[n] == "val" for n in doc["eight_mesh_list"])
    assert side["lowpoly/kenney/Graveyard_Kit_0.2/gravestoneCrossLarge"] == "val"


def _lowpoly_data():
    out = [pytest.param(FIXTURES, id="fixtures")]
    if has_shared("lowpoly") and has_shared("lowpoly_extra"):
        out.append(pytest.param(SHARED, id="shared"))
    return out


@pytest.mark.parametrize("data", _lowpoly_data())
def test_lowpoly_v1_is_what_its_rule_draws(data):
    """Shared: the rule draws the committed file exactly. tests/fixtures (nine of its meshes): what the
    rule says of each mesh alone: one the shipped model trained on (train part of the hash split
    over its file name, at most 300 vertices) is in train, one of the eight meshes is in val."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("draw", Path(__file__).parents[2] / "benchmarks" /
                                                  "draw_lowpoly_split.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    doc = json.loads((Path(__file__).parents[2] / "src/pdt/data/splits/lowpoly-v1.json").read_text())
    if is_shared(data):
        assert mod.draw(data) == doc
        from pdt.data.splits import split_mesh_paths

        for part in ("train", "val", "test"):
            assert len(split_mesh_paths(data, "lowpoly-v1", part)) == len(doc[part])
        return
    from pdt.data.artist import split_by_file

    lowpoly = data / "lowpoly"
    counts = mod._manifest(lowpoly)
    assert len(counts) == 9
    side = {n: part for part in ("train", "val", "test") for n in doc[part]}
    held = {p.relative_to(lowpoly).as_posix() for p in
            split_by_file([lowpoly / f for f in counts], 0, 0.1, root=lowpoly)["test"]}
    seen = 0
    for f, vertices in counts.items():
        name = f"lowpoly/{Path(f).with_suffix('').as_posix()}"
        assert name in side, name
        if f not in held and vertices <= mod.SHIPPED_MAX_VERTICES:
            assert side[name] == "train", name
            seen += 1
        if name in doc["eight_mesh_list"]:
            assert f in held and side[name] == "val", name
    assert seen >= 3 and "lowpoly/kenney/Graveyard_Kit_0.2/gravestoneCrossLarge" in doc["eight_mesh_list"]


def test_parts_join_with_plus_for_the_final_refit(tmp_path):
    """'train+val' is the union of the two parts (in the order of the names given); a repeated or
    unknown part is refused, by the split helpers and by the training config alike."""
    from pdt.config import load_config
    from pdt.data.splits import split_mesh_paths

    ok = tmp_path / "ok.json"
    ok.write_text(json.dumps({"train": ["a", "b"], "val": ["d"], "test": ["c"]}))
    s = load_split(ok)
    assert split_names(["c", "d", "x", "b", "a"], s, "train+val") == ["d", "b", "a"]
    assert split_names(["c", "d", "b"], s, "val+test") == ["c", "d"]
    for bad in ("train+train", "train+", "everything", "train+bogus"):
        with pytest.raises(PdtError, match="joined by"):
            split_names(["a"], s, bad)
    for n in "abcd":
        (tmp_path / f"{n}.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert [p.stem for p in split_mesh_paths(tmp_path, ok, "test+train")] == ["c", "a", "b"]
    assert load_config("tiny-joints", ["data.split=train+val"]).data.split == "train+val"
    with pytest.raises(PdtError, match="joined by"):
        load_config("tiny-joints", ["data.split=train+train"])


@pytest.mark.parametrize("rigs", roots("rigs"))
def test_rigged_loader_reads_joined_parts(rigs):
    from pdt.data.rigged import find_rigged

    both = find_rigged(rigs, "train+val", split_file="rigs-v1")
    assert sorted(both) == sorted(find_rigged(rigs, "train", split_file="rigs-v1") +
                                  find_rigged(rigs, "val", split_file="rigs-v1"))
    assert len(both) == (48 if is_shared(rigs) else 1)
    hashed = find_rigged(rigs, "train+test", val_fraction=0.2)
    assert sorted(hashed) == sorted(find_rigged(rigs, "train", val_fraction=0.2) + find_rigged(rigs, "test", val_fraction=0.2))
    with pytest.raises(PdtError, match="joined by"):
        find_rigged(rigs, "val+val", split_file="rigs-v1")
