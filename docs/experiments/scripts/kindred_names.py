"""Rendered check of kindred names (categories people call by each other's names, KINDRED below): on a room
cache's val views, each slot of a kindred category's part asked with its own phrasings and with each kindred
category's phrasings of the same part (patch-level peak hit), and the map maximum on the absent-object slots.

    python docs/experiments/scripts/kindred_names.py CACHE CHECKPOINT...
"""
import json, sys
from pathlib import Path
import numpy as np, torch
from uad_lite.nn.head import FiLMHead
from uad_lite.nn.model import load_checkpoint
from uad_lite.runtime import sigmoid
from uad_lite.train.cache import FeatureCache

KINDRED = (frozenset({"cup", "mug", "glass", "wine glass"}), frozenset({"pan", "pot"}),
           frozenset({"kettle", "teapot", "pitcher"}), frozenset({"cabinet", "drawer"}), frozenset({"spoon", "ladle"}))

cache = FeatureCache(sys.argv[1])
rooms = json.loads((Path(cache.meta["fingerprint"]["data"]) / "meta.json").read_text())
keys = sorted((c, p) for c, parts in rooms["tasks"].items() for p, texts in parts.items() if texts)  # the cache's task order
assert len(keys) == len(cache.tasks)
task_of = {k: j for j, k in enumerate(keys)}
heads = []
for path in sys.argv[2:]:
    ck = load_checkpoint(path)
    head = FiLMHead(ck.config.head)
    head.load_state_dict(ck.head_state)
    heads.append(head.eval())
own, kin, absent = ([[] for _ in heads] for _ in range(3))


def hits(head, feats, target, task):
    with torch.no_grad():
        logits = head(feats, torch.from_numpy(cache.embeddings[cache.tasks[task]]))[:, 0].numpy()
    return [float(target.flat[g.argmax()] > 0) for g in logits]


for i in cache.split("val"):
    feats = torch.from_numpy(np.asarray(cache.features[i:i + 1], np.float32))
    targets = np.asarray(cache.targets[i], np.float32)
    for s, t in enumerate(cache.slots[i]):
        if t < 0:
            continue
        category, part = keys[t]
        if targets[s].max() == 0:
            for k, head in enumerate(heads):
                with torch.no_grad():
                    logits = head(feats, torch.from_numpy(cache.embeddings[cache.tasks[t][:1]]))[0, 0].numpy()
                absent[k].append(float(sigmoid(logits.max())))
            continue
        others = [task_of[(c, part)] for g in KINDRED if category in g for c in sorted(g - {category}) if (c, part) in task_of]
        for k, head in enumerate(heads):
            if others:
                own[k] += hits(head, feats, targets[s], t)
                for o in others:
                    kin[k] += hits(head, feats, targets[s], o)
for path, o, x, a in zip(sys.argv[2:], own, kin, absent):
    print(f"{path}: own name peak hit {np.mean(o):.3f} ({len(o)}), kindred name {np.mean(x):.3f} ({len(x)}), "
          f"absent-object map max median {np.median(a):.3f} ({len(a)})")
