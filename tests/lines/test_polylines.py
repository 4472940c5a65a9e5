"""Polyline extraction from line points, deduplication and polyline files, on known curves."""
import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pdt.errors import PdtError
from pdt.lines.polylines import (
    Polyline,
    dedupe_points,
    extract_polylines,
    line_spacing,
    resample_polyline,
)
from pdt.lines.polyline_io import read_polylines, write_polylines

H = 0.02  # sample spacing along the curves


def _circle(t):
    return np.stack([np.cos(2 * np.pi * t), np.sin(2 * np.pi * t), 0 * t], 1)


def _segment(t):
    return np.stack([-1 + 2 * t, 0 * t + 3, 0 * t + 0.5], 1)


def _helix(t):  # 3 turns, radius 0.5, pitch 0.4 (20 spacings between turns)
    a = 6 * np.pi * t
    return np.stack([3 + 0.5 * np.cos(a), 0.5 * np.sin(a), 0.4 * a / (2 * np.pi)], 1)


CURVES = {"circle": (_circle, 2 * np.pi, True), "segment": (_segment, 2.0, False),
          "helix": (_helix, 3 * np.hypot(np.pi, 0.4), False)}


def _hausdorff(a, b):
    return max(cKDTree(b).query(a)[0].max(), cKDTree(a).query(b)[0].max())


def _samples(rng, random_positions):
    parts = []
    for f, length, closed in CURVES.values():
        n = int(length / H)
        t = rng.uniform(size=n) if random_positions else np.linspace(0, 1, n, endpoint=not closed)
        parts.append(f(t))
    pts = np.concatenate(parts)
    pts = pts + rng.normal(scale=0.2 * H, size=pts.shape)
    return pts[rng.permutation(len(pts))]


@pytest.mark.parametrize("seed,random_positions,tol", [(0, False, 2.5 * H), (1, False, 2.5 * H), (2, True, 5 * H)])
def test_circle_segment_helix(seed, random_positions, tol):
    lines = extract_polylines(_samples(np.random.default_rng(seed), random_positions))
    assert len(lines) == 3
    found = {}
    for line in lines:
        dists = {name: _hausdorff(line.points, f(np.linspace(0, 1, 20000))) for name, (f, _, _) in CURVES.items()}
        name = min(dists, key=dists.get)
        assert dists[name] < tol, (name, dists[name] / H)
        found[name] = line
    assert set(found) == set(CURVES)
    assert found["circle"].closed and not found["segment"].closed and not found["helix"].closed
    for name, (_, length, _) in CURVES.items():
        assert found[name].length == pytest.approx(length, rel=0.05)
    # ordered: consecutive points are neighbours along the curve, not jumps across it
    for line in lines:
        steps = np.linalg.norm(np.diff(line.points, axis=0), axis=1)
        assert steps.max() < 10 * H
    assert np.linalg.norm(found["circle"].points[0] - found["circle"].points[-1]) < 10 * H


def test_result_does_not_depend_on_order_or_exact_duplicates():
    pts = _samples(np.random.default_rng(3), False)
    a = extract_polylines(pts)
    b = extract_polylines(np.concatenate([pts[::-1], pts[:100]]))
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.closed == y.closed
        np.testing.assert_allclose(x.points, y.points)


def _t_junction(rng, noise=0.2):
    bar = np.stack([np.linspace(-1, 1, 101), np.zeros(101), np.zeros(101)], 1)
    stem = np.stack([np.zeros(50), np.linspace(H, 1, 50), np.zeros(50)], 1)
    pts = np.concatenate([bar, stem])
    return pts + rng.normal(scale=noise * H, size=pts.shape)


@pytest.mark.parametrize("seed", [0, 1])
def test_t_junction_gives_three_branches(seed):
    lines = extract_polylines(_t_junction(np.random.default_rng(seed)))
    assert len(lines) == 3
    assert sum(line.length for line in lines) == pytest.approx(3.0, rel=0.05)
    tips = {(-1, 0, 0), (1, 0, 0), (0, 1, 0)}
    for line in lines:
        assert not line.closed
        assert line.length == pytest.approx(1.0, rel=0.08)
        ends = sorted([line.points[0], line.points[-1]], key=np.linalg.norm)
        assert np.linalg.norm(ends[0]) < 3 * H, "every branch starts at the junction"
        tip = min(tips, key=lambda q: np.linalg.norm(ends[1] - q))
        assert np.linalg.norm(ends[1] - tip) < 3 * H
        tips.remove(tip)


