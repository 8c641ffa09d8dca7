"""Query-time refinement experiment: a second backbone pass on a crop around the first map's object.

    python docs/experiments/scripts/refine_crop.py BUNDLE DATASET [text_field]

DATASET is a mask dataset (annotations.jsonl with image, mask, and the text field).
The crop: the connected region of the first map >= half its maximum that holds the peak, its box doubled
(at least 35 % of the image's short side), clipped; inside it the crop's map, outside the first map x 0.5.
"""
import json, sys, time
from pathlib import Path
import numpy as np
from PIL import Image
from scipy import ndimage
import uad_lite
from uad_lite import metrics

bundle, root = sys.argv[1], Path(sys.argv[2])
field = sys.argv[3] if len(sys.argv) > 3 else "instruction"
model = uad_lite.load(bundle)
rows = [json.loads(l) for l in (root / "annotations.jsonl").read_text().splitlines() if l.strip()]
scores = {"single": [], "refined": []}
times = {"single": 0.0, "refined": 0.0}
cache = {}
for r in rows:
    rgb = np.asarray(Image.open(root / r["image"]).convert("RGB"))
    mask = np.asarray(Image.open(root / r["mask"]).convert("L")) > 127
    if mask.all() or not mask.any():
        continue
    t = time.perf_counter()
    feats = model.features(rgb)
    first = model.maps(feats, [r[field]])[0]
    times["single"] += time.perf_counter() - t
    t = time.perf_counter()
    lab, _ = ndimage.label(first >= 0.5 * first.max())
    py, px = np.unravel_index(np.argmax(first), first.shape)
    ys, xs = np.nonzero(lab == lab[py, px])
    h, w = first.shape
    side = max(2 * (ys.max() - ys.min() + 1), 2 * (xs.max() - xs.min() + 1), int(0.35 * min(h, w)))
    cy, cx = (ys.max() + ys.min()) // 2, (xs.max() + xs.min()) // 2
    y0, x0 = max(0, cy - side // 2), max(0, cx - side // 2)
    y1, x1 = min(h, y0 + side), min(w, x0 + side)
    crop = model.maps(model.features(np.ascontiguousarray(rgb[y0:y1, x0:x1])), [r[field]])[0]
    refined = first * 0.5
    refined[y0:y1, x0:x1] = crop
    times["refined"] += time.perf_counter() - t  # the refinement's extra cost
    for name, pred in (("single", first), ("refined", refined)):
        scores[name].append((metrics.peak_hit(pred, mask), metrics.top_precision(pred, mask), metrics.auc(pred, mask)))
n = len(scores["single"])
for name, s in scores.items():
    a = np.mean(s, 0)
    print(f"{name}: n={n} peak={a[0]:.3f} top1={a[1]:.3f} auc={a[2]:.3f} s/query={times[name] / n:.3f}"
          + (" (extra)" if name == "refined" else ""))
