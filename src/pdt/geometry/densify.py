"""Turn an artist mesh into the kind of dense mesh users bring to remeshing.

Remeshing is evaluated on inputs like scans or marching-cubes output: dense, uniform, and
carrying no trace of the artist's vertices. `densify` makes such an input from an artist mesh.

method="winding" (for evaluation). The generalised winding number of the input
(`igl.fast_winding_number`, robust to holes, self-intersections and many overlapping parts) is
sampled on a regular grid over the bounding box padded by two cells, with `resolution` cells
along its longest side, and the 0.5 level set is extracted by marching cubes
(`igl.marching_cubes`). The grid origin is shifted by irrational-looking fractions of a cell so
that grid points do not fall onto axis-aligned artist faces, and so that output vertices (which
lie on grid edges) coincide with artist vertices only by chance. The output is closed and lies
within about one cell of the input's surface; sharp features are rounded at that scale. Open
meshes work when their holes are small compared with the shape (the winding number closes
them); a bare sheet (a single open surface with no volume) has no inside and yields little or
nothing: `shell` > 0 then thickens the surface into a slab of half-width `shell` cells (the
input's unsigned distance), so sheets and thin parts survive at the cost of offsetting them.
Cost: about (resolution + 5)^3 winding-number queries, dominated by those near the surface; at
128 on a busy 2-core machine 0.5-2 s for a few hundred faces, 6-20 s for 3k-15k faces.

method="subdivide" (for tests only). Every edge longer than extent / resolution is split at its
midpoint (red-green refinement: faces with 1, 2 or 3 split edges become 2, 3 or 4 triangles, so
the mesh stays conforming), repeated until no edge is longer. The surface is kept exactly, but
so are all the artist vertices: do not use it to evaluate remeshing.
"""

from __future__ import annotations

import igl
import numpy as np

from pdt.errors import PdtError

# Grid origin shift, in cells: fractions that no artist grid will share.
_GRID_SHIFT = np.array([0.3090169943749474, 0.4142135623730950, 0.2360679774997897])


