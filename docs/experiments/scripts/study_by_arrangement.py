"""A policy study's successes split by the scene's arrangement: as in the demonstrations' first arrangement
(arrangement 0: pour's bowl on +y, insert's marker in the first slot) or swapped. Each record's episode seeds are
reset once (no cameras) to read their layout.

    python docs/experiments/scripts/study_by_arrangement.py STUDY/trials/*.json
"""
import json
import sys
from collections import defaultdict

from uad_lite.robot import make

swapped: dict[tuple[str, str], dict[int, bool]] = defaultdict(dict)
rows = []
for path in sorted(sys.argv[1:]):
    r = json.loads(open(path).read())
    key = (r["task"], r["setting"])
    missing = [o["seed"] for o in r["outcomes"] if o["seed"] not in swapped[key]]
    if missing:
        env = make(*key, camera_size=None)
        for seed in missing:
            swapped[key][seed] = bool(env.reset(seed=seed)[1]["layout"].get("swapped"))
        env.close()
    split = {False: [], True: []}
    for o in r["outcomes"]:
        split[swapped[key][o["seed"]]].append(o["success"])
    rows.append(f"| {r['task']} | {r['setting']} | {r['obs']} | {sum(split[False])}/{len(split[False])} | "
                f"{sum(split[True])}/{len(split[True])} |")
print("| task | setting | observation | as arrangement 0 | swapped |\n|---|---|---|---|---|")
print("\n".join(rows))
