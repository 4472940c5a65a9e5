"""Static pictures (pdt.viz.render): PNG and GIF of the requested size, not blank, and
different for different inputs; the side-by-side comparison and the report helper."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from pdt.errors import PdtError
from pdt.geometry.io import Mesh, save_mesh, save_points_ply
from pdt.viz.render import compare, embed_png_markdown, parse_view, render, report_figure
from pdt.viz.scene import Scene

Image = pytest.importorskip("PIL.Image", reason="rendering needs pillow")
pytest.importorskip("matplotlib", reason="rendering needs matplotlib")


def write_sample_dir(out: Path, shape: str = "box", records: int = 5, n: int = 300, seed: int = 0) -> Path:
    """A synthetic `pdt sample` output: surface points moving to the shape's vertices."""
    rng = np.random.default_rng(seed)
    mesh = trimesh.creation.box((1.0, 0.6, 0.8)) if shape == "box" else trimesh.creation.icosphere(1, radius=0.5)
    ref, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    corners = np.asarray(mesh.vertices, dtype=np.float64)
    labels = np.argmin(((ref[:, None] - corners[None]) ** 2).sum(-1), axis=1)
    final = corners[labels] + 0.01 * rng.standard_normal(ref.shape)
    ts = np.linspace(1000, 0, records).astype(np.int64)
    xs = np.stack([final + (t / 1000) * rng.standard_normal(ref.shape) for t in ts]).astype(np.float32)
    out.mkdir(parents=True, exist_ok=True)
    save_points_ply(out / "points.ply", final, {"ref_x": ref[:, 0], "ref_y": ref[:, 1], "ref_z": ref[:, 2],
                                                "cluster": labels})
    save_points_ply(out / "structure.ply", corners, {"size": np.bincount(labels, minlength=len(corners))})
    with open(out / "trajectory.npz", "wb") as f:
        np.savez_compressed(f, t=ts, x=xs, x0=xs, reference=ref.astype(np.float32))
    return out


def write_mesh(path: Path, shape: str) -> Path:
    m = trimesh.creation.box((1.0, 0.6, 0.8)) if shape == "box" else trimesh.creation.icosphere(2, radius=0.5)
    return save_mesh(path, Mesh(np.asarray(m.vertices), np.asarray(m.faces)))


