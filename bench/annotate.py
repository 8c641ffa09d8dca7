"""Annotation: throughput and where the time goes, map quality per similarity, and the geometric part
rules against the parts of assets that their package splits.

Three measurements (each prints a markdown table):

- throughput (default): the pipeline with the offline `parts` provider on part-split objects at
  several backbone input sizes (--feature-sides; 448, the default, is the baseline of the ratios):
  objects per hour, seconds per object by stage, and the map AUC against the target part.
- ``--quality DIR``: the maps of every instruction with a known target part in an annotated folder,
  recomputed from its stored features with each similarity (``centred``, ``cosine``), against the
  target part's pixels in every view: ROC AUC over the object's pixels, and the share of the object's
  pixels above 0.5 inside and outside the target part (what training keeps after its 0.5 threshold).
  Writes a PNG of the distributions (--plot).
- ``--rules``: each geometric part rule run on the assets of its categories that their package
  splits into parts, scored by the IoU of the rule's part with the package's part of the same name.

    python bench/annotate.py --bundle BUNDLE --objects 8 --jobs 2
    python bench/annotate.py --quality DATA/annotations --plot docs/annotation_similarity.png
    python bench/annotate.py --rules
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
from uad_lite.annotate.dataset import AnnotationDataset, finished_metas, part_source
from uad_lite.annotate.pipeline import STAGES, AnnotateConfig, part_labeller_for, run
from uad_lite.annotate.scene import load_scene
from uad_lite.annotate.similarity import SIMILARITIES
from uad_lite.plugins.parts import PartsProvider

SOURCES = ["object_sim", "metaworld", "kitchen", "libero"]
SAME_PART = {"cap": ("cap", "cork"), "handle": ("handle",), "blade": ("blade",), "head": ("head",)}


def machine() -> str:
    return (f"machine: {platform.processor() or platform.machine()}, {len(os.sched_getaffinity(0))} CPUs; "
            f"python {platform.python_version()}")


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


def throughput(args) -> None:
    assets = pick_assets(args.objects, SOURCES, args.source_option)
    print(f"{machine()}; {len(assets)} objects: {', '.join(a.id for a in assets)}")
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


def quality(args) -> None:
    """Map quality of every similarity, recomputed from the stored features of `args.quality`."""
    from PIL import Image
    from sklearn.metrics import roc_auc_score

    from uad_lite.annotate.remap import object_maps

    root = args.quality
    records = []          # (similarity, parts source, object, auc, share in, share out, share of object)
    metas = list(finished_metas(root))
    print(f"{machine()}; {root}: {len(metas)} objects")
    for meta in metas:
        folder = root / "objects" / meta["slug"]
        parts = [np.asarray(Image.open(folder / v["parts"]), np.int64) - 1 for v in meta["views"]]
        source = (part_source(meta) or "none").split(":")[0]
        for similarity in SIMILARITIES:
            for j, per_view in object_maps(folder, meta, similarity):
                part = meta["instructions"][j]["part"]
                if part not in meta["parts"]:
                    continue
                index = meta["parts"].index(part)
                for labels, amap in zip(parts, per_view):
                    fg = labels >= 0
                    target = labels[fg] == index
                    if target.sum() < 20 or target.all():
                        continue
                    above = amap[fg] > 0.5
                    records.append((similarity, source, meta["id"], roc_auc_score(target, amap[fg]),
                                    above[target].mean(), above[~target].mean(), above.mean()))
    if not records:
        raise SystemExit("no item with a target part and stored features")
    rec = np.array([r[3:] for r in records], float)
    sims = np.array([r[0] for r in records])
    srcs = np.array([r[1] for r in records])
    objs = np.array([r[2] for r in records])
    print("| similarity | parts from | objects | views x instructions | AUC mean | AUC median | "
          "> 0.5 inside part | > 0.5 outside part | > 0.5 of object |")
    print("|---|---|---|---|---|---|---|---|---|")
    for similarity in SIMILARITIES:
        for source in ["all"] + sorted(set(srcs)):
            keep = (sims == similarity) & ((srcs == source) if source != "all" else True)
            if not keep.any():
                continue
            r = rec[keep]
            print(f"| {similarity} | {source} | {len(set(objs[keep]))} | {len(r)} | {r[:, 0].mean():.3f} | "
                  f"{np.median(r[:, 0]):.3f} | {100 * r[:, 1].mean():.0f}% | {100 * r[:, 2].mean():.0f}% | "
                  f"{100 * r[:, 3].mean():.0f}% |")
    if args.plot:
        plot_quality(args.plot, rec, sims)
        print(f"plot: {args.plot}")


def plot_quality(path: Path, rec: np.ndarray, sims: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    colours = {"centred": "tab:blue", "cosine": "tab:orange"}
    for similarity in SIMILARITIES:
        r = rec[sims == similarity]
        kw = {"alpha": 0.55, "color": colours[similarity], "label": similarity}
        axes[0].hist(r[:, 0], bins=np.linspace(0, 1, 41), **kw)
        axes[1].hist(100 * r[:, 1], bins=np.linspace(0, 100, 41), **kw)
        axes[2].hist(100 * r[:, 2], bins=np.linspace(0, 100, 41), **kw)
    for ax, title in zip(axes, ("ROC AUC of the map vs the target part", "% of the target part's pixels > 0.5",
                                "% of the other object pixels > 0.5")):
        ax.set_title(title, fontsize=10)
        ax.set_ylabel("views x instructions")
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def rules(args) -> None:
    """Each rule on split assets of its categories, against the package's parts."""
    from uad_lite.annotate.geometry import label_views
    from uad_lite.annotate.render import render_views

    assets, _ = source_assets(["offline"], args.source_option)
    config = AnnotateConfig()
    print(f"{machine()}; {args.views} views of {args.size} px")
    print("| asset | category | rule | part | package part | IoU | share of the object |")
    print("|---|---|---|---|---|---|---|")
    for asset in assets:
        labeller = part_labeller_for(asset.category, config)
        if labeller is None:
            continue
        scene = load_scene(asset)
        if not scene.named_parts:
            continue
        views = render_views(scene, args.views, args.size)
        truth = views.part
        labelled, _ = label_views(views, labeller, asset.category)
        names = labeller.parts_for(asset.category)
        fg = truth >= 0
        for k, name in enumerate(names):
            for other in SAME_PART.get(name, ()):
                if other in scene.parts:
                    a = labelled.part == k
                    b = truth == scene.parts.index(other)
                    print(f"| {asset.id} | {asset.category} | {labeller.name} | {name} | {other} | "
                          f"{(a & b).sum() / max((a | b).sum(), 1):.2f} | {b.sum() / fg.sum():.2f} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", help="bundle folder (default: the default bundle)")
    ap.add_argument("--objects", type=int, default=8)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--feature-sides", type=int, nargs="+", default=[448, 224, 672])
    ap.add_argument("--source-option", action="append", default=[], metavar="SOURCE.KEY=VALUE")
    ap.add_argument("--keep", type=Path, help="keep the throughput datasets under this folder")
    ap.add_argument("--quality", type=Path, metavar="DIR", help="map quality per similarity of an annotated folder")
    ap.add_argument("--plot", type=Path, help="with --quality: PNG of the distributions")
    ap.add_argument("--rules", action="store_true", help="geometric part rules vs the package's parts")
    ap.add_argument("--views", type=int, default=8, help="with --rules: views per asset")
    ap.add_argument("--size", type=int, default=320, help="with --rules: view size")
    args = ap.parse_args()
    if args.quality:
        quality(args)
    elif args.rules:
        rules(args)
    else:
        throughput(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
