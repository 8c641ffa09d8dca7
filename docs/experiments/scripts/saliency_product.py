"""The model's map beside the text-free saliency map and their products, on mask datasets: peak hit and AUC
per set, text field and split (mean over items).

    python docs/experiments/scripts/saliency_product.py DATA/umd-i DATA/roboafford-dev > RUNS/product.json
    python docs/experiments/scripts/saliency_product.py --summary RUNS/product.json
"""
import collections, json, sys
import numpy as np
import uad_lite
from uad_lite import metrics
from uad_lite.evaluation.baselines import ImgFocusSaliency
from uad_lite.evaluation.datasets import MaskDataset
from uad_lite.image import load_image

COMBINATIONS = {"model": lambda m, s: m, "saliency": lambda m, s: s, "model*saliency": lambda m, s: m * s,
                "model*sqrt(saliency)": lambda m, s: m * np.sqrt(s), "model*saliency^2": lambda m, s: m * s ** 2}


def score(roots):
    model, saliency, rows = uad_lite.load(), ImgFocusSaliency(), []
    for root in roots:
        for field in ("instruction", "question"):
            ds, seen = MaskDataset(root, field), {}
            for item in ds.items:
                if item.image not in seen:
                    rgb = load_image(item.image)
                    seen = {item.image: (model.features(rgb), saliency.saliency(rgb))}
                feats, sal = seen[item.image]
                m, gt = model.maps(feats, [item.text])[0], ds.load_target(item)
                row = {"set": ds.root.name, "field": field, "split": item.split}
                for name, combine in COMBINATIONS.items():
                    pred = combine(m, sal)
                    row[name] = {"peak_hit": metrics.peak_hit(pred, gt), "auc": metrics.auc(pred, gt)}
                rows.append(row)
    return rows


def summary(rows):
    groups = collections.defaultdict(list)
    for r in rows:
        groups[r["set"], r["field"], "all"].append(r)
        groups[r["set"], r["field"], r["split"]].append(r)
    for key, rs in sorted(groups.items()):
        cells = " ".join(f"{n} {np.mean([r[n]['peak_hit'] for r in rs]):.2f}/{np.mean([r[n]['auc'] for r in rs]):.3f}"
                         for n in COMBINATIONS)
        print(" ".join(key), f"n={len(rs)}", cells)


if __name__ == "__main__":
    if sys.argv[1] == "--summary":
        summary(json.load(open(sys.argv[2])))
    else:
        print(json.dumps(score(sys.argv[1:])))
