"""Skin weights a user can animate: on procedural characters, whose limbs are known by name, a limb
joint's weight stays on its own limb (never on the head or on another limb), and the skeleton pdt
builds from the joints roots at the pelvis."""
import numpy as np
import pytest

from pdt.data.characters import characters
from pdt.rigging.bones import connect_joints
from pdt.rigging.skinning import _closest_on_segments, skin_weights

LIMBS = {"biped": ("l_upper_arm", "r_upper_arm", "l_upper_leg", "r_upper_leg"),
         "quadruped": ("l_shoulder", "r_shoulder", "l_thigh", "r_thigh")}


def descendants(rig, name):
    out, todo = set(), [rig.names.index(name)]
    while todo:
        j = todo.pop()
        out.add(j)
        todo += [int(c) for c in np.flatnonzero(rig.parents == j)]
    return out


def bone_distances(shape, rig):
    """(V, B) distance of every vertex to every bone of the rig, and the bones (parent, child)."""
    bones = rig.bones
    d = np.stack([_closest_on_segments(shape.vertices, np.broadcast_to(rig.joints[p], shape.vertices.shape),
                                       np.broadcast_to(rig.joints[c], shape.vertices.shape))[1] for p, c in bones], 1)
    return d, bones


def leaks(kind, seed, local=True):
    """Largest weight a limb joint puts on the head or on another limb, over the limbs of one
    character rigged with its true skeleton (pdt's own tree may join touching paws; that is the
    skeleton's error, measured by the root test below, not the weights')."""
    (shape, truth), = characters(1, seed, kinds=[kind])
    w = skin_weights(shape.vertices, shape.faces, truth, local=local)
    src = np.arange(len(truth.joints))
    d, bones = bone_distances(shape, truth)
    region = bones[np.argmin(d, axis=1), 0]  # the joint driving each vertex's nearest bone
    head = descendants(truth, "head")
    limbs = {name: descendants(truth, name) for name in LIMBS[kind]}
    worst = 0.0
    for name, own in limbs.items():
        cols = [k for k in range(len(src)) if src[k] in own]
        others = set(head).union(*(s for n, s in limbs.items() if n != name))
        # vertices clearly of the head or another limb: nearer to it than half their distance to this
        # limb's bones (where two paws touch, the seam between them belongs to neither)
        near_own = d[:, np.isin(bones[:, 0], list(own))].min(axis=1)
        far = np.isin(region, list(others)) & (d.min(axis=1) < 0.5 * near_own)
        worst = max(worst, float(w[np.ix_(far, cols)].max()))
    return worst


@pytest.mark.parametrize("kind,seed", [("biped", 3), ("biped", 11), ("quadruped", 5), ("quadruped", 8)])
def test_limb_weights_stay_on_their_limb(kind, seed):
    worst = leaks(kind, seed)
    assert worst < 0.02, f"{kind} {seed}: a limb joint carries weight {worst:.3f} on the head or another limb"


def test_without_the_locality_rule_weights_leak():
    """The control: plain bone heat does spread limb weights onto the head or the other limbs."""
    assert max(leaks(kind, seed, local=False) for kind, seed in [("biped", 3), ("quadruped", 5)]) > 0.02


def test_root_at_the_pelvis():
    """From the true joints (positions only), the tree roots at the generator's hips on most bipeds
    and quadrupeds; the misses are characters whose touching legs the tree joins at the knees."""
    roots = [root_name(kind, seed) for kind in ("biped", "quadruped") for seed in range(10)]
    assert sum(r == "hips" for r in roots) >= 17, roots


def root_name(kind, seed):
    (shape, truth), = characters(1, seed, kinds=[kind])
    rig = connect_joints(truth.joints, shape.vertices, shape.faces)
    return truth.names[rig.meta["source_index"][rig.root]]


def test_root_rule_survives_joints_below_their_legs():
    """A branch joint at the floor whose two short 'legs' run upwards is no pelvis: the rule falls
    back to the tree centre instead of failing (it once took argmax of an empty list here)."""
    from pdt.rigging.bones import _pelvis

    p = np.array([[0, 0.0, 0], [0.1, 0.05, 0], [-0.1, 0.05, 0], [0, 0.5, 0], [0, 1.0, 0], [0, 1.5, 0]])
    edges = [(0, 1, 0.1), (0, 2, 0.1), (0, 3, 0.5), (3, 4, 0.5), (4, 5, 0.5)]
    verts = np.array([[0, -0.05, 0], [0, 1.6, 0], [0.2, 0.5, 0], [-0.2, 0.5, 0]] * 10, float)
    assert _pelvis(p, edges, verts) is None
