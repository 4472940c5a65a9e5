"""The skeleton type shared by every rigging module: joints, a bone tree, optional skin weights."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pdt.errors import PdtError


@dataclass
class Rig:
    """A skeleton in the coordinates of its mesh.

    names: J joint names (unique).
    joints: (J, 3) float64 joint positions (rest pose).
    parents: (J,) int64, the parent joint index of each joint, -1 for the single root.
    deforming: (J,) bool, True where some vertex has a non-zero skin weight (all True if unknown).
    weights: (V, J) float64 skin weights of the mesh vertices (rows sum to 1), or None.
    """

    names: list[str]
    joints: np.ndarray
    parents: np.ndarray
    deforming: np.ndarray | None = None
    weights: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.joints = np.asarray(self.joints, dtype=np.float64).reshape(-1, 3)
        self.parents = np.asarray(self.parents, dtype=np.int64).reshape(-1)
        j = len(self.joints)
        self.names = [str(n) for n in self.names]
        if len(self.names) != j or len(self.parents) != j:
            raise PdtError(f"rig: {len(self.names)} names, {j} joints and {len(self.parents)} parents do not match")
        if len(set(self.names)) != j:
            raise PdtError("rig: joint names are not unique")
        if not np.isfinite(self.joints).all():
            raise PdtError("rig: joint positions are not finite")
        if j and ((self.parents < -1) | (self.parents >= j)).any():
            raise PdtError("rig: parent index out of range")
        if self.deforming is None:
            self.deforming = np.ones(j, dtype=bool)
        self.deforming = np.asarray(self.deforming, dtype=bool).reshape(-1)
        if self.weights is not None:
            self.weights = np.asarray(self.weights, dtype=np.float64)
            if self.weights.ndim != 2 or self.weights.shape[1] != j:
                raise PdtError(f"rig: weights must be (V, {j}), got {self.weights.shape}")

    @property
    def root(self) -> int:
        roots = np.flatnonzero(self.parents < 0)
        if len(roots) != 1:
            raise PdtError(f"rig: expected one root joint, found {len(roots)}")
        return int(roots[0])

    @property
    def bones(self) -> np.ndarray:
        """(J - 1, 2) int64 (parent, child) pairs."""
        child = np.flatnonzero(self.parents >= 0)
        return np.stack([self.parents[child], child], axis=1)

    def validate_tree(self) -> None:
        """Raise PdtError unless the parents form one tree rooted at `root` (no cycles)."""
        root = self.root
        j = len(self.joints)
        depth = np.full(j, -1)
        depth[root] = 0
        for i in range(j):
            seen, k = [], i
            while depth[k] < 0:
                seen.append(k)
                k = self.parents[k]
                if k < 0 or len(seen) > j:
                    raise PdtError("rig: the bone hierarchy has a cycle or a second root")
            for s in reversed(seen):
                depth[s] = depth[self.parents[s]] + 1


def merge_close_joints(points: np.ndarray, tol: float = 0.0025) -> tuple[np.ndarray, np.ndarray]:
    """Merge points closer than `tol` (connected components of the tol-graph, so chains merge).

    points: (J, 3). Returns (merged (K, 3) float64: each group's mean, in order of each group's
    first member; labels (J,) int64: the group of each input point). RigNet stores duplicated
    roots (root_dup_k) and artist rigs stack helper joints, hence the method notes' tol = 0.0025
    in the unit-box frame.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    pairs = cKDTree(p).query_pairs(tol, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p), len(p)))
    _, comp = connected_components(g, directed=False)
    # relabel in order of first occurrence
    _, first = np.unique(comp, return_index=True)
    order = np.argsort(first)
    relabel = np.empty_like(order)
    relabel[order] = np.arange(len(order))
    labels = relabel[comp].astype(np.int64)
    k = len(order)
    merged = np.zeros((k, 3))
    np.add.at(merged, labels, p)
    merged /= np.bincount(labels, minlength=k)[:, None]
    return merged, labels
