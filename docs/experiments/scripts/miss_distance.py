"""How far each peak lies from its part, and how large the part is, from a `uad-lite eval` report's saved maps.

    python docs/experiments/scripts/miss_distance.py REPORT [method]

REPORT is the folder `uad-lite eval --report` wrote (items.jsonl, and maps/ for every item: `--figures` at
least the number of items); distances are on the saved thumbnails, in patches of the model's grid (the image's
long side over 32, the grid of the 448-px input).
"""
import json, sys
from pathlib import Path
import numpy as np
from scipy import ndimage

report = Path(sys.argv[1])
method = sys.argv[2] if len(sys.argv) > 2 else "model"
misses, sizes = [], []
for i, line in enumerate((report / "items.jsonl").read_text().splitlines()):
    item, saved = json.loads(line), report / "maps" / f"{i:06d}.npz"
    if not saved.exists():
        continue
    maps = np.load(saved)
    pred, part = maps[f"map_{method}"], maps["target"] > 0.5
    y, x = np.unravel_index(np.argmax(pred), pred.shape)
    distance = ndimage.distance_transform_edt(~part)[y, x] / (max(pred.shape) / 32)
    sizes.append(100 * part.mean())
    if distance > 0:
        misses.append(distance)
    print(f"{item['text'][:50]:50s} part {sizes[-1]:.2f} % of the image, peak {distance:.1f} patches off")
print(f"{len(misses)} misses of {len(sizes)}: {sum(d <= 2 for d in misses)} within 2 patches, median "
      f"{np.median(misses):.1f} patches off; parts' median size {np.median(sizes):.2f} % of the image")
