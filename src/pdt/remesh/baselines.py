"""The remeshing baselines of `pdt evaluate remesh` (paper Table 1): plain QEM, isotropic
remeshing (gpytoolbox), voxel remesh then decimation, ACVD clustering (the `cvt` extra), and the two
controls on PDT's own pipeline: `oracle` (a perfect denoiser) and `refsnap` (no network)."""
from __future__ import annotations

import numpy as np

from pdt.errors import PdtError
from pdt.geometry.densify import densify
from pdt.geometry.io import Mesh
from pdt.geometry.qem import qem
from pdt.geometry.sampling import sample_surface


def voxel_remesh(mesh: Mesh, target_faces: int, resolution: int = 40) -> Mesh:
    """Blender's voxel remesh, then decimation: `mesh` re-voxelised at a coarse `resolution` (winding
    number + marching cubes), then plain QEM down to `target_faces` where it has more."""
    coarse = Mesh(*densify(mesh.vertices, mesh.faces, resolution=resolution))
    if len(coarse.faces) <= target_faces:
        return coarse
    r = qem(coarse.vertices, coarse.faces, target_faces=target_faces)
    return Mesh(r.vertices, r.faces)


def qem_remesh(mesh: Mesh, target_faces: int) -> Mesh:
    """Plain QEM (no locked vertices) down to `target_faces`."""
    r = qem(mesh.vertices, mesh.faces, target_faces=target_faces)
    return Mesh(r.vertices, r.faces)


def isotropic_remesh(mesh: Mesh, target_faces: int, iterations: int = 10) -> Mesh:
    """Isotropic remeshing to about `target_faces` faces: equilateral triangles of edge h cover area A
    with F = 4 A / (sqrt(3) h^2) faces; up to three corrections of h from the face count reached."""
    import gpytoolbox

    area = float(_area(mesh))
    h = np.sqrt(4 * area / (np.sqrt(3) * max(target_faces, 4)))
    best = None
    for _ in range(4):  # corrections of h from the face count reached; keep the closest
        v, f = gpytoolbox.remesh_botsch(mesh.vertices, mesh.faces.astype(np.int32), i=iterations, h=h)
        if best is None or abs(len(f) - target_faces) < abs(len(best[1]) - target_faces):
            best = (v, f)
        if abs(len(f) - target_faces) <= 0.1 * target_faces:
            break
        h *= np.sqrt(len(f) / max(target_faces, 4))
    return Mesh(np.asarray(best[0], dtype=np.float64), np.asarray(best[1], dtype=np.int64))


def cvt_remesh(mesh: Mesh, target_faces: int) -> Mesh:
    """ACVD clustering (pyacvd) into target_faces / 2 vertices (a closed mesh has F ~ 2 V)."""
    try:
        import pyacvd
        import pyvista
    except ImportError:
        raise PdtError("the cvt baseline needs the cvt extra: pip install 'pdt[cvt]'") from None
    faces = np.hstack([np.full((len(mesh.faces), 1), 3), mesh.faces]).ravel()
    clus = pyacvd.Clustering(pyvista.PolyData(mesh.vertices, faces))
    clus.cluster(max(4, target_faces // 2))
    out = clus.create_mesh()
    return Mesh(np.asarray(out.points, dtype=np.float64), np.asarray(out.faces).reshape(-1, 4)[:, 1:].astype(np.int64))


def oracle_keypoints(dense: Mesh, artist_vertices: np.ndarray, threshold: float, min_cluster: int,
                     num_points: int, seed: int = 0) -> np.ndarray:
    """The keypoints PDT would predict with a perfect denoiser: `num_points` reference points sampled
    on the input (as `pdt.sample` samples them, same seed), each moved exactly to F(ref), its nearest
    artist vertex, then clustered with `threshold` and `min_cluster`. Artist vertices that too few
    reference points map to are lost here whatever the network does."""
    from pdt.geometry.clustering import cluster
    from pdt.matching import match

    x0 = match(oracle_reference(dense, num_points, seed), artist_vertices)[0]
    return cluster(x0, threshold, min_cluster).centroids


def refsnap_keypoints(dense: Mesh, threshold: float, min_cluster: int, num_points: int, seed: int = 0,
                      feature_snap: float | None = None, corners: bool = True) -> np.ndarray:
    """The keypoints of the pipeline without a network: the reference points `pdt.sample` would draw,
    feature-snapped and clustered exactly as `pdt.remesh` treats the transformed points."""
    from pdt.remesh.app import FEATURE_SNAP, snapped_clusters
    from pdt.geometry.normalize import fit_unit_box

    radius = feature_snap if feature_snap is not None else FEATURE_SNAP
    return snapped_clusters(oracle_reference(dense, num_points, seed), dense, fit_unit_box(dense.vertices),
                            radius, threshold, min_cluster, corners)[0]


def oracle_reference(mesh: Mesh, num_points: int, seed: int = 0) -> np.ndarray:
    """The reference points `pdt.sample` draws on `mesh` with this seed (input coordinates)."""
    from pdt.geometry.normalize import fit_unit_box

    norm = fit_unit_box(mesh.vertices)  # pdt.sample samples in its unit-box frame
    return norm.undo(sample_surface(norm.apply(mesh.vertices), mesh.faces, num_points, np.random.default_rng(seed))[0])


def _area(mesh: Mesh) -> float:
    a, b, c = (mesh.vertices[mesh.faces[:, k]] for k in range(3))
    return 0.5 * float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())
