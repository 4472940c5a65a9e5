"""Training pairs (ref, x0): fresh surface samples of a shape and their matched targets.

Randomness. Every draw uses its own generator, `np.random.default_rng(key)` with
key = (seed, index, draw counter[, loader worker seed]):
  * the draw counter is per Dataset object and grows on every __getitem__, so drawing the same
    index twice gives different points (the paper's main augmentation);
  * in the main process (num_workers=0) the key involves nothing else, so a fixed `seed` and a
    fixed access order (shuffle=False, or a seeded sampler) reproduce the same stream;
  * inside a DataLoader worker the dataset is a copy whose counter restarts with every epoch,
    so the worker's seed (`torch.utils.data.get_worker_info().seed`, drawn by the loader from
    torch's RNG each epoch) is added to the key: epochs differ, and runs repeat after
    `torch.manual_seed`.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from pdt.data.shape import Shape
from pdt.errors import PdtError
from pdt.geometry.io import atomic_write
from pdt.geometry.normalize import fit_unit_box
from pdt.geometry.references import REFERENCES, place_references
from pdt.geometry.sampling import sample_surface
from pdt.matching import match


class ShapeDataset(torch.utils.data.Dataset):
    """Item i draws shape `i % len(shapes)` and returns a dict of float32 tensors:
    "ref" (N, 3) reference points on its surface, "x0" (N, 3) = F(ref), the nearest target
    of each reference point, "normals" (N, 3) unit face normals at the reference points.

    reference: "surface" (the paper), "medial" (each reference point moved to the middle of the
    body along its normal) or "snapped" (each moved onto the nearest sharp feature;
    `pdt.geometry.references`); the normals stay the surface's.
    rotate_up: augment by a random rotation about the up axis (y).
    scale_range: augment by a uniform random scale in (lo, hi).
    stretch: augment by an independent random scale per axis, log-uniform in [1/(1+stretch), 1+stretch]
        (other body proportions from few real characters; 0: off).
    mirror: augment by mirroring x with probability 1/2 (faces reversed, so normals stay outward).
    All of them transform the mesh and its targets alike; if the shape then leaves the unit box
    [-0.5, 0.5]^3, it is re-normalised into it. length: items per epoch (default len(shapes)).
    """

    def __init__(
        self,
        shapes: list[Shape],
        num_points: int,
        seed: int = 0,
        rotate_up: bool = False,
        scale_range: tuple[float, float] | None = None,
        length: int | None = None,
        reference: str = "surface",
        stretch: float = 0.0,
        mirror: bool = False,
    ):
        if not shapes:
            raise PdtError("dataset: no shapes given")
        if num_points < 1:
            raise PdtError(f"dataset: num_points must be >= 1, got {num_points}")
        if scale_range is not None and not (0 < scale_range[0] <= scale_range[1]):
            raise PdtError(f"dataset: scale_range must be 0 < lo <= hi, got {scale_range}")
        if not (np.isfinite(stretch) and stretch >= 0):
            raise PdtError(f"dataset: stretch must be a finite number >= 0, got {stretch}")
        if length is not None and length < 1:
            raise PdtError(f"dataset: length must be >= 1, got {length}")
        for s in shapes:
            if len(s.targets) == 0:
                raise PdtError(f"dataset: shape {s.name!r} has no target points")
        self.shapes = shapes
        self.num_points = int(num_points)
        self.seed = int(seed)
        self.rotate_up = rotate_up
        self.scale_range = scale_range
        self.stretch = float(stretch)
        self.mirror = bool(mirror)
        self.length = len(shapes) if length is None else int(length)
        if reference not in REFERENCES:
            raise PdtError(f"dataset: reference must be one of {', '.join(REFERENCES)}, got {reference!r}")
        self.reference = reference
        self._draws = 0

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        if not 0 <= i < self.length:
            raise IndexError(i)
        return self.draw(i % len(self.shapes), np.random.default_rng(self._key(i)))

    def draw(self, shape_index: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """One example of shape `shape_index` with all randomness from `rng` (used by the Trainer,
        which seeds `rng` from the global sample number so that resumed runs draw the same data)."""
        shape = self.shapes[shape_index]
        vertices, targets, faces = self._augment(shape, rng)
        ref, normals, _ = sample_surface(vertices, faces, self.num_points, rng)
        ref = place_references(self.reference, vertices, faces, ref, normals)
        x0, _ = match(ref, targets)
        return {
            "ref": torch.from_numpy(ref.astype(np.float32)),
            "x0": torch.from_numpy(x0.astype(np.float32)),
            "normals": torch.from_numpy(normals.astype(np.float32)),
        }

    def _key(self, i: int) -> list[int]:
        key = [self.seed, int(i), self._draws]
        self._draws += 1
        worker = torch.utils.data.get_worker_info()
        if worker is not None:
            key.append(int(worker.seed))
        return key

    def _augment(self, shape: Shape, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply the same random transform to vertices (V, 3) and targets (K, 3); returns them and the
        faces (reversed where the transform mirrors). Options that are off draw no random numbers, so
        existing runs draw the same data as before they existed."""
        vertices, targets, faces = shape.vertices, shape.targets, shape.faces
        if not self.rotate_up and self.scale_range is None and not self.stretch and not self.mirror:
            return vertices, targets, faces
        m = np.eye(3)
        if self.mirror and rng.random() < 0.5:
            m = np.diag([-1.0, 1.0, 1.0])
            faces = faces[:, ::-1]
        if self.stretch:
            m = np.diag(np.exp(rng.uniform(-1.0, 1.0, 3) * np.log1p(self.stretch))) @ m
        if self.rotate_up:
            a = rng.uniform(0.0, 2.0 * np.pi)
            c, s = np.cos(a), np.sin(a)
            m = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]) @ m
        if self.scale_range is not None:
            m = m * rng.uniform(*self.scale_range)
        vertices, targets = vertices @ m.T, targets @ m.T
        if np.abs(vertices).max() > 0.5 + 1e-9:
            norm = fit_unit_box(vertices)
            vertices, targets = norm.apply(vertices), norm.apply(targets)
        return vertices, targets, faces


