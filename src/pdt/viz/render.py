"""Static pictures of pdt's outputs, drawn off-screen with matplotlib's Agg canvas (no display, no GPU).

- `render(files, "out.png")`: the scene from a chosen view; `render(files, "out.gif")`: the
  denoising trajectory as an animated GIF, one frame per record (x_t, or the x0 estimates);
- `compare([(title, files), ...], "out.png")`: methods side by side on the same shape, one panel
  each, with the same view and scale;
- `report_figure(report, name, ...)` / `embed_png_markdown(png, report)`: a PNG beside a Markdown
  report and the image line to put in it.

Images have exactly the requested size in pixels, and the whole scene lies inside them (each
panel of a comparison inside its own panel) whatever the view and the proportions of the shape
and of the image: the 2D framing is fitted to the projection of what is drawn (in a GIF, of the
records that `fit` names). Views are named ("iso", "front", "back", "left", "right", "top",
"bottom") or given as (elevation, azimuth) in degrees, or "ELEV,AZIM"; they are meant in the
data's frame with `up` ("y", pdt's default, or "z") pointing up, and "front" looking at the
shape from +z (y-up) / -y (z-up), like the viewer's home view.
matplotlib draws painter-style, not with a depth buffer: meshes are made translucent when points
or lines are drawn with them, so that what lies behind a surface still shows.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from pdt.geometry.io import make_folder
from pdt.errors import PdtError
from pdt.viz.loaders import to_scene
from pdt.viz.scene import MeshLayer, PointLayer, Scene, SegmentLayer, TrajectoryLayer

__all__ = ["render", "compare", "report_figure", "embed_png_markdown", "VIEWS", "parse_view"]

# (elevation, azimuth) of matplotlib's camera, in the plotting frame (z up) that a y-up scene is
# mapped to by (x, y, z) -> (x, -z, y); "iso" matches the viewer's home direction
VIEWS = {
    "iso": (22.0, -61.0),
    "front": (0.0, -90.0),
    "back": (0.0, 90.0),
    "right": (0.0, 0.0),
    "left": (0.0, 180.0),
    "top": (89.9, -90.0),
    "bottom": (-89.9, -90.0),
}

_BACKGROUND = (1.0, 1.0, 1.0)


def parse_view(view) -> tuple[float, float]:
    """(elevation, azimuth) in degrees from a name in VIEWS, a pair, or a string "ELEV,AZIM"."""
    if isinstance(view, str):
        if view.lower() in VIEWS:
            return VIEWS[view.lower()]
        parts = view.replace(" ", "").split(",")
        try:
            if len(parts) == 2:
                return float(parts[0]), float(parts[1])
        except ValueError:
            pass
        raise PdtError(f"view {view!r}: use one of {', '.join(VIEWS)} or 'ELEVATION,AZIMUTH' in degrees")
    try:
        elev, azim = (float(v) for v in view)
    except (TypeError, ValueError):
        raise PdtError(f"view {view!r}: expected (elevation, azimuth) in degrees") from None
    if not (math.isfinite(elev) and math.isfinite(azim)):
        raise PdtError(f"view {view!r}: not finite")
    return elev, azim


def _parse_size(size) -> tuple[int, int]:
    if isinstance(size, str):
        m = re.fullmatch(r"\s*(\d+)\s*[xX,]\s*(\d+)\s*", size)
        if not m:
            raise PdtError(f"size {size!r}: use WIDTHxHEIGHT in pixels, e.g. 800x600")
        size = (int(m.group(1)), int(m.group(2)))
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise PdtError(f"size {size!r}: expected (width, height) in pixels") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise PdtError(f"size {w}x{h}: width and height must be within 16..8192 pixels")
    return w, h


# =============================================================================================
# public functions


def render(files, out, *, view="iso", size=(800, 600), layout: str = "side", only: list[str] | None = None,
           hide: list[str] | None = None, frame: int = -1, x0: bool = False, up: str = "y", title: str | None = None,
           fps: float = 8.0, max_frames: int | None = None, fit: str = "final", point_scale: float = 1.0,
           mesh_alpha: float | None = None, wireframe: bool = False, siblings: bool = True, dpi: int = 100) -> Path:
    """Draw `files` (pdt outputs, a Scene or a Mesh) to `out`: a PNG, or for .gif the trajectory.

    view: a name in VIEWS, (elevation, azimuth) or "ELEV,AZIM". size: (width, height) or "WxH",
    in pixels, exactly. layout: "side" (meshes of different files beside each other) or
    "overlay". only / hide: layer names to draw alone / to leave out. frame: the trajectory record
    a PNG shows (default the last). x0: show the x0 estimates instead of x_t. up: "y" or "z".
    title: drawn at the top (None: none). fps, max_frames: GIF speed and the most records it
    keeps (evenly spaced). fit: "final" frames the scene without the trajectory's early (noisy)
    records, "all" includes every record. point_scale: multiplies dot sizes. mesh_alpha: mesh
    opacity (default 1 alone, 0.4 under points/lines). wireframe: draw mesh edges.
    Returns `out`. Raises PdtError for a bad option, or a GIF without a trajectory.
    """
    out = Path(out)
    kind = out.suffix.lower()
    if kind not in (".png", ".gif"):
        raise PdtError(f"-o {out}: render writes .png or .gif")
    w, h = _parse_size(size)
    elev, azim = parse_view(view)
    scene = _prepare(files, layout, siblings, only, hide, up)
    if fit not in ("final", "all"):
        raise PdtError(f"fit {fit!r}: use 'final' or 'all'")
    traj = scene.trajectory if (scene.trajectory is not None and scene.trajectory.visible) else None
    if kind == ".gif":
        if traj is None:
            raise PdtError(f"-o {out}: a GIF shows the denoising trajectory, and these inputs have none "
                           "(sample with a trajectory, e.g. `pdt sample --trajectory-every N`), or write a .png")
        if fps <= 0:
            raise PdtError(f"fps {fps}: must be positive")
    if x0 and traj is not None and traj.x0 is None:
        raise PdtError("x0: the trajectory has no x0 estimates")
    style = dict(point_scale=point_scale, mesh_alpha=mesh_alpha, wireframe=wireframe, side=layout == "side")

    fig, canvas = _figure(w, h, dpi)
    # a PNG frames the trajectory record it shows as well (a GIF frames the final one, see `fit`)
    pts = _plot_points([scene], layout == "side", fit, None if kind == ".gif" else (frame, x0))
    ax = _axes(fig, [0.0, 0.0, 1.0, 1.0 if title is None else 0.93], elev, azim, pts)
    update = _draw(ax, scene, frame, x0, w, h, dpi, style)
    if title is not None:
        fig.text(0.5, 0.985, title, ha="center", va="top", fontsize=max(8, min(16, h / 40)))
    out.parent.mkdir(parents=True, exist_ok=True)
    if kind == ".png":
        return _save_png(out, _grab(canvas, w, h))
    records = _frame_indices(traj.num_frames, max_frames)
    images = []
    for i in records:
        update(i)
        images.append(_grab(canvas, w, h))
    return _save_gif(out, images, fps)


def compare(figures, out, *, view="iso", size=(1200, 420), ncols: int | None = None, layout: str = "side",
            only: list[str] | None = None, hide: list[str] | None = None, up: str = "y", title: str | None = None,
            frame: int = -1, x0: bool = False, point_scale: float = 1.0, mesh_alpha: float | None = None,
            wireframe: bool = True, siblings: bool = True, dpi: int = 100) -> Path:
    """A PNG of methods side by side: `figures` is a list of (title, files) where files is what
    `render` takes (paths, a Scene or a Mesh). All panels share the view and the scale.

    size: the whole image, exactly. ncols: panels per row (default: all in one row up to 4,
    else a square-ish grid). wireframe: draw mesh edges (default True: remeshing is judged by
    its edges). only / hide: layer names, applied to panels that have them. Other options as in
    `render`.
    """
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise PdtError(f"-o {out}: compare writes a .png")
    figures = list(figures)
    if not figures:
        raise PdtError("compare: no figures")
    w, h = _parse_size(size)
    elev, azim = parse_view(view)
    scenes, titles = [], []
    for item in figures:
        try:
            label, files = item
        except (TypeError, ValueError):
            raise PdtError("compare: each figure must be a (title, files) pair") from None
        sc = _prepare(files, layout, siblings, None, None, up)
        keep = [n for n in sc.names() if only is None or n in only]
        sc = sc.select(keep or None, [n for n in (hide or []) if n in sc])
        scenes.append(sc)
        titles.append(str(label))
    n = len(scenes)
    ncols = ncols or (n if n <= 4 else math.ceil(math.sqrt(n)))
    if ncols < 1:
        raise PdtError(f"ncols {ncols}: must be at least 1")
    nrows = math.ceil(n / ncols)
    fig, canvas = _figure(w, h, dpi)
    top = 1.0 if title is None else 0.94
    if title is not None:
        fig.text(0.5, 0.99, title, ha="center", va="top", fontsize=max(8, min(16, h / 35)))
    # every panel frames all panels' points the same way: the same view, centre and scale
    pts = _plot_points(scenes, layout == "side", "final", (frame, x0))
    cell_w, cell_h = 1.0 / ncols, top / nrows
    label_h = min(0.12, 22.0 / (h * cell_h) * cell_h) if h else 0.08
    style = dict(point_scale=point_scale, mesh_alpha=mesh_alpha, wireframe=wireframe, side=layout == "side")
    axes = []
    for k, (sc, label) in enumerate(zip(scenes, titles)):
        r, c = divmod(k, ncols)
        x0_, y0_ = c * cell_w, top - (r + 1) * cell_h
        ax = _axes(fig, [x0_, y0_, cell_w, cell_h - label_h], elev, azim, pts)
        _draw(ax, sc, frame, x0, int(w * cell_w), int(h * cell_h), dpi, style)
        axes.append(ax)
        fig.text(x0_ + cell_w / 2, y0_ + cell_h - label_h / 2, label, ha="center", va="center",
                 fontsize=max(7, min(13, h * cell_h / 22)))
    pad = max(ax.pad_px for ax in axes)  # the widest dots of any panel: one scale for all
    for ax in axes:
        ax.pad_px = pad
    out.parent.mkdir(parents=True, exist_ok=True)
    return _save_png(out, _grab(canvas, w, h))


def embed_png_markdown(png, report, alt: str = "figure") -> str:
    """The Markdown image line for `png`, relative to the directory of `report`."""
    rel = Path(os.path.relpath(Path(png).resolve(), Path(report).resolve().parent)).as_posix()
    alt = str(alt).replace("[", "(").replace("]", ")").replace("\n", " ")
    target = f"<{rel}>" if any(ch in rel for ch in " ()") else rel
    return f"![{alt}]({target})"


def report_figure(report, name: str, files=None, *, figures=None, alt: str | None = None, **opts) -> str:
    """Write a PNG beside a Markdown report and return its image line.

    The PNG goes to REPORT_DIR/<report stem>_figures/<name>.png: `render(files, ...)` when `files`
    is given, `compare(figures, ...)` when `figures` (a list of (title, files)) is; `opts` go to
    that function (view, size, title, ...). alt: the image's alt text (default `name`).
    """
    if (files is None) == (figures is None):
        raise PdtError("report_figure: give either files or figures")
    report = Path(report)
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_") or "figure"
    folder = make_folder(report.parent / f"{report.stem}_figures")  # removed again if the command fails
    png = folder / f"{slug}.png"
    if figures is not None:
        compare(figures, png, **opts)
    else:
        render(files, png, **opts)
    return embed_png_markdown(png, report, alt or name)


# =============================================================================================
# drawing


def _prepare(files, layout, siblings, only, hide, up) -> Scene:
    if layout not in ("side", "overlay"):
        raise PdtError(f"layout {layout!r}: use 'side' or 'overlay'")
    if up not in ("y", "z"):
        raise PdtError(f"up {up!r}: use 'y' or 'z'")
    scene = to_scene(files, layout=layout, siblings=siblings) if not isinstance(files, Scene) else files
    # a copy: the caller's Scene is not changed
    scene = scene.select(only, hide) if (only is not None or hide) else Scene(list(scene.layers), scene.title, up)
    scene.up = up
    if not any(layer.visible for layer in scene.layers):
        raise PdtError("nothing to draw: every layer is hidden")
    return scene


def _figure(w: int, h: int, dpi: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # +0.25 px: Agg truncates the figure size to whole pixels; _grab crops to exactly (h, w)
    fig = Figure(figsize=((w + 0.25) / dpi, (h + 0.25) / dpi), dpi=dpi, facecolor=_BACKGROUND)
    return fig, FigureCanvasAgg(fig)


def _grab(canvas, w: int, h: int) -> np.ndarray:
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[:, :, :3]
    out = np.full((h, w, 3), 255, dtype=np.uint8)
    hh, ww = min(h, img.shape[0]), min(w, img.shape[1])
    out[:hh, :ww] = img[:hh, :ww]
    return out


def _to_plot(p: np.ndarray, up: str) -> np.ndarray:
    """Data coordinates -> matplotlib's z-up plotting frame."""
    p = np.asarray(p, dtype=np.float64).reshape(-1, 3)
    if up == "z":
        return p
    return np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)


