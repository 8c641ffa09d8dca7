"""Text-side experiment: each query asked with its own text, and with the training phrasing nearest to it.

    python docs/experiments/scripts/nearest_phrasing.py BUNDLE CACHE DATASET [text_field]

CACHE is the feature cache the bundle's head was trained on (its phrasings and their embeddings); DATASET a
mask dataset. If the head's misses came from phrasings unlike the training ones, the nearest training
phrasing (cosine of the bundle's text embeddings) would recover them.
"""
import json, sys
from pathlib import Path
import numpy as np
from PIL import Image
import uad_lite
from uad_lite import metrics
from uad_lite.train.cache import FeatureCache

model, cache, root = uad_lite.load(sys.argv[1]), FeatureCache(sys.argv[2]), Path(sys.argv[3])
field = sys.argv[4] if len(sys.argv) > 4 else "instruction"
known = cache.embeddings.astype(np.float32)
unit = known / np.linalg.norm(known, axis=1, keepdims=True)
rows = [json.loads(l) for l in (root / "annotations.jsonl").read_text().splitlines() if l.strip()]
hits = {"own": [], "nearest": []}
for r in rows:
    rgb = np.asarray(Image.open(root / r["image"]).convert("RGB"))
    mask = np.asarray(Image.open(root / r["mask"]).convert("L").resize(rgb.shape[1::-1], Image.NEAREST)) > 127
    feats = model.features(rgb)
    own = model.embed([r[field]])
    j = int(np.argmax(unit @ (own[0] / np.linalg.norm(own[0]))))
    for k, emb in (("own", own), ("nearest", known[j:j + 1])):
        hits[k].append(metrics.peak_hit(model.maps_from_embeddings(feats, emb)[0], mask))
    print(f"{r[field]!r} -> {cache.instructions[j]!r} (cosine {unit[j] @ own[0] / np.linalg.norm(own[0]):.3f})")
print(", ".join(f"{k}: peak hit {np.mean(v):.3f}" for k, v in hits.items()), f"({len(rows)} queries)")
