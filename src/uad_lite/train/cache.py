"""The feature cache: synthesised scenes' backbone features, computed once, stored as fp16 memmaps.

An epoch then reads features instead of running DINOv2. Layout of a cache folder:

``meta.json``       config, grid, counts, how many scenes are done (the resume point)
``features.f16``    (scenes, C, rows, cols) float16 backbone features
``targets.f16``     (scenes, slots, rows, cols) float16 processed targets, one per instruction slot
``slots.npy``       (scenes, slots) int32 index into ``instructions.json`` (-1: empty slot)
``embeddings.npy``  (instructions, D) float32 text embeddings
``scenes.jsonl``    per scene: the objects it shows (the first is the anchor) and its split
``preview.png``     a contact sheet of the first scenes with their first target, to look at

Building is resumable: scenes are written in order and ``meta.json``'s ``done`` is advanced (atomically)
only after their rows are flushed, so a killed build continues where it stopped.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..atomic import atomic_path, write_atomic, write_json
from ..errors import ConfigError
from .composite import Backgrounds, ObjectView, SceneComposer
from .targets import process_targets

CACHE_VERSION = 1


@dataclass
class CacheConfig:
    """How scenes are synthesised (see :mod:`uad_lite.train.composite`)."""

    scenes_per_view: float = 2.0          # scenes anchored on each training view (fractional: sampled)
    canvas: tuple[int, int] = (336, 448)  # (height, width), 4:3 like most cameras
    objects: tuple[int, int] = (1, 4)     # objects per scene, inclusive range
    scale: tuple[float, float] = (0.3, 0.9)
    augment: bool = True                  # False: one object per scene as rendered (the ablation baseline)
    negatives: int = 1                    # instructions of absent objects per scene (all-zero targets)
    slots: int = 8                        # instruction slots per scene
    threshold: float = 0.5
    blur_kernel: int = 3
    blur_sigma: float = 1.0
    seed: int = 0

    @classmethod
    def from_dict(cls, d: dict) -> "CacheConfig":
        d = dict(d)
        for key in ("canvas", "objects", "scale"):
            if key in d:
                d[key] = tuple(d[key])
        try:
            return cls(**d)
        except TypeError as e:
            raise ConfigError(f"bad cache config: {e}") from None


@dataclass
class ViewRef:
    """A training view the cache can load: which object it shows and how to read it."""

    object_id: str
    category: str
    instructions: list[str]
    load: Callable[[], ObjectView]


class FeatureCache:
    """Read side of a built cache."""

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)
        self.meta = json.loads((self.folder / "meta.json").read_text())
        n, slots = self.meta["scenes"], self.meta["config"]["slots"]
        (rows, cols), dim = self.meta["grid"], self.meta["dim"]
        self.features = np.memmap(self.folder / "features.f16", np.float16, "r", shape=(n, dim, rows, cols))
        self.targets = np.memmap(self.folder / "targets.f16", np.float16, "r", shape=(n, slots, rows, cols))
        self.slots = np.load(self.folder / "slots.npy")
        self.embeddings = np.load(self.folder / "embeddings.npy")
        self.instructions = json.loads((self.folder / "instructions.json").read_text())
        self.scenes = [json.loads(line) for line in (self.folder / "scenes.jsonl").read_text().splitlines()]

    @property
    def complete(self) -> bool:
        return self.meta["done"] == self.meta["scenes"]

    def split(self, name: str) -> np.ndarray:
        """Indices of the scenes of one split ("train" or "val")."""
        return np.array([i for i, s in enumerate(self.scenes) if s["split"] == name], np.int64)


def build_cache(folder: str | os.PathLike, views: Sequence[ViewRef], splits: dict[str, str],
                extract: Callable[[np.ndarray], np.ndarray], embed: Callable[[list[str]], np.ndarray],
                grid: tuple[int, int], dim: int, config: CacheConfig = CacheConfig(), fingerprint: dict | None = None,
                backgrounds: Backgrounds | None = None, progress: bool = True) -> FeatureCache:
    """Synthesise scenes from `views` and cache their features and targets (resuming a partial build).

    `splits` maps object id -> "train" or "val"; scenes mix objects of one split only. `extract(rgb)`
    returns the backbone features (C, rows, cols) of a canvas; `embed(texts)` the text embeddings.
    `fingerprint` (model and data identity) must match a partial cache to resume it.
    """
    from tqdm import tqdm

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(config.seed)
    plan = _plan(views, splits, config, rng)
    instructions = sorted({k for v in views for k in v.instructions})
    index = {k: i for i, k in enumerate(instructions)}
    n, slots = len(plan), config.slots
    rows, cols = grid
    meta_path = folder / "meta.json"
    identity = {"version": CACHE_VERSION, "config": asdict(config), "grid": list(grid), "dim": dim,
                "scenes": n, "fingerprint": fingerprint or {}}
    if meta_path.exists():
        meta = json.loads(meta_path.read_text())
        if {k: meta.get(k) for k in identity} != json.loads(json.dumps(identity)):
            raise ConfigError(f"{folder} holds a feature cache built with other settings; use another folder")
        done = meta["done"]
    else:
        done = 0
        np.save(folder / "embeddings.npy", np.asarray(embed(instructions), np.float32))
        write_json(folder / "instructions.json", instructions)
        (folder / "scenes.jsonl").write_text("")
        write_json(meta_path, {**identity, "done": 0})
    feats = np.memmap(folder / "features.f16", np.float16, "r+" if done else "w+", shape=(n, dim, rows, cols))
    targets = np.memmap(folder / "targets.f16", np.float16, "r+" if done else "w+", shape=(n, slots, rows, cols))
    slot_path = folder / "slots.npy"
    slot_index = np.load(slot_path) if done else np.full((n, slots), -1, np.int32)
    scenes_log = (folder / "scenes.jsonl").read_text().splitlines()[:done]
    composer = SceneComposer(backgrounds or Backgrounds(), config.canvas, config.scale, config.augment)
    previews = []
    bar = tqdm(total=n, initial=done, desc="feature cache", unit="scene", disable=not progress)
    for i in range(done, n):
        item = plan[i]
        scene_rng = np.random.default_rng([config.seed, i])
        members = [views[j].load() for j in item["views"]]
        negatives = _negatives(members, instructions, config.negatives, scene_rng)
        scene = composer.compose(members, scene_rng, negatives)
        scene_rgb, scene_targets = scene.rgb, scene.targets
        chosen = _choose_slots(scene_targets, members[0], slots, scene_rng)
        feats[i] = extract(scene_rgb).astype(np.float16)
        if chosen:
            processed = process_targets(np.stack([scene_targets[k] for k in chosen]), grid, config.threshold,
                                        config.blur_kernel, config.blur_sigma)
            targets[i, :len(chosen)] = processed.astype(np.float16)
            slot_index[i, :len(chosen)] = [index[k] for k in chosen]
        scenes_log.append(json.dumps({"objects": [views[j].object_id for j in item["views"]],
                                      "split": item["split"]}))
        if len(previews) < 12 and chosen:
            previews.append((scene_rgb, scene_targets[chosen[0]], chosen[0]))
        if (i + 1) % 32 == 0 or i + 1 == n:
            feats.flush()
            targets.flush()
            with atomic_path(slot_path) as tmp, open(tmp, "wb") as f:
                np.save(f, slot_index)
            write_atomic(folder / "scenes.jsonl", "\n".join(scenes_log) + "\n")
            write_json(meta_path, {**identity, "done": i + 1})
        bar.update(1)
    bar.close()
    if previews:
        _preview_sheet(previews, folder / "preview.png")
    return FeatureCache(folder)


def _plan(views: Sequence[ViewRef], splits: dict[str, str], config: CacheConfig, rng) -> list[dict]:
    """Which views make each scene: every view anchors `scenes_per_view` scenes (fraction sampled)."""
    by_split: dict[str, list[int]] = {}
    for j, v in enumerate(views):
        by_split.setdefault(splits[v.object_id], []).append(j)
    plan = []
    for j, v in enumerate(views):
        split = splits[v.object_id]
        whole, frac = divmod(config.scenes_per_view, 1.0)
        count = int(whole) + int(rng.random() < frac)
        pool = [k for k in by_split[split] if views[k].object_id != v.object_id]
        for _ in range(count):
            extra = int(rng.integers(config.objects[0], config.objects[1] + 1)) - 1 if pool and config.augment else 0
            others = list(rng.choice(pool, size=min(extra, len(pool)), replace=False)) if extra else []
            plan.append({"views": [j, *map(int, others)], "split": split})
    order = rng.permutation(len(plan))
    return [plan[k] for k in order]


def _negatives(members: list[ObjectView], instructions: list[str], count: int, rng) -> list[str]:
    present = {k for m in members for k in m.maps}
    categories = {m.category for m in members}
    pool = [k for k in instructions if k not in present and not any(c and c in k for c in categories)]
    if not pool or count <= 0:
        return []
    return list(rng.choice(pool, size=min(count, len(pool)), replace=False))


def _choose_slots(targets: dict[str, np.ndarray], anchor: ObjectView, slots: int, rng) -> list[str]:
    """The anchor's instructions first, then the others' and the negatives, up to `slots`."""
    first = [k for k in anchor.maps if k in targets]
    rest = [k for k in targets if k not in first]
    rng.shuffle(first)
    rng.shuffle(rest)
    return (first + rest)[:slots]


def _preview_sheet(previews, path: Path) -> None:
    from ..maps import heat_overlay

    from PIL import Image, ImageDraw

    tiles = []
    for rgb, target, text in previews:
        im = heat_overlay(rgb, target)
        ImageDraw.Draw(im).text((4, 4), text[:60], fill=(255, 255, 255))
        tiles.append(im.resize((224, 168)))
    cols = 4
    rows = (len(tiles) + cols - 1) // cols
    sheet = Image.new("RGB", (cols * 224, rows * 168), (0, 0, 0))
    for k, tile in enumerate(tiles):
        sheet.paste(tile, ((k % cols) * 224, (k // cols) * 168))
    sheet.save(path)
