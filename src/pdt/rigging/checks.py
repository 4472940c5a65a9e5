"""Checks and small helpers shared by the rig readers and writers (`pdt.rigging.io`, `pdt.rigging.gltf`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.rigging.rig import Rig


def normalise_rows(w: np.ndarray) -> np.ndarray:
    """Each row of skin weights divided by its sum (a row summing to 0 stays 0)."""
    s = w.sum(axis=1, keepdims=True)
    return np.divide(w, s, out=np.zeros_like(w), where=s > 0)


def checked_weights(path: Path, rig: Rig) -> np.ndarray:
    """The rig's skin weights as float64; PdtError naming `path` if any is non-finite or negative."""
    w = np.asarray(rig.weights, dtype=np.float64)
    if not np.isfinite(w).all():
        raise PdtError(f"{path}: the rig's skin weights are not finite")
    if (w < 0).any():
        raise PdtError(f"{path}: the rig has negative skin weights")
    return w


def cycle_member(parents: np.ndarray) -> int | None:
    """Index of some joint on a parent cycle, or None when the parents form a forest."""
    j = len(parents)
    state = np.zeros(j, dtype=np.int8)  # 0 unvisited, 1 on the current path, 2 done
    for i in range(j):
        path, k = [], i
        while k >= 0 and state[k] == 0:
            state[k] = 1
            path.append(k)
            k = int(parents[k])
        if k >= 0 and state[k] == 1:
            return k
        for p in path:
            state[p] = 2
    return None
