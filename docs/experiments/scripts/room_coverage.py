"""How often the default model's rooms show each category, and how large its asked parts are there (the
issue-37 finding of 2026-12-24: held-out categories came up in 0-6 training rooms of 700).

    python docs/experiments/scripts/room_coverage.py plans RUNS/model/objects      # rooms per category, both splits
    python docs/experiments/scripts/room_coverage.py areas RUNS/model/rooms        # part sizes from the labels

`plans` only plans the rooms (no rendering): the split recipe (15 % of the categories and instances held out,
12 % of the rooms built around a held-out object) against every category in training rooms. `areas` reads a
rendered rooms folder's labels: per asked part, the views that show it, how many cover at least 1 and 25
patches (14 px), and its median and 90th-percentile size, for close-ups (every third view) and the other views.
"""
import sys
from collections import Counter, defaultdict

import numpy as np
from PIL import Image

from uad_lite.annotate.registry import registry
from uad_lite.annotate.room_dataset import RoomConfig, RoomDataset, assign_splits, plan_rooms

PARTS = [("spoon", "head"), ("hammer", "head"), ("spatula", "head"), ("knife", "blade"), ("mug", "handle"),
         ("cup", "inside")]
NAMED = ("spoon", "hammer", "remote control", "lamp")
SPLITS = {"held out": RoomConfig(),
          "every category": RoomConfig(novel_categories=0.0, novel_instances=0.0, heldout_rooms=0.0)}


def plans(objects: str) -> None:
    assets = registry().create("source", "procedural", {"count": 30, "folder": objects}).assets()
    categories = sorted({a.category for a in assets})
    for name, config in SPLITS.items():
        rooms = Counter(c for p in plan_rooms(assets, assign_splits(assets, config), config) if p["group"] != "val"
                        for c in set(p["categories"]))
        n = np.array([rooms[c] for c in categories])
        print(f"{name}: training rooms per category min {n.min()}, 10 % {np.percentile(n, 10):.0f}, median "
              f"{np.median(n):.0f}; in under 5 rooms {(n < 5).sum()} of {len(n)}; "
              + ", ".join(f"{c} {rooms[c]}" for c in NAMED))


def areas(folder: str) -> None:
    rooms = RoomDataset(folder)
    size = defaultdict(list)
    for row in rooms.views:
        label = np.asarray(Image.open(rooms.folder / row["label"])).astype(np.int32) - 1
        for key, mask in rooms.part_masks(label, row).items():
            if key in PARTS:
                size[key, row["view"] % 3 == 1].append(mask.sum() / 14 ** 2)
    for part in PARTS:
        for close_up in (False, True):
            a = np.array(size[part, close_up] or [0.0])
            print(f"{' '.join(part):>14} {'close-up' if close_up else 'other':>8}: shown {len(size[part, close_up]):4d}, "
                  f">= 1 patch {(a >= 1).sum():4d}, >= 25 {(a >= 25).sum():3d}, 50/90 % {np.percentile(a, [50, 90]).round(1)}")


{"plans": plans, "areas": areas}[sys.argv[1]](sys.argv[2])