def densify(
    vertices: np.ndarray,
    faces: np.ndarray,
    resolution: int = 128,
    method: str = "winding",
    shell: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """A dense remake of the mesh vertices (V, 3), faces (F, 3), in the input's coordinates.

    resolution: grid cells (winding) or edges (subdivide) along the longest bounding-box side.
    shell: winding only; half-width, in cells, of a slab around the surface added to the
    inside (0: none; see the module docstring). Returns vertices (V', 3) float64 and faces
    (F', 3) int64 of a valid triangle mesh: no unused vertices, no faces with a repeated index.
    Raises PdtError for bad input or when the result is empty.
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0 or not np.isfinite(v).all():
        raise PdtError(f"densify: need finite (V, 3) vertices, got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise PdtError(f"densify: need (F, 3) triangles, got shape {f.shape}")
    if f.min() < 0 or f.max() >= len(v):
        raise PdtError("densify: face indices out of range")
    if int(resolution) < 2:
        raise PdtError(f"densify: resolution must be >= 2, got {resolution}")
    extent = float((v.max(axis=0) - v.min(axis=0)).max())
    if not extent > 0:
        raise PdtError("densify: the mesh has zero extent")
    if method == "winding":
        out_v, out_f = _winding(v, f, int(resolution), extent, float(shell))
    elif method == "subdivide":
        out_v, out_f = _subdivide(v, f, extent / int(resolution))
    else:
        raise PdtError(f"densify: unknown method {method!r}; use 'winding' or 'subdivide'")
    out_v, out_f = _clean(out_v, out_f)
    if len(out_f) == 0:
        raise PdtError(f"densify: the {method} method produced no triangles (an open sheet? try shell=1)")
    return out_v, out_f


def _winding(v: np.ndarray, f: np.ndarray, resolution: int, extent: float, shell: float) -> tuple[np.ndarray, np.ndarray]:
    """Marching cubes of the winding number (optionally max-ed with a shell) at 0.5."""
    h = extent / resolution
    lo = v.min(axis=0) - (2.0 + _GRID_SHIFT) * h
    counts = np.ceil((v.max(axis=0) + 2.0 * h - lo) / h).astype(np.int64) + 1  # grid points per axis
    nx, ny, nz = (int(c) for c in counts)
    xs, ys, zs = (lo[i] + h * np.arange(counts[i]) for i in range(3))
    gz, gy, gx = np.meshgrid(zs, ys, xs, indexing="ij")  # igl's order: S[x + y * nx + z * nx * ny]
    grid = np.ascontiguousarray(np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1))
    field = igl.fast_winding_number(v, f, grid)
    if shell > 0:
        sq, _, _ = igl.point_mesh_squared_distance(grid, v, f)
        field = np.maximum(field, np.clip(0.5 + (shell * h - np.sqrt(sq)) / h, 0.0, 1.0))
    field = np.ascontiguousarray(field, dtype=np.float64)
    out_v, out_f, _ = igl.marching_cubes(field, grid, nx, ny, nz, 0.5)
    # igl orients the triangles toward increasing field, i.e. inward here: flip them to face outward
    return np.asarray(out_v, dtype=np.float64), np.asarray(out_f, dtype=np.int64).reshape(-1, 3)[:, ::-1].copy()


def _subdivide(v: np.ndarray, f: np.ndarray, max_edge: float) -> tuple[np.ndarray, np.ndarray]:
    """Split edges longer than max_edge at their midpoints until none is (red-green refinement)."""
    for _ in range(64):
        edges = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        keys, inv = np.unique(edges[:, 0] * len(v) + edges[:, 1], return_inverse=True)
        uniq = np.stack([keys // len(v), keys % len(v)], axis=1)
        inv = inv.reshape(-1, 3)  # face k's edges (a,b), (b,c), (c,a)
        long = np.linalg.norm(v[uniq[:, 0]] - v[uniq[:, 1]], axis=1) > max_edge
        if not long.any():
            return v, f
        mid_index = np.full(len(uniq), -1, dtype=np.int64)
        mid_index[long] = len(v) + np.arange(int(long.sum()))
        v = np.concatenate([v, 0.5 * (v[uniq[long, 0]] + v[uniq[long, 1]])])
        f = _refine(f, mid_index[inv])
    raise PdtError("densify: subdivision did not converge")


def _refine(f: np.ndarray, mids: np.ndarray) -> np.ndarray:
    """Triangles (F, 3) and their edge midpoints (F, 3) (-1: edge kept) -> refined triangles."""
    split = mids >= 0
    n_split = split.sum(axis=1)
    # rotate each face so that: 1 split -> edge 0 split; 2 splits -> edge 2 kept
    rot = np.zeros(len(f), dtype=np.int64)
    one, two = n_split == 1, n_split == 2
    rot[one] = np.argmax(split[one], axis=1)
    rot[two] = (np.argmin(split[two], axis=1) + 1) % 3
    idx = (rot[:, None] + np.arange(3)[None, :]) % 3
    fr = np.take_along_axis(f, idx, axis=1)
    mr = np.take_along_axis(mids, idx, axis=1)
    a, b, c = fr[:, 0], fr[:, 1], fr[:, 2]
    m0, m1, m2 = mr[:, 0], mr[:, 1], mr[:, 2]
    parts = [fr[n_split == 0]]
    s = one
    parts += [np.stack([a, m0, c], 1)[s], np.stack([m0, b, c], 1)[s]]
    s = two
    parts += [np.stack([m0, b, m1], 1)[s], np.stack([a, m0, m1], 1)[s], np.stack([a, m1, c], 1)[s]]
    s = n_split == 3
    parts += [np.stack(t, 1)[s] for t in ((a, m0, m2), (m0, b, m1), (m2, m1, c), (m0, m1, m2))]
    return np.concatenate(parts).astype(np.int64)


def _clean(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop faces with a repeated index and vertices no face uses; vertices (V, 3), faces (F, 3)."""
    f = f.reshape(-1, 3)
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
    used = np.unique(f)
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return np.ascontiguousarray(v[used]), remap[f]


def densify_closed_or_shell(vertices: np.ndarray, faces: np.ndarray, resolution: int) -> tuple[np.ndarray, np.ndarray]:
    """`densify` by winding number at `resolution`; an open sheet, which has no inside and so
    yields nothing, is thickened into a slab of one cell (`shell=1`) instead. This is how
    `pdt evaluate remesh` makes its inputs, and how `data.densify` makes the training inputs."""
    try:
        return densify(vertices, faces, resolution=resolution)
    except PdtError:
        return densify(vertices, faces, resolution=resolution, shell=1.0)
