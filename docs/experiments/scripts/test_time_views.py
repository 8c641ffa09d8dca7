"""Maps averaged over test-time views (the image mirrored left-right, other input sizes) against the plain map, on
mask datasets: peak hit and AUC per set and text field, with the paired bootstrap interval of each variant minus
the plain map, pooled over every set and field.

    python docs/experiments/scripts/test_time_views.py DATA/umd-i DATA/roboafford-dev > RUNS/views.json
    python docs/experiments/scripts/test_time_views.py --summary RUNS/views.json
"""
import collections, json, sys
from dataclasses import replace

import numpy as np
import uad_lite
from uad_lite import metrics
from uad_lite.evaluation.datasets import MaskDataset
from uad_lite.image import load_image

SIDES = (336, 448, 560)  # 448: the bundle's own
VARIANTS = {"plain": [(448, False)], "flip": [(448, False), (448, True)],
            "sizes 336+448": [(336, False), (448, False)], "sizes 448+560": [(448, False), (560, False)],
            "flip, sizes 448+560": [(448, False), (448, True), (560, False), (560, True)]}


def views(model, rgb):
    """Features of every (max_side, mirrored) view the variants use."""
    out = {}
    for side, mirrored in {v for vs in VARIANTS.values() for v in vs}:
        image = rgb[:, ::-1].copy() if mirrored else rgb
        out[side, mirrored] = model.features(image, replace(model.preprocess, max_side=side))
    return out


def score(roots):
    model, rows = uad_lite.load(), []
    for root in roots:
        for field in ("instruction", "question"):
            ds, seen = MaskDataset(root, field), {}
            for item in ds.items:
                if item.image not in seen:
                    seen = {item.image: views(model, load_image(item.image))}
                feats, gt = seen[item.image], ds.load_target(item)
                maps = {v: model.maps(f, [item.text])[0] for v, f in feats.items()}
                maps = {v: m[:, ::-1] if v[1] else m for v, m in maps.items()}
                row = {"set": ds.root.name, "field": field, "split": item.split}
                for name, vs in VARIANTS.items():
                    pred = np.mean([maps[v] for v in vs], axis=0)
                    row[name] = {"peak_hit": metrics.peak_hit(pred, gt), "auc": metrics.auc(pred, gt)}
                rows.append(row)
    return rows


def paired(rows, name, metric, resamples=2000, seed=0):
    d = np.array([r[name][metric] - r["plain"][metric] for r in rows])
    idx = np.random.default_rng(seed).integers(0, len(d), (resamples, len(d)))
    low, high = np.percentile(d[idx].mean(axis=1), [2.5, 97.5])
    return f"{d.mean():+.3f} [{low:+.3f}, {high:+.3f}]"


def summary(rows):
    groups = collections.defaultdict(list)
    for r in rows:
        groups[r["set"], r["field"]].append(r)
    groups["pooled", ""] = rows
    for key, rs in groups.items():
        cells = "; ".join(f"{n} {np.mean([r[n]['peak_hit'] for r in rs]):.3f}/{np.mean([r[n]['auc'] for r in rs]):.3f}"
                          for n in VARIANTS)
        print(" ".join(key), f"n={len(rs)}:", cells)
    for n in list(VARIANTS)[1:]:
        print(f"pooled {n} - plain: peak hit {paired(rows, n, 'peak_hit')}, AUC {paired(rows, n, 'auc')}")


if __name__ == "__main__":
    if sys.argv[1] == "--summary":
        summary(json.load(open(sys.argv[2])))
    else:
        print(json.dumps(score(sys.argv[1:])))