CACHE_VERSION = 1


def cached_shapes(cache_path: str | os.PathLike, build_fn: Callable[[], list[Shape]]) -> list[Shape]:
    """Load shapes from the .npz at `cache_path`, or call `build_fn()`, save, and return them.

    The file holds concatenated arrays plus offsets (no pickles): vertices (sumV, 3) float64,
    faces (sumF, 3) int64 local to each shape, targets (sumK, 3) float64, *_offsets (S + 1,)
    int64, names (S,) unicode, version. Written atomically. A file that cannot be read raises
    PdtError (delete it to rebuild).
    """
    path = Path(cache_path)
    if path.exists():
        return _load_cache(path)
    shapes = build_fn()
    _save_cache(path, shapes)
    return shapes


def _save_cache(path: Path, shapes: list[Shape]) -> None:
    def offsets(arrays):
        return np.concatenate([[0], np.cumsum([len(a) for a in arrays])]).astype(np.int64)

    arrays = {
        "version": np.array(CACHE_VERSION),
        "vertices": np.concatenate([s.vertices for s in shapes]).reshape(-1, 3),
        "faces": np.concatenate([s.faces for s in shapes]).reshape(-1, 3).astype(np.int64),
        "targets": np.concatenate([s.targets for s in shapes]).reshape(-1, 3),
        "vertex_offsets": offsets([s.vertices for s in shapes]),
        "face_offsets": offsets([s.faces for s in shapes]),
        "target_offsets": offsets([s.targets for s in shapes]),
        "names": np.array([s.name for s in shapes], dtype=str),
    }

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:  # a file object: np.savez would append ".npz" to a name
            np.savez(fh, **arrays)

    if not shapes:
        raise PdtError(f"{path}: refusing to cache an empty list of shapes")
    atomic_write(path, write)


def _load_cache(path: Path) -> list[Shape]:
    try:
        with np.load(path, allow_pickle=False) as z:
            if int(z["version"]) != CACHE_VERSION:
                raise ValueError(f"cache version {int(z['version'])}, expected {CACHE_VERSION}")
            data = {k: z[k] for k in z.files}
        vo, fo, to = data["vertex_offsets"], data["face_offsets"], data["target_offsets"]
        shapes = [
            Shape(
                data["vertices"][vo[i]:vo[i + 1]],
                data["faces"][fo[i]:fo[i + 1]],
                data["targets"][to[i]:to[i + 1]],
                str(data["names"][i]),
            )
            for i in range(len(data["names"]))
        ]
    except Exception as exc:
        raise PdtError(f"{path}: unreadable shape cache ({type(exc).__name__}: {exc}); delete it to rebuild") from None
    return shapes
