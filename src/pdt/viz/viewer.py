"""`view(files, out)`: one self-contained HTML page showing pdt's outputs in 3D.

The page needs no network: three.js (vendored under pdt/viz/vendor/three, MIT, with its
licence) and the viewer's own script (pdt/viz/assets/viewer.js) are gzipped and inlined as
base64; a small classic script inflates them with the browser's DecompressionStream, turns them
into blob: module URLs (rewriting their `import ... from 'three'` specifiers to those URLs) and
imports the viewer. The data travel as JSON with float32 / uint32 / uint8 arrays in base64.

The page shows every layer of the Scene with a checkbox (meshes also with "shaded" and
"wireframe"), orbit / pan / zoom (three.js OrbitControls: left drag, right drag, wheel), a
"side by side" toggle when the scene has offsets (an input and its remeshed result), and, for a
trajectory, a time slider with a play button and a "show x0 estimate" toggle.

Tests and scripts can drive it through `window.pdtViewer` once `window.pdtViewer.ready` is true:
`layers()`, `setLayerVisible(name, bool)`, `setMeshStyle(name, shaded, wireframe)`, `frames`,
`frame()`, `setFrame(i)`, `setShowX0(bool)`, `setSideBySide(bool)`, `resetView()`, `render()`.
On failure `window.pdtViewer = {ready: false, error}` and the error is logged to the console.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.viz.loaders import to_scene
from pdt.viz.scene import MeshLayer, PointLayer, Scene, SegmentLayer, TrajectoryLayer

__all__ = ["view", "scene_html", "THREE_VERSION"]

THREE_VERSION = "0.187.0"


def view(files, out, *, layout: str = "side", siblings: bool = True, title: str | None = None,
         hide: list[str] | None = None, only: list[str] | None = None, up: str = "y", fps: float = 8.0,
         max_frames: int | None = None) -> Path:
    """Write the HTML viewer for `files` (pdt outputs, see `pdt.viz.loaders.load_scene`, or a Scene)
    to `out`; returns `out`.

    layout: "side" (meshes of different files beside each other) or "overlay" (the page's
    "side by side" toggle switches between both). siblings: also load OUT.keypoints.ply beside a
    remeshed OUT, the mesh beside a RigNet .txt, the input mesh a sample's structure.json names.
    title: the page title (default: the file names). hide: layer names that start hidden;
    only: the layer names to include (default all). up: "y" or "z", the data's up axis.
    fps: playback speed of the trajectory. max_frames: keep at most this many records of the
    trajectory (evenly spaced, always the first and last) to bound the file size.
    """
    out = Path(out)
    if out.suffix.lower() not in (".html", ".htm"):
        raise PdtError(f"-o {out}: the viewer is an HTML file; use a name ending in .html")
    if up not in ("y", "z"):
        raise PdtError(f"up {up!r}: use 'y' or 'z'")
    if fps <= 0:
        raise PdtError(f"fps {fps}: must be positive")
    if isinstance(files, Scene):
        scene = files
    else:
        scene = to_scene(files if isinstance(files, (list, tuple)) else [files], layout=layout, siblings=siblings,
                         title=title)
    # a copy: the caller's Scene is not changed
    scene = scene.select(only, hide) if (only is not None or hide) else Scene(list(scene.layers), scene.title, up)
    scene.up = up
    if title is not None:
        scene.title = title
    text = scene_html(scene, side_by_side=(layout == "side"), fps=fps, max_frames=max_frames)
    out.parent.mkdir(parents=True, exist_ok=True)
    from pdt.geometry.io import atomic_write

    return atomic_write(out, lambda tmp: tmp.write_text(text, encoding="utf-8"))


# ---------------------------------------------------------------------------------------------
# the page


def scene_html(scene: Scene, side_by_side: bool = True, fps: float = 8.0, max_frames: int | None = None) -> str:
    """The viewer page for a Scene, as a string."""
    payload = _payload(scene, side_by_side, fps, max_frames)
    data = json.dumps(payload, separators=(",", ":")).replace("</", "<\\/")
    lib = _library()
    title = html.escape(scene.title or "pdt view")
    return _PAGE.format(
        title=title,
        css=_CSS,
        three_version=THREE_VERSION,
        core=lib["core"],
        module=lib["module"],
        orbit=lib["orbit"],
        app=lib["app"],
        data=data,
        boot=_BOOT,
    )


@lru_cache(maxsize=1)
def _library() -> dict[str, str]:
    """The gzipped, base64 scripts: three.js core and module, OrbitControls, the viewer."""
    viz = resources.files("pdt.viz")
    files = {
        "core": viz / "vendor" / "three" / "three.core.js",
        "module": viz / "vendor" / "three" / "three.module.js",
        "orbit": viz / "vendor" / "three" / "OrbitControls.js",
        "app": viz / "assets" / "viewer.js",
    }
    out = {}
    for key, f in files.items():
        try:
            raw = f.read_bytes()
        except OSError as exc:
            raise PdtError(f"pdt's viewer files are missing ({f}: {exc}); reinstall pdt") from None
        out[key] = base64.b64encode(gzip.compress(raw, 6, mtime=0)).decode("ascii")
    return out


def _enc(a, dtype: str) -> dict:
    np_dtype = {"f32": "<f4", "u32": "<u4", "u8": "u1"}[dtype]
    return {"dtype": dtype, "b64": base64.b64encode(np.ascontiguousarray(a, dtype=np_dtype).tobytes()).decode("ascii")}


def _u8(colors) -> dict:
    return _enc(np.round(np.clip(colors, 0, 1) * 255).reshape(-1), "u8")


def _payload(scene: Scene, side_by_side: bool, fps: float, max_frames: int | None) -> dict:
    lo_s, hi_s = scene.bounds(side_by_side=True)
    lo_o, hi_o = scene.bounds(side_by_side=False)
    diag = float(np.linalg.norm(hi_o - lo_o))
    diag = diag if diag > 1e-9 else 1.0  # a single point
    layers = []
    for layer in scene.layers:
        d = {"name": layer.name, "kind": layer.kind, "visible": bool(layer.visible),
             "offset": [float(v) for v in layer.offset],
             "color": [float(c) for c in getattr(layer, "color", (0.5,) * 3)]}
        if isinstance(layer, MeshLayer):
            d.update(vertices=_enc(layer.vertices.reshape(-1), "f32"), faces=_enc(layer.faces.reshape(-1), "u32"),
                     shaded=bool(layer.shaded), wireframe=bool(layer.wireframe),
                     count=f"{len(layer.vertices)} v, {len(layer.faces)} f")
        elif isinstance(layer, PointLayer):
            d.update(points=_enc(layer.points.reshape(-1), "f32"),
                     colors=_u8(layer.colors) if layer.colors is not None else None,
                     sizes=_enc(layer.sizes, "f32") if layer.sizes is not None else None,
                     size=float(layer.size), style=layer.style, xray=bool(layer.xray), count=str(len(layer.points)))
        elif isinstance(layer, SegmentLayer):
            d.update(points=_enc(layer.points.reshape(-1), "f32"), segments=_enc(layer.segments.reshape(-1), "u32"),
                     colors=_u8(layer.colors) if layer.colors is not None else None, xray=bool(layer.xray),
                     count=str(len(layer.segments)))
        elif isinstance(layer, TrajectoryLayer):
            keep = _frames(layer.num_frames, max_frames)
            x = layer.x[keep]
            x0 = layer.x0[keep] if layer.x0 is not None else None
            d.update(n=int(x.shape[1]), frames=len(keep), t=[_num(v) for v in layer.t[keep]],
                     x=_enc(x.reshape(-1), "f32"), x0=_enc(x0.reshape(-1), "f32") if x0 is not None else None,
                     colors=_u8(layer.colors) if layer.colors is not None else None, size=float(layer.size),
                     count=f"{x.shape[1]} x {len(keep)}")
        else:
            raise PdtError(f"layer {layer.name!r}: the viewer cannot show a {type(layer).__name__}")
        d["swatch"] = _swatch(layer)
        layers.append(d)
    return {
        "title": scene.title or "pdt view",
        "up": scene.up,
        "sideBySide": bool(side_by_side and scene.has_offsets),
        "hasOffsets": bool(scene.has_offsets),
        "bounds": {"side": [lo_s.tolist(), hi_s.tolist()], "overlay": [lo_o.tolist(), hi_o.tolist()]},
        "diag": diag,
        "fps": float(fps),
        "layers": layers,
    }


def _swatch(layer) -> list[list[float]]:
    """Up to four colours for the layer's legend swatch (several: coloured per point/segment)."""
    colors = getattr(layer, "colors", None)
    if colors is None or not len(colors):
        return [[float(c) for c in layer.color]]
    uniq = np.unique(np.round(np.asarray(colors), 3), axis=0)
    pick = uniq[np.linspace(0, len(uniq) - 1, min(4, len(uniq))).astype(int)]
    return pick.tolist()


