"""`pdt view`: Write one interactive HTML view of pdt outputs; a thin main over `api.view`."""
from __future__ import annotations

import argparse

from pdt.cli.checks import check_paths


def main(a: argparse.Namespace) -> int:
    from pdt import api

    check_paths(inputs=a.files, files=[a.out])
    out = api.view(a.files, a.out, layout=a.layout, title=a.title)
    print(f"wrote {out} (open it in a browser; it needs no network)")
    return 0


def add_parser(sub) -> None:
    v = sub.add_parser("view", help="one self-contained interactive HTML view of pdt outputs", description=(
        "Write one HTML file (three.js inlined, no network at view time) showing the given outputs with layer "
        "toggles, orbit/pan/zoom and a time slider over a recorded trajectory. Accepts pdt sample output "
        "folders, meshes (with their .keypoints.ply), rigs (.glb, .json, RigNet .txt) and feature lines."))
    v.add_argument("files", nargs="+")
    v.add_argument("-o", "--out", required=True, help="VIEW.html")
    v.add_argument("--layout", default="side", choices=["side", "overlay"], help="several meshes: side by side or overlaid")
    v.add_argument("--title", default=None)
    v.set_defaults(fn=main)