def pixels(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB")).astype(np.float64)


def assert_not_blank(img: np.ndarray, min_drawn: float = 0.01) -> None:
    assert img.std() > 5.0, f"blank picture (std {img.std():.2f})"
    background = np.median(img.reshape(-1, 3), axis=0)
    drawn = (np.abs(img - background).sum(axis=2) > 30).mean()
    assert drawn > min_drawn, f"only {drawn:.2%} of the picture is drawn"


def differs(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether at least 0.2% of the pixels changed visibly."""
    return (np.abs(a - b).sum(axis=2) > 30).mean() > 0.002


def test_png_size_not_blank_and_differs(tmp_path):
    box, sphere = write_mesh(tmp_path / "box.obj", "box"), write_mesh(tmp_path / "sphere.obj", "sphere")
    a = render([box], tmp_path / "a.png", size=(333, 217))
    b = render([sphere], tmp_path / "b.png", size="333x217")
    with Image.open(a) as im:
        assert im.size == (333, 217) and im.format == "PNG"
    pa, pb = pixels(a), pixels(b)
    assert pb.shape == (217, 333, 3)
    assert_not_blank(pa)
    assert_not_blank(pb)
    assert differs(pa, pb)
    # the view changes the picture; so does the wireframe
    c = pixels(render([box], tmp_path / "c.png", size=(333, 217), view="top"))
    assert differs(pa, c)
    d = pixels(render([box], tmp_path / "d.png", size=(333, 217), view=(10, 30), wireframe=True))
    assert differs(pa, d)


def test_png_of_sample_dir_and_layers(tmp_path):
    d = write_sample_dir(tmp_path / "s")
    full = pixels(render([d], tmp_path / "full.png", size=(240, 180), title="sample"))
    assert full.shape == (180, 240, 3)
    assert_not_blank(full)
    noise = pixels(render([d], tmp_path / "noise.png", size=(240, 180), title="sample", frame=0))
    assert differs(full, noise)
    only = pixels(render([d], tmp_path / "only.png", size=(240, 180), title="sample", only=["structure points"]))
    assert differs(full, only)
    with pytest.raises(PdtError, match="frame"):
        render([d], tmp_path / "bad.png", frame=99)
    with pytest.raises(PdtError, match="no layer"):
        render([d], tmp_path / "bad.png", only=["bogus"])


def test_gif_trajectory(tmp_path):
    a = render([write_sample_dir(tmp_path / "a", "box")], tmp_path / "a.gif", size=(200, 150), fps=10)
    b = render([write_sample_dir(tmp_path / "b", "sphere", seed=1)], tmp_path / "b.gif", size=(200, 150))
    frames = {}
    for name, path in (("a", a), ("b", b)):
        with Image.open(path) as im:
            assert im.format == "GIF" and im.size == (200, 150) and im.n_frames == 5
            seq = []
            for i in range(im.n_frames):
                im.seek(i)
                seq.append(np.asarray(im.convert("RGB")).astype(np.float64))
            frames[name] = seq
    for seq in frames.values():
        for f in seq:
            assert f.shape == (150, 200, 3)
            assert_not_blank(f, min_drawn=0.005)  # points only: sparse
        assert differs(seq[0], seq[-1])  # noise -> structure
    assert differs(frames["a"][-1], frames["b"][-1])
    # max_frames keeps the first and the last record
    c = render([tmp_path / "a"], tmp_path / "c.gif", size=(120, 90), max_frames=2)
    with Image.open(c) as im:
        assert im.n_frames == 2


def test_compare_and_report_figure(tmp_path):
    box, sphere = write_mesh(tmp_path / "box.obj", "box"), write_mesh(tmp_path / "sphere.obj", "sphere")
    s = Scene()
    s.add_mesh("mesh", np.asarray(trimesh.creation.box().vertices) * 0.4, np.asarray(trimesh.creation.box().faces))
    s.add_points("keypoints", np.asarray(trimesh.creation.box().vertices) * 0.4, size=2.0, style="spheres")
    out = compare([("qem", [box]), ("pdt", [sphere]), ("arrays", s)], tmp_path / "cmp.png", size=(501, 203),
                  title="remeshing")
    img = pixels(out)
    assert img.shape == (203, 501, 3)
    assert_not_blank(img)
    thirds = [img[:, k * 167:(k + 1) * 167] for k in range(3)]
    assert differs(thirds[0], thirds[1]) and differs(thirds[1], thirds[2])

    # in-memory meshes, as the evaluation has them
    sph = trimesh.creation.icosphere(1)
    one = compare([("a", Mesh(np.asarray(sph.vertices), np.asarray(sph.faces)))], tmp_path / "one.png", size=(100, 90))
    assert_not_blank(pixels(one))
    with pytest.raises(PdtError, match="nothing to draw"):
        render([box], tmp_path / "none.png", hide=["mesh"])

    report = tmp_path / "reports" / "remesh.md"
    report.parent.mkdir()
    line = report_figure(report, "shape 1: box", [box], size=(160, 120), view="front")
    assert line == "![shape 1: box](remesh_figures/shape_1_box.png)"
    assert (report.parent / "remesh_figures" / "shape_1_box.png").is_file()
    line = report_figure(report, "methods", figures=[("a", [box]), ("b", [sphere])], size=(320, 120))
    assert line.endswith("(remesh_figures/methods.png)")
    assert embed_png_markdown(tmp_path / "x y.png", report, "a [b]") == "![a (b)](<../x y.png>)"


def test_render_errors(tmp_path):
    box = write_mesh(tmp_path / "box.obj", "box")
    with pytest.raises(PdtError, match="trajectory"):
        render([box], tmp_path / "x.gif")
    with pytest.raises(PdtError, match=".png or .gif"):
        render([box], tmp_path / "x.jpg")
    with pytest.raises(PdtError, match="view"):
        render([box], tmp_path / "x.png", view="sideways")
    with pytest.raises(PdtError, match="size"):
        render([box], tmp_path / "x.png", size=(4, 4))
    with pytest.raises(PdtError, match="size"):
        render([box], tmp_path / "x.png", size="big")
    assert parse_view("10,-20") == (10.0, -20.0) and parse_view("front") == (0.0, -90.0)
    assert not (tmp_path / "x.png").exists()
    # nothing half-written is left behind by a failing render
    assert [p.name for p in tmp_path.iterdir()] == ["box.obj"]


def test_cli_view_and_render_verbs(tmp_path, capsys):
    """`pdt view` and `pdt render` on a real `pdt sample`-shaped output and a mesh; bad input is one
    error line and no file."""
    from pdt.cli import main

    out = write_sample_dir(tmp_path / "sample")
    mesh = write_mesh(tmp_path / "box.obj", "box")
    html = tmp_path / "view.html"
    assert main(["view", str(out), str(mesh), "-o", str(html)]) == 0
    text = html.read_text()
    assert "<canvas" in text or "pdtViewer" in text
    png, gif = tmp_path / "r.png", tmp_path / "r.gif"
    assert main(["render", str(out), "-o", str(png), "--size", "320x240"]) == 0
    assert main(["render", str(out), "-o", str(gif), "--size", "200x150"]) == 0
    with Image.open(png) as im:
        assert im.size == (320, 240)
    with Image.open(gif) as im:
        assert im.size == (200, 150) and im.n_frames == 5
    cmp = tmp_path / "cmp.png"
    assert main(["render", str(mesh), str(write_mesh(tmp_path / "ball.obj", "sphere")), "-o", str(cmp),
                 "--compare", "--size", "400x200"]) == 0
    assert_not_blank(pixels(cmp))
    capsys.readouterr()
    empty = tmp_path / "empty.obj"
    empty.write_text("")
    assert main(["view", str(empty), "-o", str(tmp_path / "bad.html")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pdt: error:")
    assert not (tmp_path / "bad.html").exists()


# ---------------------------------------------------------------------------------------------
# framing: the whole object inside the picture, whatever its proportions, the view and the size


def write_long_box(path: Path, extents=(20.0, 1.0, 1.0)) -> Path:
    m = trimesh.creation.box(extents)
    return save_mesh(path, Mesh(np.asarray(m.vertices), np.asarray(m.faces)))


def drawn_extent(img: np.ndarray, what: str, min_margin: int = 2, min_span: float = 0.4) -> None:
    """The non-background pixels of `img` keep `min_margin` pixels from every side, and span at
    least `min_span` of its width or of its height (an empty or tiny picture fails)."""
    mask = (np.abs(img - 255.0).sum(axis=2) > 30)
    assert mask.any(), f"{what}: nothing drawn"
    ys, xs = np.nonzero(mask)
    h, w = mask.shape
    margins = {"left": int(xs.min()), "right": int(w - 1 - xs.max()),
               "top": int(ys.min()), "bottom": int(h - 1 - ys.max())}
    assert min(margins.values()) >= min_margin, f"{what}: the object touches the border, margins (px) {margins}"
    span = max((xs.max() - xs.min() + 1) / w, (ys.max() - ys.min() + 1) / h)
    assert span >= min_span, f"{what}: the object spans only {span:.0%} of the picture"


def test_render_keeps_a_long_object_inside_the_frame(tmp_path):
    from pdt.cli import main

    bar = write_long_box(tmp_path / "bar.obj")
    fence = write_long_box(tmp_path / "fence.obj", (20.0, 2.0, 0.2))
    png = tmp_path / "cli.png"
    assert main(["render", str(bar), "-o", str(png)]) == 0  # the defaults: iso, 800x600
    drawn_extent(pixels(png), "pdt render bar.obj", min_span=0.6)
    for path in (bar, fence):
        for size in ((400, 400), (300, 500), (900, 250)):
            for view in ("iso", "front", (35, 20)):
                img = pixels(render([path], tmp_path / "r.png", size=size, view=view))
                drawn_extent(img, f"{path.name} {size} view {view}")
    # dots are kept inside with their size: a long point cloud seen from the front
    s = Scene()
    s.add_points("points", trimesh.sample.sample_surface(trimesh.creation.box((20.0, 1.0, 1.0)), 400, seed=0)[0],
                 size=3.0)
    drawn_extent(pixels(render(s, tmp_path / "p.png", size=(300, 300), view="front")), "points, front")


def test_compare_panels_keep_long_objects_inside(tmp_path):
    from pdt.cli import main

    bar, cube = write_long_box(tmp_path / "bar.obj"), write_long_box(tmp_path / "cube.obj", (1.0, 1.0, 1.0))
    tall = write_long_box(tmp_path / "tall.obj", (1.0, 20.0, 1.0))
    png = tmp_path / "cmp.png"
    assert main(["render", str(bar), str(cube), "-o", str(png), "--compare"]) == 0  # 800x600, iso
    img = pixels(png)
    w = img.shape[1]
    # below the panels' titles (the file names)
    drawn_extent(img[40:, : w // 2], "--compare, the bar's panel", min_span=0.6)
    drawn_extent(img[40:, w // 2:], "--compare, the cube's panel", min_span=0.02)
    # untitled panels, each as a whole, at several sizes and views
    for size in ((1200, 420), (600, 600), (900, 300)):
        for view in ("iso", "front", "left"):
            img = pixels(compare([("", [bar]), ("", [tall])], tmp_path / "c.png", size=size, view=view))
            w = img.shape[1]
            drawn_extent(img[:, : w // 2], f"compare {size} view {view}, left panel", min_span=0.02)
            drawn_extent(img[:, w // 2:], f"compare {size} view {view}, right panel", min_span=0.02)
