"""`pdt render`: Draw pdt outputs as static pictures; a thin main over `api.render`."""
from __future__ import annotations

import argparse

from pdt.cli.checks import check_paths


def main(a: argparse.Namespace) -> int:
    from pdt import api

    check_paths(inputs=a.files, files=[a.out])
    out = api.render(a.files, a.out, view=a.view, size=a.size, layout=a.layout, x0=a.x0, fit=a.fit,
                     compare=a.compare)
    print(f"wrote {out}")
    return 0


def add_parser(sub) -> None:
    rd = sub.add_parser("render", help="static pictures (PNG, trajectory GIF, comparisons)", description=(
        "Draw pdt outputs off-screen with matplotlib: a PNG from a chosen view, a GIF of a recorded trajectory "
        "(OUT.gif), or with --compare one panel per file side by side."))
    rd.add_argument("files", nargs="+")
    rd.add_argument("-o", "--out", required=True, help="OUT.png or OUT.gif")
    rd.add_argument("--view", default="iso", help="iso, front, back, left, right, top, bottom or ELEV,AZIM")
    rd.add_argument("--size", default="800x600", help="WxH in pixels")
    rd.add_argument("--layout", default="side", choices=["side", "overlay"])
    rd.add_argument("--x0", action="store_true", help="trajectory: draw the x0 estimate instead of x_t")
    rd.add_argument("--fit", default="final", choices=["final", "all"], help="trajectory framing")
    rd.add_argument("--compare", action="store_true", help="one panel per file, side by side")
    rd.set_defaults(fn=main)
