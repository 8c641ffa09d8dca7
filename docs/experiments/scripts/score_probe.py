"""Can a map's statistics tell an absent object from a present one? On a room cache's val views: the head's
maximum, mean and peak softmax share per instruction slot, logistic fits of the peak-hit outcome on them, their
ECE and the share of absent-object queries scored below 0.2, and the present-vs-absent AUC of each statistic.

    python docs/experiments/scripts/score_probe.py RUNS/model/features export/default_model
"""
import sys
import numpy as np
import torch
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import roc_auc_score
from uad_lite.calibration import expected_calibration_error
from uad_lite.train.cache import FeatureCache
from uad_lite.train.calibrate import load_head
from uad_lite.train.trainer import cache_batch, phrasing_table

cache, head = FeatureCache(sys.argv[1]), load_head(sys.argv[2])
scenes, phrasings, stats, present, hit = cache.split("val"), phrasing_table(cache), [], [], []
for i in range(0, len(scenes), 16):
    feats, owner, lang, targets = cache_batch(cache, scenes[i:i + 16], phrasings, None)
    with torch.no_grad():
        out = head.query(head.stem(feats)[owner], lang)[:, 0].flatten(1)
    share = torch.softmax(out, 1).max(1).values
    stats.append(torch.stack([out.max(1).values, out.mean(1), torch.log(share)], 1).numpy())
    flat = targets.flatten(1)
    present.append((flat.sum(1) > 0).numpy())
    hit.append((flat[torch.arange(len(out)), out.argmax(1)] > 0).numpy())
X, P, H = np.concatenate(stats), np.concatenate(present), np.concatenate(hit)
y = H & P
print(f"val queries {len(y)}, absent {(~P).sum()}, peak hit of the present {H[P].mean():.3f}")
for name, cols in (("max", [0]), ("max+mean", [0, 1]), ("max+mean+share", [0, 1, 2])):
    p = LogisticRegression(C=1e4, max_iter=2000).fit(X[:, cols], y).predict_proba(X[:, cols])[:, 1]
    print(f"{name}: ECE {expected_calibration_error(p, y):.3f}, absent below 0.2 {(p[~P] < 0.2).mean():.3f}")
for name, col in (("max", 0), ("mean", 1), ("share", 2)):
    print(f"present vs absent AUC by {name}: {roc_auc_score(P, X[:, col]):.3f}")
