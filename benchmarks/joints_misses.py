"""Where a joints model's errors lie, on validation (or training) characters; the test split is never read.

Samples each real val character of a fixed split once, clusters with one setting, matches the
joints one to one as `pdt evaluate joints` does (Hungarian, a hit within 0.1), and counts:
- missed true joints, and how many of them lie within 0.1 of some predicted joint (a joint the
  model put in the right place but only once where the rig has several);
- unmatched predicted joints, and how many of them lie within 0.1 of some true joint (duplicates)
  rather than away from every true joint (joints in the wrong place);
- with --oracle, what a perfect network would score: fresh reference points of the model's kind
  (surface or medial) moved exactly by F (to their nearest true joint), clustered the same way.

    python benchmarks/joints_misses.py src/pdt/shipped/joints-w192.safetensors --data ../shared/data/rigs
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_header  # noqa: E402

from pdt import api  # noqa: E402
from pdt.data.rigged import rigged_characters  # noqa: E402
from pdt.evaluation.joint_metrics import joint_metrics  # noqa: E402
from pdt.geometry.clustering import cluster  # noqa: E402
from pdt.geometry.io import Mesh  # noqa: E402
from pdt.rigging.rig import merge_close_joints  # noqa: E402


def exact_f(model, shape, a) -> np.ndarray:
    """The joints a perfect network would give: reference points as the model draws them, moved to
    their nearest true joint, clustered with the same setting."""
    from pdt.geometry.references import place_references
    from pdt.geometry.sampling import sample_surface
    from pdt.matching import match

    ref, normals, _ = sample_surface(shape.vertices, shape.faces, a.points, np.random.default_rng(a.seed))
    ref = place_references(model.config.data.reference, shape.vertices, shape.faces, ref, normals)
    return cluster(match(ref, shape.targets)[0], a.threshold, a.min_cluster).centroids


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint")
    ap.add_argument("--data", required=True)
    ap.add_argument("--split-file", default="rigs-v1")
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--threshold", type=float, default=0.015)
    ap.add_argument("--min-cluster", type=int, default=8, help="at --points (not scaled)")
    ap.add_argument("--tolerance", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--limit", type=int, default=0, help="only the first this many characters (0: all)")
    ap.add_argument("--oracle", action="store_true", help="also score exact F on the same kind of references")
    ap.add_argument("--split", choices=["val", "train"], default="val",
                    help="'train': the characters the model trained on (how well it fits them)")
    a = ap.parse_args()
    print_header(f"joints errors on the {a.split} characters: {a.checkpoint}")
    model = api.load(a.checkpoint)
    tol = a.tolerance
    totals = dict(true=0, missed=0, missed_near=0, pred=0, unmatched=0, unmatched_near=0)
    scores, oracle = [], []
    print("| character | true | predicted | hits | precision | recall | missed near a predicted joint | "
          "unmatched near a true joint |")
    print("|---|---|---|---|---|---|---|---|")
    chars = rigged_characters(a.data, split=a.split, split_file=a.split_file)
    for shape, name in chars[:a.limit or len(chars)]:
        res = api.sample(model, Mesh(shape.vertices, shape.faces), num_points=a.points, steps=a.steps,
                         sga="inward", seed=a.seed)
        c = cluster(res.points, a.threshold, a.min_cluster).centroids
        g = merge_close_joints(shape.targets, 0.0025)[0]
        d = np.linalg.norm(c[:, None] - g[None], axis=-1)
        r, k = linear_sum_assignment(d)
        hit = d[r, k] <= tol
        missed = np.setdiff1d(np.arange(len(g)), k[hit])
        unmatched = np.setdiff1d(np.arange(len(c)), r[hit])
        near_m = int((d.min(axis=0)[missed] <= tol).sum()) if len(c) else 0
        near_u = int((d.min(axis=1)[unmatched] <= tol).sum())
        print(f"| {shape.name} | {len(g)} | {len(c)} | {int(hit.sum())} | {hit.sum() / max(len(c), 1):.2f} | "
              f"{hit.sum() / len(g):.2f} | {near_m} of {len(missed)} | {near_u} of {len(unmatched)} |")
        scores.append(joint_metrics(c, shape.targets, tol))
        if a.oracle:
            oracle.append(joint_metrics(exact_f(model, shape, a), shape.targets, tol))
        for key, v in zip(totals, (len(g), len(missed), near_m, len(c), len(unmatched), near_u)):
            totals[key] += v
    t = totals
    for label, ms in (("model", scores), ("exact F (no network)", oracle)):
        if ms:
            print(f"{label}: IoU {np.mean([m['IoU'] for m in ms]):.3f}, precision "
                  f"{np.mean([m['precision'] for m in ms]):.3f}, recall {np.mean([m['recall'] for m in ms]):.3f}")
    print(f"\nmissed true joints: {t['missed']} of {t['true']}; within {tol} of some predicted joint: {t['missed_near']}")
    print(f"unmatched predicted joints: {t['unmatched']} of {t['pred']}; within {tol} of some true joint: "
          f"{t['unmatched_near']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
