"""Decimated stand-ins of large meshes, for computations that only need the shape approximately
(skin weights by bone heat, inside/outside tests during sampling)."""
from __future__ import annotations

import numpy as np


def _oriented_patches(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Give every edge-manifold, consistently oriented patch its own vertex copies.

    Two faces stay connected across an edge only when exactly two faces use it and they traverse it
    in opposite directions; every other edge becomes a boundary. The result satisfies the
    edge-manifold, oriented input that libigl's edge-collapse decimation requires. Returns
    (vertices, faces, patch label of each face)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nf, nv = len(f), len(v)
    he = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = np.minimum(he[:, 0], he[:, 1]) * nv + np.maximum(he[:, 0], he[:, 1])
    order = np.argsort(key, kind="stable")
    ks = key[order]
    start = np.r_[True, ks[1:] != ks[:-1]]
    group = np.cumsum(start) - 1
    counts = np.bincount(group)
    in_two = counts[group] == 2
    two = order[in_two].reshape(-1, 2)  # the two half-edges of each edge that two faces share
    opposite = he[two[:, 0], 0] == he[two[:, 1], 1]
    pairs = two[opposite] // 3
    adj = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(nf, nf))
    _, patch = connected_components(adj, directed=False)
    keys = patch[:, None].astype(np.int64) * nv + f
    uniq, new_f = np.unique(keys.ravel(), return_inverse=True)
    return v[uniq % nv], new_f.reshape(-1, 3).astype(np.int64), patch


def decimated_proxy(v: np.ndarray, f: np.ndarray, max_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Decimated stand-in with ~max_vertices vertices (2 * max_vertices faces): libigl's shortest-edge
    collapse to edge midpoints, run on the oriented manifold patches of the mesh.

    Patches with fewer than 0.1% of the faces (slivers cut off at non-manifold edges, e.g. the
    zero-volume face pairs marching cubes leaves in creases) are left out when the rest still holds
    most of the mesh: decimated on their own they would lose all heat diffusion, while their
    vertices transfer well from the closest point of the body around them.

    Shortest-edge collapse keeps the triangles roughly isotropic. QEM (pdt.geometry.qem) was tried
    first and is the wrong tool here: on flat and straight parts it removes every vertex it can at
    zero error, so a cylindrical limb becomes slivers running its whole length, which cannot carry
    the heat falloff at an elbow (20x-45x larger mean weight error than this proxy on the tests'
    arm, even with locked vertices or long edges split afterwards)."""
    import igl

    pv, pf, patch = _oriented_patches(v, f)
    size = np.bincount(patch)
    keep = size[patch] >= 1e-3 * len(pf)
    if keep.sum() >= 0.5 * len(pf):
        pf = pf[keep]
    out = igl.decimate(np.asfortranarray(pv), np.asfortranarray(pf.astype(np.int32)), int(2 * max_vertices))
    dv, df = np.ascontiguousarray(out[0], dtype=np.float64), np.ascontiguousarray(out[1], dtype=np.int64)
    if len(df) == 0 or len(np.unique(df)) > 1.5 * max_vertices:
        # libigl refused the input, or the patches are too small to collapse (a triangle soup, a
        # double-sided or inconsistently oriented mesh): cluster vertices instead
        return _cluster_proxy(v, f, max_vertices)
    return dv, df


def _cluster_proxy(v: np.ndarray, f: np.ndarray, max_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Fallback proxy by vertex clustering on a cubic grid (cell size tuned by bisection to give at
    most ~max_vertices clusters): cluster means, faces remapped, degenerate and repeated faces
    dropped. Any topology in, a non-manifold soup out (which the Laplacian accepts); parts closer
    than a cell may fuse."""
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    origin = v.min(axis=0)
    ext = float(np.ptp(v, axis=0).max())
    lo, hi = 0.0, max(ext, 1e-300)
    size = np.sqrt(max(area, 1e-300) / max_vertices)
    best = None
    for _ in range(30):
        cell = np.floor((v - origin) / size).astype(np.int64)
        _, label = np.unique(cell, axis=0, return_inverse=True)
        label = label.reshape(-1)
        n = int(label.max()) + 1
        if n <= max_vertices:
            best, hi = label, size
            if n >= 0.8 * max_vertices:
                break
        else:
            lo = size
        size = 0.5 * (lo + hi) if best is not None else size * 1.5
    label = best if best is not None else label
    n = int(label.max()) + 1
    cv = np.zeros((n, 3))
    np.add.at(cv, label, v)
    cv /= np.bincount(label, minlength=n)[:, None]
    cf = label[f]
    cf = cf[(cf[:, 0] != cf[:, 1]) & (cf[:, 1] != cf[:, 2]) & (cf[:, 0] != cf[:, 2])]
    if len(cf):
        cf = np.unique(cf, axis=0)
    return cv, cf
