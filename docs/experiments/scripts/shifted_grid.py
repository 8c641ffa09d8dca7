"""Query-time experiment: features at half the patch stride, from four passes of the backbone on shifted inputs.

    python docs/experiments/scripts/shifted_grid.py BUNDLE DATASET [text_field] [limit]

DATASET is a mask dataset (annotations.jsonl with image, mask, and the text field). The network input is
shifted by -3 and +4 pixels along each axis (edge-padded); the four grids interleave into one with twice the
rows and columns, whose cells lie 7 px apart. The pointwise head applies to it unchanged. Scored against
the single pass on the same items; backbone time summed per method.
"""
import json, sys, time
from pathlib import Path
import numpy as np
from PIL import Image
import uad_lite
from uad_lite import metrics

SHIFTS = (-3, 4)


def shifted_features(model, rgb):
    x = model.preprocess(rgb)
    p = model.preprocess.patch_size
    rows, cols = x.shape[2] // p, x.shape[3] // p
    pad = max(map(abs, SHIFTS))
    padded = np.pad(x, ((0, 0), (0, 0), (pad, pad), (pad, pad)), mode="edge")
    grid = None
    for a, dy in enumerate(SHIFTS):
        for b, dx in enumerate(SHIFTS):
            view = np.ascontiguousarray(padded[:, :, pad + dy:pad + dy + x.shape[2], pad + dx:pad + dx + x.shape[3]])
            f = model.run_backbone(view)
            if grid is None:
                grid = np.empty((1, f.shape[1], 2 * rows, 2 * cols), np.float32)
            grid[:, :, a::2, b::2] = f
    return model.features_of(rgb, grid)


bundle, root = sys.argv[1], Path(sys.argv[2])
field = sys.argv[3] if len(sys.argv) > 3 else "instruction"
limit = int(sys.argv[4]) if len(sys.argv) > 4 else None
model = uad_lite.load(bundle)
rows = [json.loads(l) for l in (root / "annotations.jsonl").read_text().splitlines() if l.strip()][:limit]
methods = {"single": model.features, "shifted": lambda rgb: shifted_features(model, rgb)}
scores = {k: [] for k in methods}
times = dict.fromkeys(methods, 0.0)
feats, last = {}, None
for r in rows:
    rgb = np.asarray(Image.open(root / r["image"]).convert("RGB"))
    mask = np.asarray(Image.open(root / r["mask"]).convert("L").resize(rgb.shape[1::-1], Image.NEAREST)) > 127
    if mask.all() or not mask.any():
        continue
    if r["image"] != last:
        for k, fn in methods.items():
            t = time.perf_counter()
            feats[k] = fn(rgb)
            times[k] += time.perf_counter() - t
        last = r["image"]
    for k in methods:
        pred = model.maps(feats[k], [r[field]])[0]
        scores[k].append((metrics.auc(pred, mask), metrics.peak_hit(pred, mask), metrics.top_precision(pred, mask)))
for k, s in scores.items():
    auc, peak, top = np.mean(s, axis=0)
    print(f"{k}: {len(s)} items, AUC {auc:.3f}, peak hit {peak:.3f}, top-1 % {top:.3f}, backbone {times[k]:.1f} s")
