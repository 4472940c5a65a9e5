"""New poses of a skinned character by linear blend skinning (training augmentation, not in the paper).

Few real rigged characters exist to train on (38 in the `rigs-v1` train split), and a network shown
the same 38 poses many times learns them no better than unseen characters. `reposed` turns one
character into another of the same anatomy: every joint but the root turns about its rest position
by a random rotation (a uniform random axis, an angle uniform in [0, max_angle]), the rotations are
chained down the bone tree (forward kinematics), and the mesh follows by linear blend skinning with
the artist's own weights. The joints move with their parents, so the targets stay the true joints
of the new pose.
"""
from __future__ import annotations

import zlib

import numpy as np
from scipy.spatial.transform import Rotation

from pdt.data.shape import Shape
from pdt.errors import PdtError
from pdt.geometry.normalize import fit_unit_box
from pdt.rigging.rig import Rig, merge_close_joints


def parents_first(parents: np.ndarray) -> list[int]:
    """The joint indices ordered so that every joint comes after its parent (raises on a cycle)."""
    children: dict[int, list[int]] = {}
    for j, p in enumerate(parents):
        children.setdefault(int(p), []).append(j)
    order, stack = [], list(reversed(children.get(-1, [])))
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children.get(j, [])))
    if len(order) != len(parents):
        raise PdtError("repose: the bone hierarchy is not a tree")
    return order


def pose_transforms(rig: Rig, rotations: np.ndarray) -> np.ndarray:
    """(J, 4, 4) world transforms of the joints when joint j turns by rotations[j] (3x3) about its
    rest position, each turn carried by the joint's descendants."""
    out = np.zeros((len(rig.joints), 4, 4))
    for j in parents_first(rig.parents):
        local = np.eye(4)
        local[:3, :3] = rotations[j]
        local[:3, 3] = rig.joints[j] - rotations[j] @ rig.joints[j]
        p = rig.parents[j]
        out[j] = local if p < 0 else out[p] @ local
    return out


def reposed(shape: Shape, rig: Rig, rng: np.random.Generator, max_angle: float, merge_tol: float,
            name: str | None = None) -> Shape:
    """`shape` (a rigged character in the unit box, with `rig` in the same frame and skin weights for
    its vertices) in a random new pose, normalised into the unit box again; targets are the posed
    deforming joints, near-duplicates merged as for the rest pose."""
    if rig.weights is None or rig.weights.shape[0] != len(shape.vertices):
        raise PdtError(f"{shape.name}: reposing needs skin weights for every vertex")
    j = len(rig.joints)
    axes = rng.normal(size=(j, 3))
    axes /= np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-12)
    angles = rng.uniform(0.0, np.radians(max_angle), size=j)
    angles[rig.parents < 0] = 0.0  # the root keeps the character's orientation
    g = pose_transforms(rig, Rotation.from_rotvec(axes * angles[:, None]).as_matrix())
    v = shape.vertices
    blended = np.einsum("vj,jab->vab", rig.weights, g[:, :3])  # (V, 3, 4) per-vertex blended transform
    vertices = np.einsum("vab,vb->va", blended[:, :, :3], v) + blended[:, :, 3]
    joints = np.einsum("jab,jb->ja", g[:, :3, :3], rig.joints) + g[:, :3, 3]
    deforming = joints[rig.deforming] if rig.deforming.any() else joints
    targets, _ = merge_close_joints(deforming, merge_tol)
    norm = fit_unit_box(vertices)
    return Shape(norm.apply(vertices), shape.faces, norm.apply(targets), name or f"{shape.name}#pose")


def reposed_variants(characters: list[tuple[Shape, Rig]], count: int, max_angle: float, seed: int,
                     merge_tol: float) -> list[Shape]:
    """`count` reposed copies of each character, each from its own random stream (seed, the name's
    CRC-32, copy), so that a character's variants do not depend on which others are loaded."""
    out = []
    for shape, rig in characters:
        for k in range(count):
            rng = np.random.default_rng([int(seed), zlib.crc32(shape.name.encode()), k])
            out.append(reposed(shape, rig, rng, max_angle, merge_tol, name=f"{shape.name}#pose{k}"))
    return out