def _plot_points(scenes: list[Scene], side: bool, fit: str, shown=None) -> np.ndarray:
    """(K, 3) positions (plot frame) of the visible layers of all scenes, the ones the picture is
    framed on: a trajectory counts with its final record (every record with fit "all"), and with
    `shown` = (frame, x0) also with the record drawn."""
    pts = []
    for sc in scenes:
        for layer in sc.layers:
            if not layer.visible:
                continue
            c = layer.coordinates()
            if isinstance(layer, TrajectoryLayer):
                if fit == "all":
                    c = layer.x.reshape(-1, 3)
                    if layer.x0 is not None:
                        c = np.concatenate([c, layer.x0.reshape(-1, 3)])
                elif shown is not None:
                    frame, x0 = shown
                    n = layer.num_frames
                    if -n <= frame < n and not (x0 and layer.x0 is None):
                        c = np.concatenate([c, layer.frame(frame, x0)])
            if len(c):
                pts.append(_to_plot(c + (layer.offset if side else 0.0), sc.up))
    return np.concatenate(pts) if pts else np.zeros((0, 3))


def _limits(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), half extents (3,)) of a box holding `pts` (plot frame); no extent is below a
    tenth of the largest, so flat shapes keep some depth."""
    if not len(pts):
        return np.zeros(3), np.ones(3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    half = np.maximum((hi - lo) / 2, 1e-9)
    return (lo + hi) / 2, np.maximum(half, 0.1 * half.max()) * 1.02


_FRAMED_AXES = None


def _framed_axes_class():
    """An Axes3D that frames its content itself. matplotlib's Axes3D shrinks its rectangle to a
    square and maps a fixed window of the projection onto it, so a shape whose projection is
    wider (or taller) than that window is cut off at the square's sides whatever the figure's
    aspect. This one keeps the whole rectangle and sets the 2D window from the projected
    extents of `fit_points`: they fill the rectangle, `pad_px` pixels in from its nearest sides,
    at equal scale in x and y. It is done at every draw, from the projection being drawn."""
    global _FRAMED_AXES
    if _FRAMED_AXES is None:
        from mpl_toolkits.mplot3d import Axes3D

        class FramedAxes3D(Axes3D):
            fit_points = None  # (K, 3), plot frame
            pad_px = 0.0

            def apply_aspect(self, position=None):
                if position is None:
                    position = self.get_position(original=True)
                self._set_position(position, "active")
                if self.fit_points is not None and len(self.fit_points):
                    self._fit_window(position)

            def _fit_window(self, position):
                p = np.asarray(self.fit_points, dtype=np.float64)
                hom = np.concatenate([p, np.ones((len(p), 1))], axis=1) @ np.asarray(self.get_proj()).T
                xy = hom[:, :2] / hom[:, 3:4]
                lo, hi = xy.min(axis=0), xy.max(axis=0)
                centre, span = (lo + hi) / 2, hi - lo
                span = np.maximum(span, max(1e-6 * span.max(), 1e-12))
                box = position.transformed(self.get_figure(root=True).transFigure)
                size = np.array([max(box.width, 1.0), max(box.height, 1.0)])
                free = np.maximum(size - 2 * self.pad_px, 0.25 * size)
                scale = float(np.min(free / span))  # pixels per projected unit
                half = size / (2 * scale)
                self.viewLim.intervalx = (centre[0] - half[0], centre[0] + half[0])
                self.viewLim.intervaly = (centre[1] - half[1], centre[1] + half[1])

        _FRAMED_AXES = FramedAxes3D
    return _FRAMED_AXES


def _axes(fig, rect, elev, azim, pts):
    ax = fig.add_axes(rect, axes_class=_framed_axes_class(), computed_zorder=False)
    ax.set_axis_off()
    ax.set_facecolor(_BACKGROUND)
    ax.view_init(elev=elev, azim=azim)
    c, r = _limits(pts)
    ax.set_xlim(c[0] - r[0], c[0] + r[0])
    ax.set_ylim(c[1] - r[1], c[1] + r[1])
    ax.set_zlim(c[2] - r[2], c[2] + r[2])
    ax.set_box_aspect(tuple(r / r.max()), zoom=1.05)  # equal scale on all axes
    ax.set_proj_type("persp", focal_length=0.6)
    ax.fit_points = pts
    box = ax.get_position(original=True).transformed(fig.transFigure)
    ax.pad_px = max(3.0, 0.04 * min(box.width, box.height))
    return ax


def _camera_dir(elev: float, azim: float) -> np.ndarray:
    e, a = math.radians(elev), math.radians(azim)
    return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])


def _shade(tris: np.ndarray, base, elev: float, azim: float) -> np.ndarray:
    """Two-sided Lambert colours (F, 3) for triangles (F, 3, 3) lit from near the camera."""
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)
    cam = _camera_dir(elev, azim)
    light = cam + np.array([0.0, 0.0, 0.6]) + 0.3 * np.cross(cam, [0.0, 0.0, 1.0])
    light /= np.linalg.norm(light)
    k = 0.38 + 0.62 * np.abs(n @ light)
    return np.clip(np.asarray(base, dtype=np.float64)[None] * k[:, None], 0, 1)


def _marker_area(diameter_px: np.ndarray | float, dpi: int):
    return (np.asarray(diameter_px) * 72.0 / dpi) ** 2


def _draw(ax, scene: Scene, frame: int, x0: bool, w: int, h: int, dpi: int, style: dict):
    """Draw the visible layers of `scene` on `ax`; returns update(i): show trajectory record i."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    up, side = scene.up, style["side"]
    visible = [layer for layer in scene.layers if layer.visible]
    overlays = any(not isinstance(layer, MeshLayer) for layer in visible)
    alpha = style["mesh_alpha"] if style["mesh_alpha"] is not None else (0.4 if overlays else 1.0)
    dot = max(2.0, 0.007 * min(w, h)) * style["point_scale"]
    elev, azim = ax.elev, ax.azim
    traj_state = {}
    reach = 1.0  # pixels that dots and lines reach beyond their positions: added to the axes' margin
    for z, layer in enumerate(visible):
        off = layer.offset if side else 0.0
        if isinstance(layer, MeshLayer):
            if not len(layer.faces):
                continue
            tris = _to_plot(layer.vertices + off, up)[layer.faces]
            fc = _shade(tris, layer.color, elev, azim)
            rgba = np.concatenate([fc, np.full((len(fc), 1), alpha)], axis=1)
            edge = (0.15, 0.17, 0.22, min(1.0, 0.35 + alpha)) if style["wireframe"] else rgba
            ax.add_collection3d(Poly3DCollection(tris, facecolors=rgba, edgecolors=edge,
                                                 linewidths=0.35 if style["wireframe"] else 0.2, zorder=z))
        elif isinstance(layer, PointLayer):
            if not len(layer.points):
                continue
            p = _to_plot(layer.points + off, up)
            col = layer.colors if layer.colors is not None else np.repeat(np.asarray(layer.color)[None], len(p), axis=0)
            d = dot * layer.size * (1.6 if layer.style == "spheres" else 1.0)
            d = d * (layer.sizes if layer.sizes is not None else 1.0)
            spheres = layer.style == "spheres"
            reach = max(reach, float(np.max(d)) / 2 + 1.0)
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=col, s=_marker_area(d, dpi), depthshade=False,
                       edgecolors=(0.1, 0.1, 0.1, 0.8) if spheres else "none", linewidths=0.4 if spheres else 0,
                       zorder=z + (100 if layer.xray else 0))
        elif isinstance(layer, SegmentLayer):
            if not len(layer.segments):
                continue
            p = _to_plot(layer.points + off, up)
            col = layer.colors if layer.colors is not None else [layer.color]
            lw = max(1.0, min(w, h) / 300)
            reach = max(reach, lw * dpi / 72.0 / 2 + 1.0)
            ax.add_collection3d(Line3DCollection(p[layer.segments], colors=col, linewidths=lw,
                                                 zorder=z + (100 if layer.xray else 0)))
        elif isinstance(layer, TrajectoryLayer):
            col = layer.colors
            if col is None:
                col = np.repeat(np.asarray(layer.color)[None], layer.x.shape[1], axis=0)
            traj_state.update(layer=layer, off=off, col=col, z=z, d=dot * layer.size, artist=None)
            reach = max(reach, dot * layer.size / 2 + 1.0)
    ax.pad_px += reach

    def update(i: int) -> None:
        if not traj_state:
            return
        layer = traj_state["layer"]
        if traj_state["artist"] is not None:
            traj_state["artist"].remove()
        p = _to_plot(layer.frame(i, x0) + traj_state["off"], up)
        traj_state["artist"] = ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=traj_state["col"], depthshade=False,
                                          s=_marker_area(traj_state["d"], dpi), edgecolors="none", zorder=traj_state["z"])

    if traj_state:
        n = traj_state["layer"].num_frames
        if not -n <= frame < n:
            raise PdtError(f"frame {frame}: the trajectory has {n} records (0..{n - 1}, or negative from the end)")
        update(frame)
    return update


