"""A room feature cache's copy whose tasks carry the ``parts`` provider's current phrasings (the features,
targets and slots are shared through symbolic links; only the text side is rewritten).

    python docs/experiments/scripts/rephrase_cache.py RUNS/kin/features RUNS/kin/rooms RUNS/kin-text

Each task keeps its (category, part), so a head trained on the copy sees the same images and targets under
the new wordings.
"""
import json, sys
from pathlib import Path
import numpy as np
from uad_lite.atomic import write_json
from uad_lite.nn.text import load_text_encoder
from uad_lite.plugins.parts import phrasings
from uad_lite.train.trainer import load_config

src, rooms, dst = (Path(a) for a in sys.argv[1:4])
tasks_by_category = json.loads((rooms / "meta.json").read_text())["tasks"]
keys = sorted((c, p) for c, parts in tasks_by_category.items() for p, texts in parts.items() if texts)
new = {k: list(phrasings(k[1], k[0])) for k in keys}
assert all(new[k] for k in keys), "every task keeps a phrasing"
instructions = sorted({t for k in keys for t in new[k]})
index = {t: i for i, t in enumerate(instructions)}
dst.mkdir(parents=True, exist_ok=True)
for name in ("features.f16", "targets.f16", "similarity.f16", "slots.npy", "scenes.jsonl", "meta.json", "preview.png"):
    if not (dst / name).exists():
        (dst / name).symlink_to((src / name).resolve())
text = load_text_encoder(**load_config(None, "rooms").model.text_encoder)
np.save(dst / "embeddings.npy", np.asarray(text.encode(instructions), np.float32))
write_json(dst / "instructions.json", instructions)
write_json(dst / "tasks.json", [[index[t] for t in new[k]] for k in keys])
old = sum(len(v) for c in tasks_by_category.values() for v in c.values())
print(f"{len(keys)} tasks: {old} phrasings before, {sum(len(v) for v in new.values())} now ({len(instructions)} distinct)")