def test_short_spurs_are_pruned():
    rng = np.random.default_rng(4)
    line = np.stack([np.linspace(0, 2, 101), np.zeros(101), np.zeros(101)], 1)
    twig = np.stack([np.full(3, 1.0), H * np.arange(1, 4), np.zeros(3)], 1)  # 3 spacings off the middle
    pts = np.concatenate([line, twig]) + rng.normal(scale=0.2 * H, size=(104, 3))
    lines = extract_polylines(pts)
    assert len(lines) == 1 and not lines[0].closed
    assert lines[0].length == pytest.approx(2.0, rel=0.03)
    assert np.abs(lines[0].points[:, 1]).max() < 2 * H, "the twig is gone"
    # without pruning (and keeping every piece) the twig is a branch of its own
    unpruned = extract_polylines(pts, spur_length=0, min_length=0)
    assert len(unpruned) == 3


def test_dedupe_removes_noisy_duplicates_and_keeps_lines_thin():
    rng = np.random.default_rng(5)
    line = np.stack([np.linspace(0, 1, 51), np.zeros(51), np.zeros(51)], 1)  # spacing H
    noisy = np.repeat(line, 5, axis=0) + rng.normal(scale=0.01 * H, size=(255, 3))
    out = dedupe_points(noisy[rng.permutation(255)], 0.2 * H)
    assert len(out) == 51
    d, _ = cKDTree(line).query(out)
    assert d.max() < 0.05 * H
    assert len(np.unique(cKDTree(out).query(line)[1])) == 51, "one point per original"
    # a line sampled coarser than the radius is left alone
    np.testing.assert_array_equal(dedupe_points(line, 0.5 * H), line)
    # a densely sampled line is thinned, never collapsed (greedy balls, not connected components)
    dense = np.stack([np.linspace(0, 1, 1001), np.zeros(1001), np.zeros(1001)], 1)
    r = 0.05
    out = dedupe_points(dense, r)
    assert 1 / (2 * r) <= len(out) <= 1 / r + 1
    assert np.ptp(out[:, 0]) > 0.9 and np.abs(out[:, 1:]).max() == 0
    # radius 0: exact duplicates only, first occurrences in input order
    np.testing.assert_array_equal(dedupe_points(np.concatenate([line, line[:7]]), 0), line)
    assert dedupe_points(np.zeros((0, 3)), 0.1).shape == (0, 3)


def test_line_spacing_of_even_and_random_samples():
    even = np.stack([np.linspace(0, 10, 1001), np.zeros(1001), np.zeros(1001)], 1)
    assert line_spacing(even) == pytest.approx(0.01)
    rand = np.zeros((1000, 3))
    rand[:, 0] = np.random.default_rng(6).uniform(0, 10, 1000)
    assert line_spacing(rand) == pytest.approx(0.01, rel=0.15)
    assert line_spacing(np.zeros((1, 3))) == 0.0


def test_resample_and_smoothing_options():
    pts = _t_junction(np.random.default_rng(7))
    lines = extract_polylines(pts, spacing=0.05)
    assert len(lines) == 3
    for line in lines:
        steps = np.linalg.norm(np.diff(line.points, axis=0), axis=1)
        assert steps.max() < 0.055 and steps.mean() == pytest.approx(0.05, rel=0.1)
    # resampling is uniform in arc length along the polyline, ends kept
    bent = np.array([[0.0, 0, 0], [1, 0, 0], [1, 2, 0]])
    q = resample_polyline(bent, False, 0.25)
    assert len(q) == 13 and np.array_equal(q[[0, -1]], bent[[0, -1]])
    np.testing.assert_allclose(np.linalg.norm(np.diff(q, axis=0), axis=1), 0.25)
    # smoothing moves interior points of a zigzag towards its axis, never the ends
    raw = extract_polylines(pts, smooth=0)
    smoothed = extract_polylines(pts, smooth=4)
    assert len(raw) == len(smoothed) == 3
    for a in raw:
        (b,) = [b for b in smoothed if np.array_equal(a.points[[0, -1]], b.points[[0, -1]])]
        assert len(a) == len(b) and b.length < a.length
    ring = resample_polyline(_circle(np.linspace(0, 1, 50, endpoint=False)), True, 0.1)
    assert len(ring) == round(50 * 2 * np.sin(np.pi / 50) / 0.1)  # the 50-gon perimeter / spacing


def test_degenerate_inputs():
    with pytest.raises(PdtError, match="no points"):
        extract_polylines(np.zeros((0, 3)))
    bad = _t_junction(np.random.default_rng(8))
    bad[10, 1] = np.nan
    with pytest.raises(PdtError, match="NaN"):
        extract_polylines(bad)
    with pytest.raises(PdtError, match="NaN"):
        dedupe_points(bad, 0.1)
    with pytest.raises(PdtError, match="shape"):
        extract_polylines(np.zeros((5, 2)))
    with pytest.raises(PdtError, match="radius"):
        extract_polylines(bad[:5] * 0 + 1, radius=-1)
    with pytest.raises(PdtError, match="radius"):
        dedupe_points(np.zeros((3, 3)), float("nan"))
    assert extract_polylines(np.ones((4, 3))) == [], "one distinct point is no line"


