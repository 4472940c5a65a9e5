"""A small scene model for pictures and the viewer: named layers loaded from pdt's outputs.

A `Scene` is an ordered list of named layers:

- `MeshLayer`: a triangle mesh (vertices (V, 3), faces (F, 3)), drawn shaded and/or as wireframe;
- `PointLayer`: a point set with optional per-point colours (N, 3) in [0, 1] and sizes (N,)
  (relative multipliers), drawn as dots or, with style "spheres", as small balls (joints);
- `SegmentLayer`: line segments, (S, 2) index pairs into its points (P, 3): bones (pairs of joint
  indices) or polylines (consecutive pairs);
- `TrajectoryLayer`: the recorded denoising trajectory, records (t, x_t (N, 3), x0 estimate (N, 3)).

The loaders that build a Scene from pdt's output files are in `pdt.viz.loaders`.
"""

from __future__ import annotations

import colorsys
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from pdt.errors import PdtError

__all__ = [
    "Layer",
    "MeshLayer",
    "PointLayer",
    "SegmentLayer",
    "TrajectoryLayer",
    "Scene",
    "cluster_colors",
    "position_colors",
]

MESH_COLOR = (0.74, 0.76, 0.80)
SECOND_MESH_COLOR = (0.62, 0.78, 0.70)
REFERENCE_COLOR = (0.55, 0.60, 0.68)
POINT_COLOR = (0.20, 0.45, 0.85)
STRUCTURE_COLOR = (0.90, 0.25, 0.20)
KEYPOINT_COLOR = (0.95, 0.55, 0.10)
JOINT_COLOR = (0.85, 0.15, 0.35)
BONE_COLOR = (0.10, 0.55, 0.90)
LINE_COLOR = (0.85, 0.10, 0.45)
TRAJECTORY_COLOR = (0.20, 0.45, 0.85)


# =============================================================================================
# layers


@dataclass(kw_only=True)
class Layer(ABC):
    """What every layer has: a unique name, its input group, whether it starts visible, and the
    offset it takes in the side-by-side layout."""

    name: str
    group: int = 0
    visible: bool = True
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    source: str = ""

    kind = "layer"

    @abstractmethod
    def coordinates(self) -> np.ndarray:
        """All positions of the layer, (K, 3) float64 (for bounds)."""


@dataclass(kw_only=True)
class MeshLayer(Layer):
    vertices: np.ndarray
    faces: np.ndarray
    color: tuple = MESH_COLOR
    shaded: bool = True
    wireframe: bool = False

    kind = "mesh"

    def __post_init__(self):
        self.vertices = _points(self.name, self.vertices)
        self.faces = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        if len(self.faces) and (self.faces.min() < 0 or self.faces.max() >= len(self.vertices)):
            raise PdtError(f"layer {self.name!r}: face indices out of range")

    def coordinates(self):
        return self.vertices


@dataclass(kw_only=True)
class PointLayer(Layer):
    points: np.ndarray
    colors: np.ndarray | None = None  # (N, 3) in [0, 1]
    sizes: np.ndarray | None = None  # (N,) multipliers of `size`
    color: tuple = POINT_COLOR
    size: float = 1.0  # relative: 1 is the default dot size
    style: str = "points"  # or "spheres"
    xray: bool = False  # drawn over everything (joints inside a mesh)
    labels: np.ndarray | None = None  # (N,) e.g. cluster ids, kept for colouring trajectories

    kind = "points"

    def __post_init__(self):
        self.points = _points(self.name, self.points)
        self.colors = _colors(self.name, self.colors, len(self.points))
        if self.sizes is not None:
            self.sizes = np.asarray(self.sizes, dtype=np.float64).reshape(-1)
            if len(self.sizes) != len(self.points):
                raise PdtError(f"layer {self.name!r}: {len(self.sizes)} sizes for {len(self.points)} points")

    def coordinates(self):
        return self.points


@dataclass(kw_only=True)
class SegmentLayer(Layer):
    points: np.ndarray
    segments: np.ndarray  # (S, 2) int indices into points
    colors: np.ndarray | None = None  # (S, 3) per segment
    color: tuple = LINE_COLOR
    xray: bool = False
    joints: bool = False  # bones: the points are joints

    kind = "segments"

    def __post_init__(self):
        self.points = _points(self.name, self.points)
        self.segments = np.asarray(self.segments, dtype=np.int64).reshape(-1, 2)
        if len(self.segments) and (self.segments.min() < 0 or self.segments.max() >= len(self.points)):
            raise PdtError(f"layer {self.name!r}: segment indices out of range")
        self.colors = _colors(self.name, self.colors, len(self.segments))

    def coordinates(self):
        return self.points


@dataclass(kw_only=True)
class TrajectoryLayer(Layer):
    t: np.ndarray  # (R,)
    x: np.ndarray  # (R, N, 3)
    x0: np.ndarray | None = None  # (R, N, 3)
    colors: np.ndarray | None = None  # (N, 3)
    color: tuple = TRAJECTORY_COLOR
    size: float = 1.0

    kind = "trajectory"

    def __post_init__(self):
        self.x = np.asarray(self.x, dtype=np.float64)
        if self.x.ndim != 3 or self.x.shape[2] != 3 or len(self.x) == 0:
            raise PdtError(f"layer {self.name!r}: trajectory x must be (R, N, 3) with R >= 1, got {self.x.shape}")
        self.t = np.asarray(self.t).reshape(-1)
        if len(self.t) != len(self.x):
            raise PdtError(f"layer {self.name!r}: {len(self.t)} times for {len(self.x)} records")
        if self.x0 is not None:
            self.x0 = np.asarray(self.x0, dtype=np.float64)
            if self.x0.shape != self.x.shape:
                raise PdtError(f"layer {self.name!r}: x0 has shape {self.x0.shape}, x has {self.x.shape}")
        if not np.isfinite(self.x).all() or (self.x0 is not None and not np.isfinite(self.x0).all()):
            raise PdtError(f"layer {self.name!r}: trajectory has NaN or infinite coordinates")
        self.colors = _colors(self.name, self.colors, self.x.shape[1])

    @property
    def num_frames(self) -> int:
        return len(self.x)

    def frame(self, i: int, x0: bool = False) -> np.ndarray:
        """Positions of record i (negative counts from the end); the x0 estimate with `x0`."""
        if x0 and self.x0 is None:
            raise PdtError(f"layer {self.name!r}: the trajectory has no x0 estimates")
        return (self.x0 if x0 else self.x)[i]

    def coordinates(self):
        # the final record only: early records are Gaussian noise, far wider than the shape
        out = [self.x[-1]]
        if self.x0 is not None:
            out.append(self.x0[-1])
        return np.concatenate(out)


