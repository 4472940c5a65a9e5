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
or lines are drawn with them, so that what lies behind a surface still shows. The drawing itself
(figure, axes, layers, PNG and GIF files) is in `pdt.viz.draw`.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

from pdt.geometry.io import make_folder
from pdt.errors import PdtError
from pdt.viz.draw import (
    draw_scene, frame_indices, grab_pixels, new_axes, new_figure, plot_points, save_gif, save_png,
)
from pdt.viz.loaders import to_scene
from pdt.viz.scene import Scene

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

    fig, canvas = new_figure(w, h, dpi)
    # a PNG frames the trajectory record it shows as well (a GIF frames the final one, see `fit`)
    pts = plot_points([scene], layout == "side", fit, None if kind == ".gif" else (frame, x0))
    ax = new_axes(fig, [0.0, 0.0, 1.0, 1.0 if title is None else 0.93], elev, azim, pts)
    update = draw_scene(ax, scene, frame, x0, w, h, dpi, style)
    if title is not None:
        fig.text(0.5, 0.985, title, ha="center", va="top", fontsize=max(8, min(16, h / 40)))
    out.parent.mkdir(parents=True, exist_ok=True)
    if kind == ".png":
        return save_png(out, grab_pixels(canvas, w, h))
    records = frame_indices(traj.num_frames, max_frames)
    images = []
    for i in records:
        update(i)
        images.append(grab_pixels(canvas, w, h))
    return save_gif(out, images, fps)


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
    fig, canvas = new_figure(w, h, dpi)
    top = 1.0 if title is None else 0.94
    if title is not None:
        fig.text(0.5, 0.99, title, ha="center", va="top", fontsize=max(8, min(16, h / 35)))
    # every panel frames all panels' points the same way: the same view, centre and scale
    pts = plot_points(scenes, layout == "side", "final", (frame, x0))
    cell_w, cell_h = 1.0 / ncols, top / nrows
    label_h = min(0.12, 22.0 / (h * cell_h) * cell_h) if h else 0.08
    style = dict(point_scale=point_scale, mesh_alpha=mesh_alpha, wireframe=wireframe, side=layout == "side")
    axes = []
    for k, (sc, label) in enumerate(zip(scenes, titles)):
        r, c = divmod(k, ncols)
        x0_, y0_ = c * cell_w, top - (r + 1) * cell_h
        ax = new_axes(fig, [x0_, y0_, cell_w, cell_h - label_h], elev, azim, pts)
        draw_scene(ax, sc, frame, x0, int(w * cell_w), int(h * cell_h), dpi, style)
        axes.append(ax)
        fig.text(x0_ + cell_w / 2, y0_ + cell_h - label_h / 2, label, ha="center", va="center",
                 fontsize=max(7, min(13, h * cell_h / 22)))
    pad = max(ax.pad_px for ax in axes)  # the widest dots of any panel: one scale for all
    for ax in axes:
        ax.pad_px = pad
    out.parent.mkdir(parents=True, exist_ok=True)
    return save_png(out, grab_pixels(canvas, w, h))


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
# the scene to draw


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
