"""Annotation throughput and where the time goes; map quality against part ground truth.

Runs the pipeline with the offline `parts` provider on part-split objects at several backbone input
sizes (--feature-sides; the default 448 is the baseline every ratio refers to), and prints per setting:
objects per hour, seconds per object by stage (render, backbone, fusion, clustering, VLM, ...), and
the ROC AUC of each instruction's map as a classifier of its target part's pixels (foreground only).

    python bench/annotate.py --bundle /tmp/bundle_rand --objects 8 --jobs 2
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from uad_lite.annotate.cli import source_assets
from uad_lite.annotate.dataset import AnnotationDataset
from uad_lite.annotate.pipeline import STAGES, AnnotateConfig, run
from uad_lite.annotate.scene import load_scene
from uad_lite.plugins.parts import PartsProvider

SOURCES = ["object_sim", "metaworld", "kitchen", "libero"]


def pick_assets(n: int, sources: list[str], options: list[str]):
    """`n` objects with templated parts, taken round-robin from the sources (a varied sample)."""
    assets, _ = source_assets(["offline"], options)
    provider, by_source = PartsProvider(), {s: [] for s in sources}
    for a in assets:
        if a.source in by_source and provider.skip_reason(a, load_scene(a).named_parts) is None:
            by_source[a.source].append(a)
    picked = []
    while len(picked) < n and any(by_source.values()):
        for s in sources:
            if by_source[s] and len(picked) < n:
                picked.append(by_source[s].pop(0))
    return picked


def map_auc(root: Path) -> float:
    from sklearn.metrics import roc_auc_score

    scores = []
    for item in AnnotationDataset(root):
        target = item.target_mask()
        fg = item.mask()
        if target is None or not target[fg].any() or target[fg].all():
            continue
        scores.append(roc_auc_score(target[fg], item.affordance()[fg]))
    return float(np.mean(scores)) if scores else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", help="bundle folder (default: the default bundle)")
    ap.add_argument("--objects", type=int, default=8)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--feature-sides", type=int, nargs="+", default=[448, 224, 672])
    ap.add_argument("--source-option", action="append", default=[], metavar="SOURCE.KEY=VALUE")
    ap.add_argument("--keep", type=Path, help="keep the datasets under this folder")
    args = ap.parse_args()

    assets = pick_assets(args.objects, SOURCES, args.source_option)
    print(f"machine: {platform.processor() or platform.machine()}, {len(os.sched_getaffinity(0))} CPUs; "
          f"python {platform.python_version()}; {len(assets)} objects: {', '.join(a.id for a in assets)}")
    rows = []
    work = Path(tempfile.mkdtemp(prefix="uad-bench-"))
    try:
        for side in args.feature_sides:
            out = (args.keep or work) / f"side{side}"
            shutil.rmtree(out, ignore_errors=True)
            config = AnnotateConfig(feature_side=side, bundle=args.bundle)
            start = time.perf_counter()
            summary = run(assets, config, out, jobs=args.jobs, progress=False)
            wall = time.perf_counter() - start
            n = summary.done + summary.failed
            per = {k: v / max(n, 1) for k, v in summary.timings.items()}
            rows.append((side, summary, wall, per, map_auc(out)))
    finally:
        shutil.rmtree(work, ignore_errors=True)

    base = next(r for r in rows if r[0] == 448) if any(r[0] == 448 for r in rows) else rows[0]
    head = ["feature side", "grid", "obj/h", "x base", "s/obj"] + [f"{s} s" for s in STAGES] + ["map AUC"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for side, summary, wall, per, auc in rows:
        rate = 3600 * (summary.done + summary.failed) / wall
        base_rate = 3600 * (base[1].done + base[1].failed) / base[2]
        grid = side // 14
        cells = [str(side), f"{grid}x{grid}", f"{rate:.0f}", f"{rate / base_rate:.2f}", f"{sum(per.values()):.1f}"]
        cells += [f"{per[s]:.2f}" for s in STAGES] + [f"{auc:.3f}"]
        print("| " + " | ".join(cells) + " |")
    print(f"(stage seconds are per object inside a worker, summed over {args.jobs} workers; obj/h is wall-clock; "
          f"failed objects: {[r[1].failed for r in rows]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
