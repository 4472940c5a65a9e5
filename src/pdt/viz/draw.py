"""The drawing behind `pdt.viz.render`: a matplotlib Agg figure of exactly the requested pixels,
3D axes that frame what is drawn inside their whole rectangle, shaded meshes, points, segments and
trajectory frames, and the PNG / GIF files written from the pixels (see `pdt.viz.render` for the
framing and the views).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pdt.errors import PdtError
from pdt.viz.scene import MeshLayer, PointLayer, Scene, SegmentLayer, TrajectoryLayer

__all__ = ["new_figure", "grab_pixels", "plot_points", "new_axes", "draw_scene", "frame_indices", "save_png",
           "save_gif"]

_BACKGROUND = (1.0, 1.0, 1.0)


def new_figure(w: int, h: int, dpi: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # +0.25 px: Agg truncates the figure size to whole pixels; grab_pixels crops to exactly (h, w)
    fig = Figure(figsize=((w + 0.25) / dpi, (h + 0.25) / dpi), dpi=dpi, facecolor=_BACKGROUND)
    return fig, FigureCanvasAgg(fig)


def grab_pixels(canvas, w: int, h: int) -> np.ndarray:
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


def plot_points(scenes: list[Scene], side: bool, fit: str, shown=None) -> np.ndarray:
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


def new_axes(fig, rect, elev, azim, pts):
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


def draw_scene(ax, scene: Scene, frame: int, x0: bool, w: int, h: int, dpi: int, style: dict):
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


def frame_indices(n: int, max_frames: int | None) -> np.ndarray:
    if max_frames is None or n <= max_frames:
        return np.arange(n)
    if max_frames < 2:
        raise PdtError(f"max_frames {max_frames}: keep at least 2 records")
    return np.unique(np.round(np.linspace(0, n - 1, max_frames)).astype(int))


# =============================================================================================
# files


def save_png(out: Path, img: np.ndarray) -> Path:
    from PIL import Image

    from pdt.geometry.io import atomic_write

    im = Image.fromarray(img, "RGB")
    return atomic_write(out, lambda tmp: im.save(tmp, format="PNG", optimize=True))


def save_gif(out: Path, images: list[np.ndarray], fps: float) -> Path:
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
