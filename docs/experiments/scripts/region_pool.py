"""Query-time experiment: pool the head's patch map over the image's own feature regions.

    python docs/experiments/scripts/region_pool.py BUNDLE DATASET [text_field] [limit]

The image's patches are split into KS regions by Ward clustering of their normalised features on the grid's
neighbour graph (scikit-learn); each patch's probability is replaced by its region's mean plus EPS times its own.
Scored against the single map on the same items.
"""
import sys, time
import numpy as np
from PIL import Image
from sklearn.cluster import AgglomerativeClustering
from sklearn.feature_extraction.image import grid_to_graph
import uad_lite
from uad_lite import metrics
from uad_lite.evaluation.datasets import MaskDataset
from uad_lite.runtime import sigmoid, upsample_bilinear

KS = (16, 32, 64)
EPS = 0.1


def regions(feats, k):
    f = feats.features[0]
    c, r, w = f.shape
    x = f.reshape(c, -1).T
    x = x / np.linalg.norm(x, axis=1, keepdims=True)
    conn = grid_to_graph(r, w)
    return AgglomerativeClustering(n_clusters=k, connectivity=conn, linkage="ward").fit_predict(x).reshape(r, w)


def pooled(prob, labels, eps=EPS):
    sums = np.bincount(labels.ravel(), prob.ravel())
    counts = np.bincount(labels.ravel())
    return (sums / counts)[labels] + eps * prob


dataset = MaskDataset(sys.argv[2], sys.argv[3] if len(sys.argv) > 3 else "instruction")
limit = int(sys.argv[4]) if len(sys.argv) > 4 else None
model = uad_lite.load(sys.argv[1])
methods = ["single"] + [f"pool{k}" for k in KS]
scores = {k: [] for k in methods}
last, t_cluster = None, 0.0
for item in dataset.items[:limit]:
    rgb = np.asarray(Image.open(item.image).convert("RGB"))
    mask = dataset.load_target(item)
    if mask.all() or not mask.any():
        continue
    if item.image != last:
        feats = model.features(rgb)
        t = time.perf_counter()
        labels = {k: regions(feats, k) for k in KS}
        t_cluster += time.perf_counter() - t
        last = item.image
    prob = sigmoid(model.logits(feats, model.embed([item.text]))[0])
    h, w = rgb.shape[:2]
    grids = {"single": prob} | {f"pool{k}": pooled(prob, labels[k]) for k in KS}
    for name, g in grids.items():
        pred = upsample_bilinear(g.astype(np.float32), h, w)
        scores[name].append((metrics.auc(pred, mask), metrics.peak_hit(pred, mask), metrics.top_precision(pred, mask)))
for k, s in scores.items():
    auc, peak, top = np.mean(s, axis=0)
    print(f"{k}: {len(s)} items, AUC {auc:.3f}, peak hit {peak:.3f}, top-1 % {top:.3f}")
print(f"clustering {t_cluster:.1f} s for {len(KS)} k")
