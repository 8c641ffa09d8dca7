"""Paired comparison of head_sweep.py runs on their real-photo peaks: each run's peak hit per set and wording,
pooled over every set and wording, and the pooled difference to the first run with a paired percentile-bootstrap
interval over queries (2000 resamples, seed 0). The last record of each name in RESULTS is used.

    python docs/experiments/scripts/sweep_compare.py RUNS/sweep/results.jsonl BASE NAME [NAME ...]
"""
import json
import sys

import numpy as np

path, *names = sys.argv[1:]
runs = {}
for line in open(path):
    record = json.loads(line)
    if all("instruction" in by_field for by_field in record["dev"].values()):   # dev keyed by photo set
        runs[record["name"]] = record
hits = {}
for name in names:
    dev = runs[name]["dev"]
    hits[name] = np.concatenate([np.array(dev[s][f]["hits"]) for s in sorted(dev) for f in sorted(dev[s])])
rng = np.random.default_rng(0)
base = names[0]
draws = rng.integers(0, len(hits[base]), (2000, len(hits[base])))
for name in names:
    dev = runs[name]["dev"]
    cells = "  ".join(f"{s}/{f} {dev[s][f]['peak']:.3f}" for s in sorted(dev) for f in sorted(dev[s]))
    diff = hits[name] - hits[base]
    low, high = np.percentile(diff[draws].mean(1), [2.5, 97.5])
    cal = runs[name].get("calibration", {})
    print(f"{name}: {cells}  pooled {hits[name].mean():.3f} ({len(diff)}), minus {base} {diff.mean():+.3f} "
          f"[{low:+.3f}, {high:+.3f}]  val peak {runs[name]['val_peak']}  absent < 0.2 {cal.get('absent_below_0.2')}")