def _frames(n: int, max_frames: int | None) -> np.ndarray:
    if max_frames is None or n <= max_frames:
        return np.arange(n)
    if max_frames < 2:
        raise PdtError(f"max_frames {max_frames}: keep at least 2 records")
    return np.unique(np.round(np.linspace(0, n - 1, max_frames)).astype(int))


def _num(v):
    v = v.item() if hasattr(v, "item") else v
    return int(v) if float(v).is_integer() else float(v)


_CSS = """
html, body { margin: 0; height: 100%; overflow: hidden; font: 13px/1.35 system-ui, sans-serif; color: #222; }
#pdt-canvas { position: absolute; inset: 0; }
#pdt-canvas canvas { display: block; }
#pdt-panel { position: absolute; top: 8px; left: 8px; background: rgba(255,255,255,0.88); border: 1px solid #ccd;
  border-radius: 6px; padding: 8px 10px; max-height: calc(100% - 90px); overflow: auto; min-width: 180px; }
#pdt-title { font-weight: 600; margin-bottom: 6px; max-width: 320px; word-break: break-all; }
.row { display: flex; align-items: center; gap: 4px; white-space: nowrap; cursor: pointer; }
.row.sub { padding-left: 22px; color: #555; }
.swatch { display: inline-block; width: 10px; height: 10px; border-radius: 2px; border: 1px solid #0003; }
.count { color: #889; margin-left: auto; padding-left: 8px; font-size: 11px; }
#pdt-options { margin-top: 6px; border-top: 1px solid #dde; padding-top: 6px; }
#pdt-timebar { position: absolute; left: 8px; right: 8px; bottom: 8px; background: rgba(255,255,255,0.88);
  border: 1px solid #ccd; border-radius: 6px; padding: 6px 10px; display: flex; align-items: center; gap: 10px; }
#pdt-slider { flex: 1; }
#pdt-time { font-variant-numeric: tabular-nums; min-width: 250px; }
#pdt-help { position: absolute; right: 8px; top: 8px; color: #778; font-size: 11px; text-align: right; }
#pdt-status { position: absolute; top: 45%; width: 100%; text-align: center; color: #a33; }
button { font: inherit; }
"""

