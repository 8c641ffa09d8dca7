"""How large the asked parts are, in patches of the 24 x 32 grid: in a room cache's training slots (per task)
against a mask dataset's parts (per split). The issue-37 finding: the rooms' tool heads and blades covered 1-8
patches, UMD-i's 25-130.

    python docs/experiments/scripts/part_areas.py RUNS/model/features DATA/umd-i [RUNS/model/rooms]

A cache built before version 3 keeps no task keys: give its rooms folder, whose tasks the cache sorted the same way.
"""
import json, sys
from collections import defaultdict
from pathlib import Path
import numpy as np
from PIL import Image
from uad_lite.train.cache import FeatureCache

TASKS = [("spoon", "head"), ("hammer", "head"), ("spatula", "head"), ("knife", "blade"), ("mug", "handle"),
         ("cup", "inside"), ("bowl", "inside")]
cache, photos = FeatureCache(sys.argv[1]), Path(sys.argv[2])
if cache.task_keys is None:
    tasks = json.loads((Path(sys.argv[3]) / "meta.json").read_text())["tasks"]
    cache.task_keys = sorted((c, p) for c, parts in tasks.items() for p, texts in parts.items() if texts)
rows, cols = cache.meta["grid"]
areas = defaultdict(list)
for i in cache.split("train", "heldout"):
    for s, t in enumerate(cache.slots[i]):
        if t >= 0 and tuple(cache.task_keys[t]) in TASKS:
            area = float((cache.targets[i, s] > 0.25).sum())
            if area:
                areas[tuple(cache.task_keys[t])].append(area)
for task in TASKS:
    a = np.array(areas[task] or [0.0])
    print(f"rooms {task[0]:>8} {task[1]:<7} n={len(areas[task]):4d} patches 10/50/90 % {np.percentile(a, [10, 50, 90]).round(1)}")
by_split = defaultdict(list)
for line in (photos / "annotations.jsonl").read_text().splitlines():
    row = json.loads(line)
    mask = Image.open(photos / row["mask"]).convert("L").resize((cols, rows), Image.BILINEAR)
    by_split[row["split"]].append(float((np.asarray(mask) > 64).sum()))
for split, a in sorted(by_split.items()):
    print(f"photos {split:<16} n={len(a):4d} patches 10/50/90 % {np.percentile(a, [10, 50, 90]).round(1)}")
