"""Procedural garments: determinism, every kind, exact seams and openings, mesh quality, speed."""

import time

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from pdt.data.garments import boundary_loops_of, mesh_edges
from pdt.data.procedural_garments import (
    KINDS,
    garment_shapes_procedural,
    random_garment,
    random_garment_mesh,
)
from pdt.errors import PdtError
from pdt.geometry.proximity import SurfaceQuery
from segment_helpers import segment_distances


def _pairs(path: np.ndarray) -> list[tuple[int, int]]:
    return [tuple(sorted(e)) for e in zip(path[:-1].tolist(), path[1:].tolist())]


@pytest.fixture(scope="module")
def drawn():
    """Six garments of every kind, with the time they took."""
    rng = np.random.default_rng(2024)
    out, start = [], time.perf_counter()
    for kind in KINDS:
        for _ in range(6):
            out.append(random_garment_mesh(rng, kind))
    return out, (time.perf_counter() - start) / len(out)


def test_every_kind_generates_a_clean_open_mesh(drawn):
    garments, per_garment = drawn
    print(f"\n{'name':30s} {'V':>5s} {'F':>5s} {'seams':>5s} {'openings':>8s}")
    for g in garments:
        assert g.name.startswith(g.kind)
        print(f"{g.name:30s} {len(g.vertices):5d} {len(g.faces):5d} {len(g.seams):5d} {len(g.openings):8d}")
        assert 1500 <= len(g.faces) <= 9000, g.name
        v = g.vertices
        area = 0.5 * np.linalg.norm(np.cross(v[g.faces[:, 1]] - v[g.faces[:, 0]], v[g.faces[:, 2]] - v[g.faces[:, 0]]), axis=1)
        assert area.min() > 1e-8, g.name
        assert len(np.unique(g.faces)) == len(v)  # no unused vertices
        edges, counts = mesh_edges(g.faces)
        assert counts.max() == 2 and (counts == 1).any()  # edge-manifold and open
        tm = trimesh.Trimesh(v, g.faces, process=False)
        assert tm.is_winding_consistent
        assert len(trimesh.graph.connected_components(tm.edges)) == 1
        # unit-box frame
        lo, hi = v.min(0), v.max(0)
        assert np.isclose((hi - lo).max(), 1.0) and np.allclose((lo + hi) / 2, 0.0, atol=1e-12)
    print(f"{per_garment * 1000:.1f} ms per garment")
    assert per_garment < 0.2


def test_openings_are_the_boundary_loops_and_seams_are_interior(drawn):
    expected_openings = {"skirt": 2, "trousers": 3, "sleeve": 2}
    for g in drawn[0]:
        edges, counts = mesh_edges(g.faces)
        use = {tuple(e): int(c) for e, c in zip(edges.tolist(), counts.tolist())}
        boundary = {e for e, c in use.items() if c == 1}
        opening_edges = [e for o in g.openings for e in _pairs(o)]
        for o in g.openings:
            assert o[0] == o[-1] and len(o) >= 4
        assert len(opening_edges) == len(set(opening_edges)) and set(opening_edges) == boundary, g.name
        assert len(boundary_loops_of(np.array(sorted(boundary)))) == len(g.openings)
        seam_edges = [e for s in g.seams for e in _pairs(s)]
        assert all(use.get(e) == 2 for e in seam_edges), g.name  # mesh edges, interior
        assert len(set(seam_edges + opening_edges)) == len(seam_edges) + len(opening_edges)  # listed once
        assert len(g.seams) >= 1
        if g.kind in expected_openings:
            assert len(g.openings) == expected_openings[g.kind]
        else:  # tops and dresses: hem, neck and two cuffs or armholes
            assert len(g.openings) == 4


def test_line_samples_lie_on_the_lines_and_the_surface():
    rng = np.random.default_rng(7)
    for kind in KINDS:
        for _ in range(2):
            shape, polylines = random_garment(rng, kind)
            assert shape.targets.shape == (2048, 3)
            a = np.concatenate([p[:-1] for p in polylines])
            b = np.concatenate([p[1:] for p in polylines])
            assert segment_distances(shape.targets, a, b).max() < 1e-9
            _, sq, _ = SurfaceQuery(shape.vertices, shape.faces).closest(shape.targets)
            assert np.sqrt(sq).max() < 1e-9
            # the polylines are paths of mesh vertices
            tree = cKDTree(shape.vertices)
            for p in polylines:
                assert p.ndim == 2 and p.shape[1] == 3 and len(p) >= 2
                assert tree.query(p)[0].max() < 1e-12
            # uniform by length: the closed lines (openings, ring seams) get their share of the samples
            length = lambda ps: sum(np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in ps)
            closed = [p for p in polylines if np.array_equal(p[0], p[-1]) and len(p) > 3]
            ca = np.concatenate([p[:-1] for p in closed])
            cb = np.concatenate([p[1:] for p in closed])
            on_closed = (segment_distances(shape.targets, ca, cb) < 1e-9).mean()
            assert on_closed >= length(closed) / length(polylines) - 0.05


def test_determinism_and_names():
    a = garment_shapes_procedural(6, seed=3)
    b = garment_shapes_procedural(6, seed=3)
    c = garment_shapes_procedural(6, seed=4)
    for s, t in zip(a, b):
        assert s.name == t.name
        assert np.array_equal(s.vertices, t.vertices) and np.array_equal(s.faces, t.faces)
        assert np.array_equal(s.targets, t.targets)
    assert any(s.name != t.name or s.vertices.shape != t.vertices.shape or not np.array_equal(s.vertices, t.vertices)
               for s, t in zip(a, c))
    assert [s.name[:6] for s in a] == [f"{i:05d}_" for i in range(6)]
    r1 = random_garment(np.random.default_rng(9), "top")
    r2 = random_garment(np.random.default_rng(9), "top")
    assert all(np.array_equal(p, q) for p, q in zip(r1[1], r2[1])) and len(r1[1]) == len(r2[1])


def test_kinds_restriction_and_errors():
    shapes = garment_shapes_procedural(5, seed=0, kinds=["sleeve", "skirt"], n_line_samples=100)
    assert all(s.name[6:].split("-")[0] in ("sleeve", "skirt") for s in shapes)
    assert all(s.targets.shape == (100, 3) for s in shapes)
    with pytest.raises(PdtError, match="unknown garment kind"):
        random_garment(np.random.default_rng(0), "hat")
    with pytest.raises(PdtError, match="unknown garment kind"):
        garment_shapes_procedural(2, seed=0, kinds=["hat"])
    with pytest.raises(PdtError, match="empty"):
        garment_shapes_procedural(2, seed=0, kinds=[])


def test_random_kind_covers_all_kinds():
    rng = np.random.default_rng(1)
    kinds = {random_garment_mesh(rng).kind for _ in range(40)}
    assert kinds == set(KINDS)