def _points(name: str, p) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise PdtError(f"layer {name!r}: positions must be (N, 3), got {p.shape}")
    if not np.isfinite(p).all():
        raise PdtError(f"layer {name!r}: positions have NaN or infinite values")
    return p


def _colors(name: str, c, n: int):
    if c is None:
        return None
    c = np.asarray(c, dtype=np.float64)
    if c.shape != (n, 3):
        raise PdtError(f"layer {name!r}: colours must be ({n}, 3), got {c.shape}")
    return np.clip(c, 0.0, 1.0)


# =============================================================================================
# the scene


@dataclass
class Scene:
    """Named layers in drawing order. `up` is the axis drawn upwards ("y", as in glTF and most of
    pdt's data, or "z")."""

    layers: list[Layer] = field(default_factory=list)
    title: str = ""
    up: str = "y"

    def add(self, layer: Layer) -> Layer:
        """Append a layer, renaming it "name (2)", "name (3)"... if its name is taken."""
        base, k = layer.name, 2
        while layer.name in self.names():
            layer.name = f"{base} ({k})"
            k += 1
        self.layers.append(layer)
        return layer

    def names(self) -> list[str]:
        return [layer.name for layer in self.layers]

    def __getitem__(self, name: str) -> Layer:
        for layer in self.layers:
            if layer.name == name:
                return layer
        raise KeyError(f"no layer {name!r}; layers: {', '.join(self.names())}")

    def __contains__(self, name: str) -> bool:
        return name in self.names()

    @property
    def trajectory(self) -> TrajectoryLayer | None:
        for layer in self.layers:
            if isinstance(layer, TrajectoryLayer):
                return layer
        return None

    @property
    def has_offsets(self) -> bool:
        return any(np.any(layer.offset != 0) for layer in self.layers)

    def bounds(self, side_by_side: bool = True, visible_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(lo (3,), hi (3,)) of the layers' coordinates (the trajectory's final record), with the
        side-by-side offsets applied when `side_by_side`."""
        pts = [layer.coordinates() + (layer.offset if side_by_side else 0.0)
               for layer in self.layers if layer.visible or not visible_only]
        pts = [p for p in pts if len(p)]
        if not pts:
            return -np.ones(3), np.ones(3)
        allp = np.concatenate(pts)
        return allp.min(axis=0), allp.max(axis=0)

    def select(self, names: list[str] | None = None, hide: list[str] | None = None) -> "Scene":
        """A copy listing only the layers `names` (all if None), with the layers `hide` invisible.
        Raises PdtError for an unknown name."""
        for n in list(names or []) + list(hide or []):
            if n not in self:
                raise PdtError(f"no layer {n!r}; layers: {', '.join(self.names())}")
        import copy

        layers = [copy.copy(layer) for layer in self.layers if names is None or layer.name in names]
        for layer in layers:
            if hide and layer.name in hide:
                layer.visible = False
            elif names is not None:
                layer.visible = True
        return Scene(layers, self.title, self.up)

    # convenience constructors for callers holding arrays (evaluation reports)
    def add_mesh(self, name: str, vertices, faces, **kw) -> MeshLayer:
        return self.add(MeshLayer(name=name, vertices=vertices, faces=faces, **kw))

    def add_points(self, name: str, points, **kw) -> PointLayer:
        return self.add(PointLayer(name=name, points=points, **kw))

    def add_segments(self, name: str, points, segments, **kw) -> SegmentLayer:
        return self.add(SegmentLayer(name=name, points=points, segments=segments, **kw))


# =============================================================================================
# colours


def cluster_colors(labels) -> np.ndarray:
    """Distinct, deterministic colours (N, 3) for integer labels (golden-ratio hues; negative
    labels grey)."""
    labels = np.asarray(labels).astype(np.int64).reshape(-1)
    uniq = np.unique(labels[labels >= 0])
    table = {}
    for k in uniq:
        h = (0.07 + 0.618033988749895 * int(k)) % 1.0
        s = 0.55 + 0.35 * ((int(k) * 7) % 3) / 2
        v = 0.95 - 0.2 * ((int(k) * 5) % 2)
        table[int(k)] = colorsys.hsv_to_rgb(h, s, v)
    out = np.full((len(labels), 3), 0.6)
    for i, k in enumerate(labels):
        if k >= 0:
            out[i] = table[int(k)]
    return out


def position_colors(points) -> np.ndarray:
    """Colours (N, 3) from positions: the bounding box mapped onto the RGB cube (kept away from
    black and white)."""
    p = np.asarray(points, dtype=np.float64)
    lo, hi = p.min(axis=0), p.max(axis=0)
    return 0.15 + 0.75 * (p - lo) / np.maximum(hi - lo, 1e-12)
