"""From the annotation dataset to what training needs: views with their maps, and held-out splits.

The four evaluation splits follow the paper: the training objects themselves, novel instances (held-out
objects of training categories), novel categories (every object of held-out categories) and novel
instructions (held-out instruction strings, asked of training objects). Nothing of a held-out object,
category or instruction is trained on. Their ground truth is not the pipeline's own continuous map but
the asset's part mask (the handle's pixels for a "grasp the handle" instruction), so only items whose
target part is known are evaluated.
"""

from __future__ import annotations

import json
import os
import random
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from ..annotate.dataset import AnnotationDataset, AnnotationItem
from ..atomic import write_atomic, write_json
from ..errors import ConfigError
from .cache import ViewRef
from .composite import ObjectView

SPLITS = ("train", "novel_instance", "novel_category", "novel_instruction")


@dataclass
class SplitConfig:
    novel_category: float = 0.15      # share of categories held out entirely
    novel_instance: float = 0.15      # share of the remaining multi-object categories' objects held out
    novel_instruction: float = 0.1    # share of instruction strings held out
    val_objects: float = 0.08         # share of training objects whose scenes validate (not trained on)
    seed: int = 0


@dataclass
class Splits:
    """Object ids, categories and instructions of every split (JSON-serialisable)."""

    train_objects: list[str]
    val_objects: list[str]
    novel_instance_objects: list[str]
    novel_categories: list[str]
    novel_instructions: list[str]

    def save(self, path: Path) -> None:
        write_json(path, asdict(self))

    @classmethod
    def load(cls, path: Path) -> "Splits":
        return cls(**json.loads(Path(path).read_text()))

    def of(self, item: AnnotationItem) -> str | None:
        """The evaluation split an item belongs to, or None if it is neither trained on nor evaluated."""
        if item.category in self.novel_categories:
            return "novel_category"
        if item.object_id in self.novel_instance_objects:
            return "novel_instance"
        if item.instruction in self.novel_instructions:
            return "novel_instruction" if item.object_id in self.train_objects else None
        return "train" if item.object_id in self.train_objects else None


def make_splits(dataset: AnnotationDataset, config: SplitConfig = SplitConfig()) -> Splits:
    rng = random.Random(config.seed)
    objects_of: dict[str, list[str]] = defaultdict(list)
    for obj, cat in sorted({(i.object_id, i.category) for i in dataset}):
        objects_of[cat].append(obj)
    categories = sorted(objects_of)
    if len(categories) < 3:
        raise ConfigError(f"held-out splits need at least 3 categories, the dataset has {len(categories)}")
    novel_categories = sorted(rng.sample(categories, max(1, round(config.novel_category * len(categories)))))
    pool = [o for c in categories if c not in novel_categories and len(objects_of[c]) > 1 for o in objects_of[c]]
    novel_instances = sorted(rng.sample(pool, min(len(pool), max(1, round(config.novel_instance * len(pool))))))
    kept = [o for c in categories if c not in novel_categories for o in objects_of[c] if o not in novel_instances]
    # Hold out instruction strings of kept objects, but never an object's only instruction.
    by_object: dict[str, set[str]] = defaultdict(set)
    for i in dataset:
        if i.object_id in kept:
            by_object[i.object_id].add(i.instruction)
    candidates = sorted({t for ts in by_object.values() for t in ts})
    rng.shuffle(candidates)
    novel_instructions: list[str] = []
    target = max(1, round(config.novel_instruction * len(candidates)))
    for text in candidates:
        if len(novel_instructions) >= target:
            break
        if all(len(ts - {text} - set(novel_instructions)) >= 1 for ts in by_object.values() if text in ts):
            novel_instructions.append(text)
    rng.shuffle(kept)
    n_val = round(config.val_objects * len(kept))
    return Splits(sorted(kept[n_val:]), sorted(kept[:n_val]), novel_instances, novel_categories,
                  sorted(novel_instructions))


def training_views(dataset: AnnotationDataset, splits: Splits) -> tuple[list[ViewRef], dict[str, str]]:
    """One ViewRef per (object, view) of the training and validation objects, with the instructions
    that may be trained on, and the object -> "train" / "val" assignment."""
    allowed = set(splits.train_objects) | set(splits.val_objects)
    held_texts = set(splits.novel_instructions)
    groups: dict[tuple[str, int], list[AnnotationItem]] = defaultdict(list)
    for item in dataset:
        if item.object_id in allowed and item.instruction not in held_texts:
            groups[(item.object_id, item.view)].append(item)
    refs = [ViewRef(obj, items[0].category, [i.instruction for i in items], _loader(items))
            for (obj, _), items in sorted(groups.items())]
    assignment = {o: "train" for o in splits.train_objects} | {o: "val" for o in splits.val_objects}
    return refs, assignment


def _loader(items: list[AnnotationItem]):
    def load() -> ObjectView:
        first = items[0]
        return ObjectView(first.rgb(), first.mask(), {i.instruction: i.affordance() for i in items},
                          first.object_id, first.category)
    return load


