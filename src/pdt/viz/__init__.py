"""Pictures and an interactive viewer for pdt's outputs.

- `pdt.viz.scene`: the layer model (meshes, points, segments, the denoising trajectory) and
  `load_scene(files)`, which reads every pdt output by its content;
- `pdt.viz.viewer.view(files, "out.html")`: one self-contained HTML page (three.js inlined);
- `pdt.viz.render.render(files, "out.png" | "out.gif")`, `compare(...)`, `report_figure(...)`:
  static pictures with matplotlib off-screen.

matplotlib and pillow are imported only when rendering; the viewer needs neither.
"""

from pdt.viz.loaders import load_scene, to_scene
from pdt.viz.scene import Scene

__all__ = ["Scene", "load_scene", "to_scene", "view", "render", "compare", "report_figure", "embed_png_markdown"]


def view(files, out, **opts):
    """See `pdt.viz.viewer.view`."""
    from pdt.viz.viewer import view as _view

    return _view(files, out, **opts)


def render(files, out, **opts):
    """See `pdt.viz.render.render`."""
    from pdt.viz.render import render as _render

    return _render(files, out, **opts)


def compare(figures, out, **opts):
    """See `pdt.viz.render.compare`."""
    from pdt.viz.render import compare as _compare

    return _compare(figures, out, **opts)


def report_figure(report, name, files=None, **opts):
    """See `pdt.viz.render.report_figure`."""
    from pdt.viz.render import report_figure as _report_figure

    return _report_figure(report, name, files, **opts)


def embed_png_markdown(png, report, alt="figure"):
    """See `pdt.viz.render.embed_png_markdown`."""
    from pdt.viz.render import embed_png_markdown as _embed

    return _embed(png, report, alt)