def _examples():
    rng = np.random.default_rng(9)
    return [
        Polyline(rng.normal(size=(7, 3)), closed=True),
        Polyline(rng.normal(size=(5, 3)), closed=False),
        Polyline(rng.normal(size=(2, 3)), closed=True),
        Polyline(rng.normal(size=(1, 3)), closed=False),
        Polyline(rng.normal(size=(3, 3)) * 1e-7 + 1 / 3, closed=False),
    ]


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".json"])
def test_writer_round_trip(tmp_path, suffix):
    lines = _examples()
    path = write_polylines(tmp_path / f"lines{suffix}", lines)
    back = read_polylines(path)
    assert len(back) == len(lines)
    for a, b in zip(lines, back):
        assert a.closed == b.closed
        np.testing.assert_array_equal(a.points, b.points)
    assert [p.name for p in tmp_path.iterdir()] == [f"lines{suffix}"], "no temporary file left"
    write_polylines(tmp_path / f"empty{suffix}", [])
    assert read_polylines(tmp_path / f"empty{suffix}") == []
    # plain arrays are written as open polylines
    write_polylines(tmp_path / f"arrays{suffix}", [lines[0].points])
    (back,) = read_polylines(tmp_path / f"arrays{suffix}")
    assert not back.closed and np.array_equal(back.points, lines[0].points)


def test_file_layouts(tmp_path):
    lines = [Polyline(np.eye(3), closed=True), Polyline(np.eye(3)[:2] + 1, closed=False)]
    text = write_polylines(tmp_path / "a.obj", lines).read_text()
    assert [w for w in text.splitlines() if w.startswith("l ")] == ["l 1 2 3 1", "l 4 5"]
    assert sum(w.startswith("v ") for w in text.splitlines()) == 5
    header = write_polylines(tmp_path / "a.ply", lines).read_bytes().split(b"end_header")[0].decode()
    assert "element vertex 5" in header and "element edge 4" in header
    data = json.loads(write_polylines(tmp_path / "a.json", lines).read_text())
    assert data[0]["closed"] is True and data[1]["points"] == [[2.0, 1.0, 1.0], [1.0, 2.0, 1.0]]
    # an extracted result round-trips too
    extracted = extract_polylines(_t_junction(np.random.default_rng(10)))
    back = read_polylines(write_polylines(tmp_path / "t.ply", extracted))
    assert all(np.array_equal(a.points, b.points) for a, b in zip(extracted, back))


def test_bad_files(tmp_path):
    with pytest.raises(PdtError, match="use one of"):
        write_polylines(tmp_path / "a.txt", [])
    with pytest.raises(PdtError, match="does not exist"):
        write_polylines(tmp_path / "missing" / "a.obj", [])
    with pytest.raises(PdtError, match="NaN"):
        write_polylines(tmp_path / "a.obj", [np.full((2, 3), np.nan)])
    with pytest.raises(PdtError, match="shape"):
        write_polylines(tmp_path / "a.obj", [np.zeros((2, 2))])
    assert not (tmp_path / "a.obj").exists()
    with pytest.raises(PdtError, match="not found"):
        read_polylines(tmp_path / "nothing.obj")
    (tmp_path / "bad.obj").write_text("v 0 0 0\nl 1 7\n")
    with pytest.raises(PdtError, match="out of range"):
        read_polylines(tmp_path / "bad.obj")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(PdtError, match="JSON"):
        read_polylines(tmp_path / "bad.json")
    (tmp_path / "bad.ply").write_bytes(b"not a ply")
    with pytest.raises(PdtError, match="PLY"):
        read_polylines(tmp_path / "bad.ply")
    # a truncated binary PLY
    data = write_polylines(tmp_path / "t.ply", _examples()).read_bytes()
    (tmp_path / "t.ply").write_bytes(data[:-10])
    with pytest.raises(PdtError, match="truncated"):
        read_polylines(tmp_path / "t.ply")


def test_ascii_ply_with_shared_vertices_is_refused(tmp_path):
    ok = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n" \
         "element edge 2\nproperty int vertex1\nproperty int vertex2\nend_header\n0 0 0\n1 0 0\n2 0 0\n0 1\n1 2\n"
    (tmp_path / "ok.ply").write_text(ok)
    (line,) = read_polylines(tmp_path / "ok.ply")
    assert not line.closed and line.points[:, 0].tolist() == [0, 1, 2]
    star = ok.replace("element vertex 3", "element vertex 4").replace("element edge 2", "element edge 3")
    star = star.replace("2 0 0\n", "2 0 0\n3 0 0\n") + "1 3\n"
    (tmp_path / "star.ply").write_text(star)
    with pytest.raises(PdtError, match="more than two edges"):
        read_polylines(tmp_path / "star.ply")