def _frame_indices(n: int, max_frames: int | None) -> np.ndarray:
    if max_frames is None or n <= max_frames:
        return np.arange(n)
    if max_frames < 2:
        raise PdtError(f"max_frames {max_frames}: keep at least 2 records")
    return np.unique(np.round(np.linspace(0, n - 1, max_frames)).astype(int))


# =============================================================================================
# files


def _save_png(out: Path, img: np.ndarray) -> Path:
    from PIL import Image

    from pdt.geometry.io import atomic_write

    im = Image.fromarray(img, "RGB")
    return atomic_write(out, lambda tmp: im.save(tmp, format="PNG", optimize=True))


def _save_gif(out: Path, images: list[np.ndarray], fps: float) -> Path:
    from PIL import Image

    from pdt.geometry.io import atomic_write

    # one palette for all frames (from a mosaic of a few), so colours do not flicker; pixels go to
    # their nearest palette entry (exact colours, such as the white background, stay exact)
    from scipy.spatial import cKDTree

    sample = np.concatenate([images[i] for i in np.unique(np.linspace(0, len(images) - 1, 4).astype(int))], axis=0)
    quant = Image.fromarray(sample, "RGB").quantize(colors=255, method=Image.Quantize.MEDIANCUT)
    entries = np.asarray(quant.getpalette()[: 3 * 255], dtype=np.int64).reshape(-1, 3)
    entries = np.vstack([[255, 255, 255], entries])  # the background
    tree = cKDTree(entries)
    flat = [int(c) for c in entries.reshape(-1)] + [0] * (3 * (256 - len(entries)))
    frames = []
    for im in images:
        codes = (im[..., 0].astype(np.int64) << 16) | (im[..., 1].astype(np.int64) << 8) | im[..., 2]
        uniq, inverse = np.unique(codes.reshape(-1), return_inverse=True)
        rgb = np.stack([(uniq >> 16) & 255, (uniq >> 8) & 255, uniq & 255], axis=1)
        index = tree.query(rgb)[1].astype(np.uint8)[inverse].reshape(im.shape[:2])
        frame = Image.fromarray(index, "P")
        frame.putpalette(flat)
        frames.append(frame)
    step = max(20, int(round(1000.0 / fps)))
    durations = [step] * len(frames)
    durations[-1] = step * 4  # linger on the result

    def write(tmp: Path) -> None:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=durations, loop=0,
                       optimize=False, disposal=1)

    return atomic_write(out, write)