def write_heldout(dataset: AnnotationDataset, splits: Splits, out: str | os.PathLike, views_per_item: int = 4,
                  seed: int = 0) -> dict[str, int]:
    """Write the evaluation splits as a mask dataset (images/, masks/, annotations.jsonl with `split`),
    the layout `uad-lite eval --dataset mask:OUT` reads. Returns the item count per split."""
    out = Path(out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    (out / "masks").mkdir(parents=True, exist_ok=True)
    rng = random.Random(seed)
    chosen: dict[tuple[str, str], list[AnnotationItem]] = defaultdict(list)
    for item in dataset:
        split = splits.of(item)
        if split is not None and item.part is not None:
            chosen[(split, item.object_id + "\0" + item.instruction)].append(item)
    rows, counts = [], defaultdict(int)
    for (split, _), items in sorted(chosen.items()):
        for item in rng.sample(items, min(views_per_item, len(items))):
            mask = item.target_mask()
            if mask is None or not mask.any() or mask.all():
                continue  # the part is hidden (or fills the view) here: no defined AUC
            stem = f"{item.slug}_v{item.view:02d}"
            if not (out / "images" / f"{stem}.png").exists():
                Image.fromarray(item.rgb()).save(out / "images" / f"{stem}.png")
            mask_name = f"{stem}_i{item.instruction_index:02d}.png"
            Image.fromarray(mask.astype(np.uint8) * 255).save(out / "masks" / mask_name)
            rows.append({"image": f"images/{stem}.png", "mask": f"masks/{mask_name}", "instruction": item.instruction,
                         "split": split, "object": item.object_id, "category": item.category, "part": item.part})
            counts[split] += 1
    write_atomic(out / "annotations.jsonl", "".join(json.dumps(r) + "\n" for r in rows))
    return dict(counts)


def hold_out_phrasings(tasks: dict[str, dict[str, list[str]]], config: SplitConfig) -> list[str]:
    """Phrasings held out of training (the novel-instruction split of a room dataset): a share
    `config.novel_instruction` of the rewordings, never a task's first phrasing (its template) and never
    so many that a task keeps fewer than two."""
    rng = random.Random(config.seed)
    candidates = sorted({t for parts in tasks.values() for texts in parts.values() if len(texts) > 2 for t in texts[1:]})
    rng.shuffle(candidates)
    target = round(config.novel_instruction * len(candidates))
    held: set[str] = set()
    for text in candidates:
        if len(held) >= target:
            break
        if all(len(set(ts) - held - {text}) >= 2 for parts in tasks.values() for ts in parts.values() if text in ts):
            held.add(text)
    return sorted(held)


def write_room_heldout(rooms, splits: Splits, out: str | os.PathLike, per_split: int = 240, seed: int = 0) -> dict[str, int]:
    """The rendered evaluation splits of a room dataset as a mask dataset (`uad-lite eval --dataset mask:OUT`).

    ``train``: views of validation rooms (never trained on), their parts asked with training phrasings;
    ``novel_instruction``: the same views asked with held-out phrasings; ``novel_instance`` and
    ``novel_category``: views of held-out rooms, asked about the held-out object's parts. Ground truth is
    the part's exact mask; parts smaller than the dataset's `min_pixels` are not asked. The same dataset,
    splits and `seed` give the same set in every process (no draw depends on set order).
    """
    out = Path(out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    (out / "masks").mkdir(parents=True, exist_ok=True)
    rng = random.Random(seed)
    held = set(splits.novel_instructions)
    min_pixels = rooms.meta["config"]["min_pixels"]
    candidates: dict[str, list[tuple[int, tuple[str, str], str]]] = defaultdict(list)
    for index, row in enumerate(rooms.views):
        if row["group"] not in ("val", "heldout"):
            continue
        ids = {o for o, _ in row["pieces"]}
        for category, part in sorted({(rooms.objects[o]["category"], p) for o, p in row["pieces"]}):
            texts = rooms.tasks.get(category, {}).get(part, [])
            if not texts:
                continue
            if row["group"] == "val":
                trained = [t for t in texts if t not in held]
                candidates["train"].append((index, (category, part), rng.choice(trained)))
                novel = [t for t in texts if t in held]
                if novel:
                    candidates["novel_instruction"].append((index, (category, part), rng.choice(novel)))
            else:
                splits_here = {rooms.objects[o]["split"] for o in ids if rooms.objects[o]["category"] == category}
                for split in sorted(splits_here - {"train"}):
                    candidates[split].append((index, (category, part), rng.choice([t for t in texts if t not in held] or texts)))
    rows, counts = [], defaultdict(int)
    for split in SPLITS:
        items = candidates.get(split, [])
        rng.shuffle(items)
        for index, (category, part), text in items:
            if counts[split] >= per_split:
                break
            rgb, label, row = rooms.load(index)
            mask = rooms.part_masks(label, row).get((category, part))
            if mask is None or mask.sum() < min_pixels or mask.all():
                continue
            stem = Path(row["rgb"]).stem
            if not (out / "images" / f"{stem}.png").exists():
                Image.fromarray(rgb).save(out / "images" / f"{stem}.png")
            mask_name = f"{stem}_{category.replace(' ', '_')}_{part}.png"
            Image.fromarray(mask.astype(np.uint8) * 255).save(out / "masks" / mask_name)
            rows.append({"image": f"images/{stem}.png", "mask": f"masks/{mask_name}", "instruction": text,
                         "split": split, "category": category, "part": part})
            counts[split] += 1
    rows.sort(key=lambda r: r["image"])     # rows of one image next to each other share its backbone pass
    write_atomic(out / "annotations.jsonl", "".join(json.dumps(r) + "\n" for r in rows))
    return dict(counts)
