"""How far do part features carry? Peak hit of cosine maps to a part prototype (the mean normalised DINOv2
feature of a part's patches), with no head at all, three ways:

- rendered: one prototype per task from 1500 training views of a room cache, on its val views and on the photos
  (each photo query takes the task whose phrasings' mean embedding is nearest to its text);
- photos, leave one out: the prototype of the same part in the other photos of the set (never this one);
- photos, own: the prototype of this photo's own part (an upper bound: it knows the answer).

    python docs/experiments/scripts/prototype_probe.py CACHE PHOTOS   # PHOTOS: a mask dataset
"""
import json, sys
from pathlib import Path
import numpy as np
from PIL import Image
import uad_lite
from uad_lite import metrics
from uad_lite.runtime import upsample_bilinear
from uad_lite.train.cache import FeatureCache


def unit(f: np.ndarray) -> np.ndarray:
    """C x P features -> unit columns."""
    return f / (np.linalg.norm(f, axis=0, keepdims=True) + 1e-6)


def peak_hit(proto: np.ndarray, feats: np.ndarray, mask: np.ndarray) -> float:
    rows, cols = feats.shape[1:]
    grid = (proto @ unit(feats.reshape(len(feats), -1))).reshape(rows, cols)
    return metrics.peak_hit(upsample_bilinear(grid.astype(np.float32), *mask.shape), mask)


cache, root = FeatureCache(sys.argv[1]), Path(sys.argv[2])
model = uad_lite.load()
n, dim, rows, cols = cache.features.shape
rng = np.random.default_rng(0)
train = np.sort(rng.choice(cache.split("train"), min(1500, len(cache.split("train"))), replace=False))
sums, mass = np.zeros((len(cache.tasks), dim)), np.zeros(len(cache.tasks))
for start in range(0, len(train), 100):
    idx = train[start:start + 100]
    feats = np.asarray(cache.features[idx], np.float32).reshape(len(idx), dim, -1)
    targets = np.asarray(cache.targets[idx], np.float32).reshape(len(idx), -1, rows * cols)
    for b, s in zip(*np.nonzero(cache.slots[idx] >= 0)):
        task = cache.slots[idx][b, s]
        sums[task] += unit(feats[b]) @ targets[b, s]
        mass[task] += targets[b, s].sum()
protos = sums / np.maximum(mass, 1e-6)[:, None]
protos /= np.linalg.norm(protos, axis=1, keepdims=True) + 1e-9

val_hits = []
for i in cache.split("val"):
    feats = np.asarray(cache.features[i], np.float32).reshape(dim, -1)
    for s in np.nonzero(cache.slots[i] >= 0)[0]:
        target = np.asarray(cache.targets[i, s], np.float32).ravel()
        if target.sum() > 0 and mass[cache.slots[i, s]] > 0:
            val_hits.append(target[(protos[cache.slots[i, s]] @ unit(feats)).argmax()] > 0)
print(f"rendered prototypes on rendered val views: peak hit {np.mean(val_hits):.3f} ({len(val_hits)} queries)")

items = [json.loads(line) for line in (root / "annotations.jsonl").read_text().splitlines() if line.strip()]
photos = []
for r in items:
    feats = model.features(str(root / r["image"])).features[0]
    mask = np.asarray(Image.open(root / r["mask"]).convert("L")) > 127
    small = np.asarray(Image.fromarray(mask.astype(np.uint8) * 255).resize(feats.shape[:0:-1], Image.BOX), np.float32)
    part = unit(feats.reshape(dim, -1)) @ (small.ravel() / 255)
    photos.append((feats, mask, part / np.linalg.norm(part), r["instruction"].split(" --")[0], r["image"]))
tasks = np.stack([cache.embeddings[t].mean(0) for t in cache.tasks])
tasks /= np.linalg.norm(tasks, axis=1, keepdims=True)
for field in ("instruction", "question"):
    nearest = (model.embed([r[field] for r in items]) @ tasks.T).argmax(1)
    hits = [peak_hit(protos[t], f, m) for t, (f, m, *_) in zip(nearest, photos)]
    print(f"rendered prototypes on the photos ({field}): peak hit {np.mean(hits):.3f} ({len(hits)} queries)")
others = [[o[2] for o in photos if o[3] == name and o[4] != image] for _, _, _, name, image in photos]
loo = [peak_hit(np.mean(o, 0), f, m) for (f, m, *_), o in zip(photos, others) if o]
print(f"photo prototypes, leave one out: peak hit {np.mean(loo):.3f} ({len(loo)} queries with another photo of the part)")
print(f"photo prototypes, own part: peak hit {np.mean([peak_hit(p, f, m) for f, m, p, *_ in photos]):.3f}")
