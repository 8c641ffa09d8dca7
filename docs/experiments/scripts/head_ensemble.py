"""Query-time experiment: the mean of several heads' maps.

    python docs/experiments/scripts/head_ensemble.py DATASET FIELD SPLIT BUNDLE [BUNDLE ...]

Each bundle gives a probability map (the heads were trained on the same DINOv2 ViT-S/14 features, so in a
runtime one backbone pass would serve them all), and "mean" averages them. SPLIT keeps the items of
one split (e.g. `train` of a rendered held-out set: views of validation rooms), `all` keeps every item.
Prints AUC / peak hit / top-1 % per head and for the mean.
"""
import sys
import numpy as np
from PIL import Image
import uad_lite
from uad_lite import metrics
from uad_lite.evaluation.datasets import MaskDataset
from uad_lite.runtime import sigmoid, upsample_bilinear

root, field, split, *bundles = sys.argv[1:]
dataset = MaskDataset(root, field)
models = [uad_lite.load(b, num_threads=2) for b in bundles]
names = [f"head{i}" for i in range(len(models))] + ["mean"]
scores = {k: [] for k in names}
last = None
for item in dataset.items:
    if split != "all" and item.split != split:
        continue
    mask = dataset.load_target(item)
    if mask.all() or not mask.any():
        continue
    if item.image != last:
        rgb = np.asarray(Image.open(item.image).convert("RGB"))
        feats, last = [m.features(rgb) for m in models], item.image
    probs = [sigmoid(m.logits(f, m.embed([item.text]))[0]) for m, f in zip(models, feats)]
    h, w = mask.shape
    for name, g in zip(names, probs + [np.mean(probs, 0)]):
        pred = upsample_bilinear(g.astype(np.float32), h, w)
        scores[name].append((metrics.auc(pred, mask), metrics.peak_hit(pred, mask), metrics.top_precision(pred, mask)))
print(f"{root} {field} {split}: {len(scores['mean'])} items")
for name, b in zip(names, bundles + ["(mean of the maps)"]):
    auc, peak, top = np.mean(scores[name], 0)
    print(f"{name:6s} {auc:.3f} / {peak:.3f} / {top:.3f}  {b}")
