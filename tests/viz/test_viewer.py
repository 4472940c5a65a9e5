"""The HTML viewer (pdt.viz.viewer) and the scene loaders (pdt.viz.scene).

The browser tests open the page in headless Chromium (Debian's `chromium` package, driven by
Playwright's Python client with the system browser) and check what a person would: the canvas
shows something, the time slider and the layer toggles change the picture, the page makes no
network request and logs no error.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

from pdt.errors import PdtError
from pdt.geometry.io import Mesh, save_mesh, save_points_ply
from pdt.viz.loaders import load_scene
from pdt.viz.scene import PointLayer, SegmentLayer, TrajectoryLayer
from pdt.viz.viewer import scene_html, view

# ---------------------------------------------------------------------------------------------
# fixtures: pdt outputs written with pdt's own writers


def write_sample_dir(root: Path, records: int = 6, n: int = 400, seed: int = 0) -> Path:
    """A synthetic `pdt sample` output: surface points of a box moving to its 8 corners."""
    rng = np.random.default_rng(seed)
    box = trimesh.creation.box((1.0, 0.6, 0.8))
    save_mesh(root / "input.obj", Mesh(np.asarray(box.vertices), np.asarray(box.faces)))
    ref, _ = trimesh.sample.sample_surface(box, n, seed=seed)
    corners = np.asarray(box.vertices, dtype=np.float64)
    labels = np.argmin(((ref[:, None] - corners[None]) ** 2).sum(-1), axis=1)
    final = corners[labels] + 0.01 * rng.standard_normal(ref.shape)
    ts = np.linspace(1000, 0, records).astype(np.int64)
    xs = np.stack([final + (t / 1000) * rng.standard_normal(ref.shape) for t in ts]).astype(np.float32)
    x0s = np.stack([final + 0.3 * (t / 1000) * rng.standard_normal(ref.shape) for t in ts]).astype(np.float32)
    out = root / "sample"
    out.mkdir(parents=True, exist_ok=True)
    save_points_ply(out / "points.ply", final, {"ref_x": ref[:, 0], "ref_y": ref[:, 1], "ref_z": ref[:, 2],
                                                "cluster": labels})
    save_points_ply(out / "structure.ply", corners, {"size": np.bincount(labels, minlength=8).astype(np.int64)})
    with open(out / "trajectory.npz", "wb") as f:
        np.savez_compressed(f, t=ts, x=xs, x0=x0s, reference=ref.astype(np.float32))
    (out / "structure.json").write_text(json.dumps({"input": str(root / "input.obj"), "structure": corners.tolist(),
                                                     "cluster_sizes": np.bincount(labels, minlength=8).tolist()}))
    return out


def write_remesh_outputs(root: Path) -> tuple[Path, Path]:
    """An input mesh and a 'remeshed' one with its OUT.keypoints.ply sibling."""
    box = trimesh.creation.box((1.0, 0.6, 0.8))
    src = root / "input.obj"
    save_mesh(src, Mesh(np.asarray(box.vertices), np.asarray(box.faces)))
    sphere = trimesh.creation.icosphere(2, radius=0.5)
    out = root / "remeshed.obj"
    save_mesh(out, Mesh(np.asarray(sphere.vertices), np.asarray(sphere.faces)))
    save_points_ply(root / "remeshed.keypoints.ply", np.asarray(sphere.vertices)[:30])
    return src, out


RIGNET = """joints hips 0.0 0.0 0.0
joints spine 0.0 0.3 0.0
joints head 0.0 0.6 0.0
joints arm_l 0.3 0.35 0.0
joints arm_r -0.3 0.35 0.0
root hips
hier hips spine
hier spine head
hier spine arm_l
hier spine arm_r
"""

LINES_OBJ = """v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
l 1 2 3 4 1
l 5 6
"""


def write_skinned_gltf(path: Path) -> Path:
    """A minimal skinned glTF 2.0 (JSON + data-URI buffer): a box bound to two joints."""
    import base64

    box = trimesh.creation.box((0.4, 1.0, 0.4))
    v = np.asarray(box.vertices, dtype="<f4")
    f = np.asarray(box.faces, dtype="<u2")
    joints = np.zeros((len(v), 4), dtype="u1")
    joints[:, 0] = (v[:, 1] > 0).astype("u1")
    weights = np.zeros((len(v), 4), dtype="<f4")
    weights[:, 0] = 1.0
    blobs = [v.tobytes(), f.tobytes(), joints.tobytes(), weights.tobytes()]
    views, offset = [], 0
    for b in blobs:
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(b)})
        offset += len(b)
    data = b"".join(blobs)
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0, "skin": 0, "name": "body"},
                  {"name": "hips", "translation": [0, -0.2, 0], "children": [2]},
                  {"name": "chest", "translation": [0, 0.5, 0]}],
        "skins": [{"joints": [1, 2]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 2, "WEIGHTS_0": 3}, "indices": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(v), "type": "VEC3",
             "min": v.min(axis=0).tolist(), "max": v.max(axis=0).tolist()},
            {"bufferView": 1, "componentType": 5123, "count": f.size, "type": "SCALAR"},
            {"bufferView": 2, "componentType": 5121, "count": len(v), "type": "VEC4"},
            {"bufferView": 3, "componentType": 5126, "count": len(v), "type": "VEC4"},
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": len(data),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode()}],
    }
    path.write_text(json.dumps(doc))
    return path


# ---------------------------------------------------------------------------------------------
# scene loading (no browser)


def test_sample_dir_layers(tmp_path):
    d = write_sample_dir(tmp_path)
    s = load_scene([d])
    assert s.names() == ["input mesh", "reference points", "transformed points", "trajectory", "structure points"]
    traj = s["trajectory"]
    assert isinstance(traj, TrajectoryLayer) and traj.num_frames == 6 and traj.x.shape == (6, 400, 3)
    assert traj.colors is not None  # coloured by the clusters of points.ply
    pts = s["transformed points"]
    assert isinstance(pts, PointLayer) and pts.colors.shape == (400, 3) and len(np.unique(pts.colors, axis=0)) == 8
    # with a trajectory, the final points start hidden (the trajectory's last record shows them)
    assert not s["transformed points"].visible and s["trajectory"].visible
    assert s["structure points"].sizes is not None and len(s["structure points"].points) == 8
    # a mesh given by the user replaces the input mesh that structure.json names
    s2 = load_scene([tmp_path / "input.obj", d])
    assert s2.names()[0] == "mesh" and "input mesh" not in s2
    assert not s2.has_offsets


def test_two_meshes_side_by_side_and_siblings(tmp_path):
    src, out = write_remesh_outputs(tmp_path)
    s = load_scene([src, out])
    assert s.names() == ["mesh (input.obj)", "mesh (remeshed.obj)", "keypoints"]
    first, second, kp = s.layers
    assert np.all(first.offset == 0) and second.offset[0] > 0 and np.all(kp.offset == second.offset)
    lo, hi = s.bounds(side_by_side=True)
    assert hi[0] > s.bounds(side_by_side=False)[1][0]
    # side by side: the boxes do not overlap along x
    assert (second.vertices[:, 0] + second.offset[0]).min() > first.vertices[:, 0].max()
    s2 = load_scene([src, out], siblings=False)
    assert "keypoints" not in s2
    with pytest.raises(PdtError):
        load_scene([src], layout="diagonal")


def test_rig_and_lines_layers(tmp_path):
    rig = tmp_path / "rig.txt"
    rig.write_text(RIGNET)
    lines = tmp_path / "lines.obj"
    lines.write_text(LINES_OBJ)
    s = load_scene([rig, lines])
    bones, joints, fl = s["bones"], s["joints"], s["feature lines"]
    assert isinstance(bones, SegmentLayer) and sorted(map(tuple, bones.segments)) == [(0, 1), (1, 2), (1, 3), (1, 4)]
    assert isinstance(joints, PointLayer) and joints.style == "spheres" and len(joints.points) == 5
    assert isinstance(fl, SegmentLayer) and len(fl.segments) == 4 + 1  # a closed square and one segment
    # the mesh `pdt rig` writes beside a RigNet .txt is loaded with it
    box = trimesh.creation.box()
    save_mesh(tmp_path / "rig.obj", Mesh(np.asarray(box.vertices), np.asarray(box.faces)))
    assert load_scene([rig]).names() == ["mesh", "bones", "joints"]


def test_skinned_gltf_layers(tmp_path):
    s = load_scene([write_skinned_gltf(tmp_path / "rig.gltf")])
    assert s.names() == ["mesh", "bones", "joints"]
    assert np.allclose(s["joints"].points, [[0, -0.2, 0], [0, 0.3, 0]])
    assert s["bones"].segments.tolist() == [[0, 1]]
    # a glTF without a skin is just a mesh
    plain = tmp_path / "plain.glb"
    box = trimesh.creation.box()
    save_mesh(plain, Mesh(np.asarray(box.vertices), np.asarray(box.faces)))
    assert load_scene([plain]).names() == ["mesh"]


def test_rig_and_line_writers_round_trip(tmp_path):
    """What `pdt rig` and `pdt lines` write (their own writers) loads as layers."""
    from pdt.lines.polyline_io import write_polylines
    from pdt.lines.polylines import Polyline
    from pdt.rigging.gltf import write_glb
    from pdt.rigging.io import write_rig_json
    from pdt.rigging.rig import Rig

    rig = Rig(["hips", "spine", "head"], [[0, 0, 0], [0, 0.3, 0], [0, 0.6, 0]], [-1, 0, 1])
    box = trimesh.creation.box((0.4, 1.0, 0.4))
    v, f = np.asarray(box.vertices), np.asarray(box.faces)
    w = np.zeros((len(v), 3))
    w[np.arange(len(v)), (v[:, 1] > 0).astype(int)] = 1.0
    rig_w = Rig(rig.names, rig.joints, rig.parents, weights=w)
    s = load_scene([write_glb(tmp_path / "rig.glb", v, f, rig_w)])
    assert s.names() == ["mesh", "bones", "joints"] and len(s["bones"].segments) == 2
    s = load_scene([write_rig_json(tmp_path / "rig.json", rig)])
    assert s.names() == ["bones", "joints"] and np.allclose(s["joints"].points, rig.joints)
    square = Polyline(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float), True)
    seg = np.array([[0, 0, 1], [1, 0, 1]], float)
    for suffix in (".obj", ".ply", ".json"):
        path = write_polylines(tmp_path / f"lines{suffix}", [square, seg])
        layer = load_scene([path])["feature lines"]
        assert isinstance(layer, SegmentLayer) and len(layer.segments) == 5, suffix


def test_loader_errors(tmp_path):
    with pytest.raises(PdtError, match="not found"):
        load_scene([tmp_path / "missing.obj"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(PdtError, match="not a `pdt sample` output"):
        load_scene([tmp_path / "empty"])
    (tmp_path / "x.txt").write_text("hello world\n")
    with pytest.raises(PdtError, match="not a RigNet rig"):
        load_scene([tmp_path / "x.txt"])
    (tmp_path / "x.foo").write_text("1")
    with pytest.raises(PdtError, match="cannot show"):
        load_scene([tmp_path / "x.foo"])
    bad = tmp_path / "t.npz"
    with open(bad, "wb") as f:
        np.savez(f, y=np.zeros(3))
    with pytest.raises(PdtError, match="not a pdt trajectory"):
        load_scene([bad])
    with pytest.raises(PdtError, match="HTML"):
        view([tmp_path / "x.foo"], tmp_path / "v.png")


def test_html_is_self_contained(tmp_path):
    d = write_sample_dir(tmp_path, records=12)
    out = view([d], tmp_path / "v.html", max_frames=5)
    text = out.read_text()
    # nothing is fetched: no src/href attributes, no remote script, no stylesheet link
    assert not re.search(r"\b(src|href)\s*=", text)
    assert "<link" not in text and "http://" not in text and "https://" not in text
    payload = json.loads(re.search(r'<script id="pdt-data" type="application/json">(.*?)</script>', text, re.S)
                         .group(1).replace("<\\/", "</"))
    traj = next(layer for layer in payload["layers"] if layer["kind"] == "trajectory")
    assert traj["frames"] == 5 and traj["t"][0] == 1000 and traj["t"][-1] == 0  # first and last kept
    x = np.frombuffer(base64.b64decode(traj["x"]["b64"]), "<f4")
    assert x.size == 5 * 400 * 3
    # the three.js licence travels with the package
    import pdt.viz

    vendor = Path(pdt.viz.__file__).parent / "vendor" / "three"
    assert "MIT License" in (vendor / "LICENSE").read_text()
    assert len(scene_html(load_scene([d]))) < 3_000_000
    # hide / only
    out = view([d], tmp_path / "h.html", hide=["structure points"], only=["trajectory", "structure points"])
    text = out.read_text()
    payload = json.loads(re.search(r'<script id="pdt-data" type="application/json">(.*?)</script>', text, re.S)
                         .group(1).replace("<\\/", "</"))
    assert [(x["name"], x["visible"]) for x in payload["layers"]] == [("trajectory", True), ("structure points", False)]


# ---------------------------------------------------------------------------------------------
# the browser


def _chromium() -> str | None:
    for cand in (os.environ.get("PDT_CHROMIUM"), "/usr/lib/chromium/chromium", shutil.which("chromium"),
                 shutil.which("chromium-browser"), shutil.which("google-chrome")):
        if cand and Path(cand).is_file() and os.access(cand, os.X_OK):
            return cand
    return None


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="the browser tests need the playwright package "
                                   "(pip install playwright; the system Chromium is used, no browser download)")
    exe = _chromium()
    if exe is None:
        pytest.skip("no Chromium found: install Debian's chromium (apt-get install chromium chromium-driver) "
                    "or set PDT_CHROMIUM")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, headless=True,
                              args=["--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--ignore-gpu-blocklist",
                                    "--no-sandbox"])
        yield b
        b.close()


class Page:
    """A page of the viewer with every request and console message recorded."""

    def __init__(self, browser, html: Path):
        self.context = browser.new_context(viewport={"width": 640, "height": 480}, device_scale_factor=1,
                                           service_workers="block")
        self.requests, self.blocked, self.errors = [], [], []
        page_url = html.resolve().as_uri()

        def route(r):
            if r.request.url == page_url:
                r.continue_()
            else:  # nothing else may be fetched
                self.blocked.append(r.request.url)
                r.abort()

        self.context.route("**/*", route)
        self.page = self.context.new_page()
        self.page.on("request", lambda req: self.requests.append(req.url))
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type in ("error", "assert") else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(page_url)
        self.page.wait_for_function("window.pdtViewer !== undefined", timeout=30_000)
        state = self.page.evaluate("({ready: window.pdtViewer.ready, error: window.pdtViewer.error || null})")
        assert state["ready"], f"the viewer failed: {state['error']}; console: {self.errors}"
        self.page_url = page_url

    def js(self, expr: str):
        return self.page.evaluate(expr)

    def shot(self) -> np.ndarray:
        from PIL import Image

        # the WebGL canvas's own pixels (the page keeps its drawing buffer), without the panels over it
        url = self.page.evaluate("document.querySelector('#pdt-canvas canvas').toDataURL('image/png')")
        png = base64.b64decode(url.split(",", 1)[1])
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.float64)

    def screenshot_centre(self) -> np.ndarray:
        """A real screenshot of the page (what the compositor shows), cropped clear of the panels."""
        from PIL import Image

        img = np.asarray(Image.open(io.BytesIO(self.page.screenshot())).convert("RGB")).astype(np.float64)
        return img[70:400, 340:620]

    def check_clean(self):
        assert self.errors == [], f"console errors: {self.errors}"
        assert self.blocked == [], f"the page tried to fetch: {self.blocked}"
        # the page itself, plus the blob: URLs the bootstrap makes from its own inlined scripts
        others = [u for u in self.requests if u != self.page_url and not u.startswith(("blob:", "data:"))]
        assert others == [], f"requests besides the page: {others}"

    def close(self):
        self.context.close()


def _differs(a: np.ndarray, b: np.ndarray, at_least: float = 0.05) -> float:
    """The mean absolute pixel difference, asserted above `at_least` (0..255 scale)."""
    d = float(np.abs(a - b).mean())
    assert d > at_least, f"the picture did not change (mean difference {d:.4f})"
    return d


def _not_blank(img: np.ndarray) -> None:
    assert img.std() > 5.0, f"the canvas looks blank (std {img.std():.2f})"
    background = np.array([244, 245, 247], dtype=np.float64)
    drawn = (np.abs(img - background).sum(axis=2) > 30).mean()
    assert drawn > 0.01, f"only {drawn:.2%} of the canvas is drawn"


def test_viewer_sample_in_chromium(browser, tmp_path):
    d = write_sample_dir(tmp_path)
    html = view([d], tmp_path / "sample.html")
    pg = Page(browser, html)
    try:
        layers = {layer["name"]: layer for layer in pg.js("window.pdtViewer.layers()")}
        assert set(layers) == {"input mesh", "reference points", "transformed points", "trajectory", "structure points"}
        assert pg.js("window.pdtViewer.frames") == 6 and pg.js("window.pdtViewer.frame()") == 5

        final = pg.shot()
        _not_blank(final)
        seen = pg.screenshot_centre()
        _not_blank(seen)

        # the slider, as a person moves it: focus it and press Home (to record 0: noise)
        pg.page.focus("#pdt-slider")
        pg.page.keyboard.press("Home")
        pg.page.wait_for_function("window.pdtViewer.frame() === 0")
        pg.js("window.pdtViewer.render()")
        noise = pg.shot()
        _differs(final, noise)
        assert "record 1/6" in pg.page.inner_text("#pdt-time")
        # and through the hook; the x0 estimate differs from x_t
        pg.js("window.pdtViewer.setFrame(2)")
        x_t = pg.shot()
        _differs(noise, x_t)
        pg.js("window.pdtViewer.setShowX0(true)")
        _differs(x_t, pg.shot())
        pg.js("window.pdtViewer.setShowX0(false)")
        pg.js("window.pdtViewer.setFrame(5)")
        back = pg.shot()
        assert np.abs(back - final).mean() < 0.5, "returning to the last record did not restore the picture"

        # toggling a layer off changes the picture; on again restores it (the checkbox, clicked)
        pg.page.click('input[data-layer="trajectory"]')
        pg.js("window.pdtViewer.render()")
        assert not {x["name"]: x for x in pg.js("window.pdtViewer.layers()")}["trajectory"]["visible"]
        hidden = pg.shot()
        _differs(final, hidden)
        _differs(seen, pg.screenshot_centre())
        pg.page.click('input[data-layer="trajectory"]')
        pg.js("window.pdtViewer.render()")
        assert np.abs(pg.shot() - final).mean() < 0.5, "showing the layer again did not restore the picture"
        # the hook does the same for the mesh
        pg.js("window.pdtViewer.setLayerVisible('input mesh', false)")
        _differs(final, pg.shot())
        pg.js("window.pdtViewer.setLayerVisible('input mesh', true)")
        assert np.abs(pg.shot() - final).mean() < 0.5

        # play runs through the records and stops at the last
        pg.js("window.pdtViewer.setFrame(0)")
        pg.page.click("#pdt-play")
        pg.page.wait_for_function("window.pdtViewer.frame() === 5", timeout=10_000)
        pg.check_clean()
    finally:
        pg.close()


def test_viewer_meshes_rig_lines_in_chromium(browser, tmp_path):
    src, out = write_remesh_outputs(tmp_path)
    rig = tmp_path / "rig.txt"
    rig.write_text(RIGNET)
    lines = tmp_path / "lines.obj"
    lines.write_text(LINES_OBJ)
    html = view([src, out, rig, lines], tmp_path / "all.html")
    pg = Page(browser, html)
    try:
        names = [x["name"] for x in pg.js("window.pdtViewer.layers()")]
        assert names == ["mesh (input.obj)", "mesh (remeshed.obj)", "keypoints", "bones", "joints", "feature lines"]
        assert pg.js("window.pdtViewer.frames") == 0
        assert not pg.page.is_visible("#pdt-timebar")  # no trajectory, no slider
        base = pg.shot()
        _not_blank(base)
        # overlay vs side by side
        pg.page.click("text=side by side")
        pg.js("window.pdtViewer.render()")
        _differs(base, pg.shot())
        pg.js("window.pdtViewer.setSideBySide(true)")
        assert np.abs(pg.shot() - base).mean() < 0.5
        # wireframe on the remeshed mesh
        pg.js("window.pdtViewer.setMeshStyle('mesh (remeshed.obj)', true, true)")
        _differs(base, pg.shot())
        pg.js("window.pdtViewer.setMeshStyle('mesh (remeshed.obj)', true, false)")
        # each overlay layer is visible: hiding it changes the picture
        for name in ("bones", "joints", "feature lines", "keypoints"):
            pg.js(f"window.pdtViewer.setLayerVisible({name!r}, false)")
            _differs(base, pg.shot(), at_least=0.01)
            pg.js(f"window.pdtViewer.setLayerVisible({name!r}, true)")
        pg.check_clean()
    finally:
        pg.close()
