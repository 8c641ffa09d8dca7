"""Peak hit by the part's share of the image, from an evaluation report's items and its mask dataset.

    python docs/experiments/scripts/size_breakdown.py DATASET REPORT [DATASET2]

DATASET is the mask dataset the report scored (rows in the same order as REPORT/items.csv); DATASET2, if
given, only has its parts' sizes printed (e.g. the dev photos, to compare the size distributions).
"""
import csv, sys
from pathlib import Path
import numpy as np
from uad_lite.evaluation.datasets import MaskDataset

BINS = ((0, 0.3), (0.3, 1), (1, 3), (3, 10), (10, 100))


def sizes(root: str) -> np.ndarray:
    """Each item's part as a percentage of its image."""
    dataset = MaskDataset(root)
    return np.array([dataset.load_target(item).mean() * 100 for item in dataset.items])


share = sizes(sys.argv[1])
items = list(csv.DictReader(open(Path(sys.argv[2]) / "items.csv")))
assert len(items) == len(share), "the report scored another dataset"
hit = np.array([float(i["model:peak_hit"]) for i in items])
print(f"part share of the image (%), quantiles 10/25/50/75/90: {np.percentile(share, [10, 25, 50, 75, 90]).round(2)}")
for lo, hi in BINS:
    s = (share >= lo) & (share < hi)
    print(f"{lo}-{hi} %: {s.sum()} items, peak hit {hit[s].mean():.3f}" if s.any() else f"{lo}-{hi} %: none")
if len(sys.argv) > 3:
    other = sizes(sys.argv[3])
    print(f"{sys.argv[3]}: quantiles 10/25/50/75/90: {np.percentile(other, [10, 25, 50, 75, 90]).round(2)}")
