"""Where a head's peak goes on the val rooms of a room cache (views no head trained on), the issue-37 clutter
measure. Asked for a part in view (first phrasing): on that part, on the same-named part of another object in
view (the wrong object: the cup's handle for the mug's), or elsewhere. Asked for a same-named part on a
category the view does not show (3 per view, seeded; the trainer's hard negatives): how often the calibrated
maximum stays below 0.2, and how often the peak lands on the in-view object's part of that name.
`--categories-of HEAD` counts only the queries whose asked category that head was trained on (an older head's
categories, to compare it fairly with a head trained on more).

    python docs/experiments/scripts/wrong_object.py RUNS/model/features HEAD [HEAD ...] [--categories-of HEAD]
"""
import json
import sys
from pathlib import Path

import numpy as np
import torch

from uad_lite.calibration import Calibration
from uad_lite.nn.model import load_checkpoint
from uad_lite.runtime import sigmoid
from uad_lite.train.cache import FeatureCache
from uad_lite.train.calibrate import load_head
from uad_lite.train.trainer import phrasing_table, same_part_negatives

NEGATIVES, BATCH = 3, 16
args = sys.argv[1:]
known = None
if "--categories-of" in args:
    at = args.index("--categories-of")
    splits = json.loads((Path(args.pop(at + 1)) / "config.json").read_text())["meta"]["splits"]
    args.pop(at)
    known = {o.split("/")[-1].rsplit("_", 1)[0] for key in ("train_objects", "novel_instance_objects")
             for o in splits[key]} | set(splits["novel_categories"])
cache = FeatureCache(args[0])
categories = [c for c, _ in cache.task_keys]
phrasings = phrasing_table(cache)
parts = np.array([p for _, p in cache.task_keys])
candidates = same_part_negatives(cache)
scenes = cache.split("val")

for checkpoint in args[1:]:
    head, rng = load_head(checkpoint), np.random.default_rng(0)
    calibration = Calibration.from_dict(load_checkpoint(checkpoint).meta.get("calibration"))
    counts = {"on the part": 0, "same part, other object": 0, "elsewhere": 0}
    negative_max, negative_same = [], []
    for start in range(0, len(scenes), BATCH):
        order = np.sort(scenes[start:start + BATCH])
        feats = torch.from_numpy(np.asarray(cache.features[order], np.float32))
        slots, targets = cache.slots[order], np.asarray(cache.targets[order], np.float32)
        rows = [(j, s, t, True) for j in range(len(order)) for s, t in enumerate(slots[j]) if t >= 0 and len(phrasings[t])]
        rows += [(j, -1, t, False) for j, i in enumerate(order)
                 for t in rng.permutation([t for t in candidates[i] if len(phrasings[t])])[:NEGATIVES]]
        owner = torch.tensor([r[0] for r in rows])
        lang = torch.from_numpy(cache.embeddings[[phrasings[r[2]][0] for r in rows]])
        with torch.no_grad():
            out = head.query(head.stem(feats)[owner], lang)[:, 0].flatten(1).numpy()
        peaks = out.argmax(1)
        for (j, s, t, present), peak, top in zip(rows, peaks, out.max(1)):
            if known is not None and categories[t] not in known:
                continue
            flat = targets[j].reshape(len(slots[j]), -1)
            same = any(flat[o, peak] > 0 for o, u in enumerate(slots[j])
                       if u >= 0 and o != s and parts[u] == parts[t] and u != t)
            if present and flat[s].any():
                counts["on the part" if flat[s, peak] > 0 else "same part, other object" if same else "elsewhere"] += 1
            elif not present:
                negative_max.append(float(sigmoid(calibration.logits(np.float32(top)))))
                negative_same.append(same)
    total = sum(counts.values())
    print(checkpoint, f"{total} queries of parts in view:",
          ", ".join(f"{k} {v / total:.3f}" for k, v in counts.items()))
    print(f"  {len(negative_max)} same-named parts of absent categories: max < 0.2 in "
          f"{np.mean(np.array(negative_max) < 0.2):.3f}, peak on the in-view object's part in {np.mean(negative_same):.3f}")