# the classic bootstrap: inflate the scripts, link them through blob: URLs, start the viewer
_BOOT = r"""
(async () => {
  const status = document.getElementById('pdt-status');
  try {
    if (typeof DecompressionStream === 'undefined') throw new Error('this browser lacks DecompressionStream');
    const unpack = async (id) => {
      const bin = atob(document.getElementById(id).textContent.trim());
      const b = new Uint8Array(bin.length);
      for (let i = 0; i < bin.length; i++) b[i] = bin.charCodeAt(i);
      const stream = new Blob([b]).stream().pipeThrough(new DecompressionStream('gzip'));
      return await new Response(stream).text();
    };
    const url = (src) => URL.createObjectURL(new Blob([src], { type: 'text/javascript' }));
    const link = (src, from, to) => src.split(from).join(JSON.stringify(to));
    const core = url(await unpack('pdt-three-core'));
    const three = url(link(await unpack('pdt-three'), "'./three.core.js'", core));
    const orbit = url(link(await unpack('pdt-orbit'), "'three'", three));
    let app = await unpack('pdt-app');
    app = link(link(app, "'three/addons/controls/OrbitControls.js'", orbit), "'three'", three);
    const viewer = await import(url(app));
    await viewer.start(JSON.parse(document.getElementById('pdt-data').textContent));
    status.textContent = '';
  } catch (e) {
    console.error('pdt viewer: ' + (e && e.stack ? e.stack : e));
    status.textContent = 'The viewer failed: ' + e + ' (WebGL and a recent browser are needed).';
    window.pdtViewer = { ready: false, error: String(e) };
  }
})();
"""

_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="pdt view (three.js {three_version}, MIT licence: three.js authors)">
<title>{title}</title>
<style>{css}</style>
</head>
<body>
<div id="pdt-canvas"></div>
<div id="pdt-panel"><div id="pdt-title"></div><div id="pdt-layers"></div><div id="pdt-options"></div>
<div style="margin-top:6px"><button id="pdt-reset" type="button">reset view</button></div></div>
<div id="pdt-help">drag: orbit &middot; right drag / shift: pan &middot; wheel: zoom</div>
<div id="pdt-timebar" style="display:none"><button id="pdt-play" type="button">&#9654; play</button>
<input id="pdt-slider" type="range" min="0" max="0" value="0" aria-label="trajectory record">
<span id="pdt-time"></span></div>
<div id="pdt-status">loading&hellip;</div>
<!-- three.js {three_version} (MIT, (c) three.js authors; licence in pdt/viz/vendor/three/LICENSE), gzip + base64 -->
<script id="pdt-three-core" type="application/octet-stream">{core}</script>
<script id="pdt-three" type="application/octet-stream">{module}</script>
<script id="pdt-orbit" type="application/octet-stream">{orbit}</script>
<!-- the pdt viewer (pdt/viz/assets/viewer.js), gzip + base64 -->
<script id="pdt-app" type="application/octet-stream">{app}</script>
<script id="pdt-data" type="application/json">{data}</script>
<script>{boot}</script>
</body>
</html>
"""
