"""The feature cache: synthesised scenes' backbone features, computed once, stored as fp16 memmaps.

An epoch then reads features instead of running DINOv2. Layout of a cache folder:

``meta.json``       config, grid, counts, how many scenes are done (the resume point)
``features.f16``    (scenes, C, rows, cols) float16 backbone features
``targets.f16``     (scenes, slots, rows, cols) float16 processed targets, one per instruction slot
``similarity.f16``  room caches: the same slots' targets as the paper makes them (see :func:`build_room_cache`)
``slots.npy``       (scenes, slots) int32 index into ``tasks.json`` (-1: empty slot)
``tasks.json``      per task (what a slot's target shows), the indices of its phrasings in ``instructions.json``;
                    training picks one of them for each slot, so one target is seen under every wording
``embeddings.npy``  (instructions, D) float32 text embeddings
``task_keys.json``  room caches: per task, its [category, part]
``scenes.jsonl``    per scene: the objects it shows (the first is the anchor) and its split (room caches: the
                    room's group, ``train``, ``heldout`` or ``val``, and ``shown``, the categories in view)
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
from .composite import Backgrounds, ObjectView, SceneComposer, photometric
from .targets import area_pool, process_targets

CACHE_VERSION = 3          # 2: slots index tasks, each with its phrasings; 3: room caches keep task keys and shown categories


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
    paste: float = 0.2                    # room caches: share of views whose room is swapped for a texture
    photometric: float = 0.5              # room caches: share of views given colour jitter, blur or JPEG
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
        soft = self.folder / "similarity.f16"
        self.similarity = np.memmap(soft, np.float16, "r", shape=(n, slots, rows, cols)) if soft.exists() else None
        self.slots = np.load(self.folder / "slots.npy")
        self.embeddings = np.load(self.folder / "embeddings.npy")
        self.instructions = json.loads((self.folder / "instructions.json").read_text())
        self.tasks = json.loads((self.folder / "tasks.json").read_text())
        keys = self.folder / "task_keys.json"
        self.task_keys = [tuple(k) for k in json.loads(keys.read_text())] if keys.exists() else None
        self.scenes = [json.loads(line) for line in (self.folder / "scenes.jsonl").read_text().splitlines()]

    @property
    def complete(self) -> bool:
        return self.meta["done"] == self.meta["scenes"]

    def split(self, *names: str) -> np.ndarray:
        """Indices of the scenes of the given splits ("train", "val"; room caches also "heldout")."""
        return np.array([i for i, s in enumerate(self.scenes) if s["split"] in names], np.int64)


class _CacheWriter:
    """The write side of a cache: memmaps, slot table, scene log; resumes a partial build of the same identity."""

    def __init__(self, folder: Path, n: int, grid: tuple[int, int], dim: int, config: CacheConfig, identity: dict,
                 instructions: list[str], tasks: list[list[int]], embed: Callable[[list[str]], np.ndarray],
                 similarity: bool = False, task_keys: list[tuple[str, str]] | None = None):
        self.folder, self.n, self.grid, self.config = folder, n, grid, config
        folder.mkdir(parents=True, exist_ok=True)
        self.identity = {**identity, "version": CACHE_VERSION, "config": asdict(config), "grid": list(grid),
                         "dim": dim, "scenes": n}
        meta_path = folder / "meta.json"
        if meta_path.exists():
            meta = json.loads(meta_path.read_text())
            if {k: meta.get(k) for k in self.identity} != json.loads(json.dumps(self.identity)):
                raise ConfigError(f"{folder} holds a feature cache built with other settings; use another folder")
            self.done = meta["done"]
        else:
            self.done = 0
            with atomic_path(folder / "embeddings.npy") as tmp, open(tmp, "wb") as f:
                np.save(f, np.asarray(embed(instructions), np.float32))
            write_json(folder / "instructions.json", instructions)
            write_json(folder / "tasks.json", tasks)
            if task_keys is not None:
                write_json(folder / "task_keys.json", [list(k) for k in task_keys])
            write_atomic(folder / "scenes.jsonl", "")
            write_json(meta_path, {**self.identity, "done": 0})
        mode = "r+" if self.done else "w+"
        rows, cols = grid
        self.features = np.memmap(folder / "features.f16", np.float16, mode, shape=(n, dim, rows, cols))
        self.targets = np.memmap(folder / "targets.f16", np.float16, mode, shape=(n, config.slots, rows, cols))
        self.similarity = (np.memmap(folder / "similarity.f16", np.float16, mode, shape=(n, config.slots, rows, cols))
                           if similarity else None)
        self.slot_path = folder / "slots.npy"
        self.slots = np.load(self.slot_path) if self.done else np.full((n, config.slots), -1, np.int32)
        self.log = (folder / "scenes.jsonl").read_text().splitlines()[:self.done]
        self.previews: list[tuple[np.ndarray, np.ndarray, str]] = []

    def put(self, i: int, features: np.ndarray, targets: np.ndarray, tasks: list[int], row: dict,
            preview: tuple[np.ndarray, np.ndarray, str] | None = None, similarity: np.ndarray | None = None) -> None:
        """Scene `i`: its features, processed targets (k, rows, cols) for k slots of these task indices."""
        self.features[i] = features.astype(np.float16)
        if len(tasks):
            self.targets[i, :len(tasks)] = targets.astype(np.float16)
            self.slots[i, :len(tasks)] = tasks
            if self.similarity is not None:
                self.similarity[i, :len(tasks)] = similarity.astype(np.float16)
        self.log.append(json.dumps(row))
        if preview is not None and len(self.previews) < 12:
            self.previews.append(preview)
        if (i + 1) % 32 == 0 or i + 1 == self.n:
            for array in (self.features, self.targets, self.similarity):
                if array is not None:
                    array.flush()
            with atomic_path(self.slot_path) as tmp, open(tmp, "wb") as f:
                np.save(f, self.slots)
            write_atomic(self.folder / "scenes.jsonl", "\n".join(self.log) + "\n")
            write_json(self.folder / "meta.json", {**self.identity, "done": i + 1})

    def close(self) -> FeatureCache:
        if self.previews:
            _preview_sheet(self.previews, self.folder / "preview.png")
        return FeatureCache(self.folder)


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

    rng = np.random.default_rng(config.seed)
    plan = _plan(views, splits, config, rng)
    instructions = sorted({k for v in views for k in v.instructions})
    index = {k: i for i, k in enumerate(instructions)}
    writer = _CacheWriter(Path(folder), len(plan), grid, dim, config, {"fingerprint": fingerprint or {}},
                          instructions, [[i] for i in range(len(instructions))], embed)
    composer = SceneComposer(backgrounds or Backgrounds(), config.canvas, config.scale, config.augment)
    bar = tqdm(total=len(plan), initial=writer.done, desc="feature cache", unit="scene", disable=not progress)
    for i in range(writer.done, len(plan)):
        item = plan[i]
        scene_rng = np.random.default_rng([config.seed, i])
        members = [views[j].load() for j in item["views"]]
        negatives = _negatives(members, instructions, config.negatives, scene_rng)
        scene = composer.compose(members, scene_rng, negatives)
        chosen = _choose_slots(scene.targets, members[0], config.slots, scene_rng)
        processed = (process_targets(np.stack([scene.targets[k] for k in chosen]), grid, config.threshold,
                                     config.blur_kernel, config.blur_sigma) if chosen else None)
        writer.put(i, extract(scene.rgb), processed, [index[k] for k in chosen],
                   {"objects": [views[j].object_id for j in item["views"]], "split": item["split"]},
                   (scene.rgb, scene.targets[chosen[0]], chosen[0]) if chosen else None)
        bar.update(1)
    bar.close()
    return writer.close()


def build_room_cache(folder: str | os.PathLike, rooms, extract: Callable[[np.ndarray], np.ndarray],
                     embed: Callable[[list[str]], np.ndarray], grid: tuple[int, int], dim: int,
                     config: CacheConfig = CacheConfig(), fingerprint: dict | None = None,
                     backgrounds: Backgrounds | None = None, progress: bool = True) -> FeatureCache:
    """Cache every view of a room dataset (:class:`uad_lite.annotate.room_dataset.RoomDataset`).

    Each view is one scene: its slots are the (category, part) tasks it shows (at least the dataset's
    `min_pixels`), then `negatives` tasks of categories it does not show (all-zero targets). A `paste`
    share of views has the room replaced by a texture background (objects pasted on it), half are
    mirrored, a `photometric` share gets a camera's look (colour jitter, blur, JPEG). Two targets are
    kept per slot, and training picks one (``TrainConfig.targets``): the part's mask, and the paper's kind
    of map, the cosine similarity of every patch of the object to the part's mean feature (<= 0.5 cut).
    """
    from tqdm import tqdm

    keys = sorted((c, p) for c, parts in rooms.tasks.items() for p, texts in parts.items() if texts)
    instructions = sorted({t for c, p in keys for t in rooms.tasks[c][p]})
    index = {t: i for i, t in enumerate(instructions)}
    task_of = {k: j for j, k in enumerate(keys)}
    tasks = [[index[t] for t in rooms.tasks[c][p]] for c, p in keys]
    writer = _CacheWriter(Path(folder), len(rooms), grid, dim, config, {"fingerprint": fingerprint or {}},
                          instructions, tasks, embed, similarity=True, task_keys=keys)
    backgrounds = backgrounds or Backgrounds()
    min_pixels = rooms.meta["config"]["min_pixels"]
    bar = tqdm(total=len(rooms), initial=writer.done, desc="feature cache", unit="view", disable=not progress)
    for i in range(writer.done, len(rooms)):
        rng = np.random.default_rng([config.seed, i])
        rgb, label, row = rooms.load(i)
        masks = {k: m for k, m in rooms.part_masks(label, row).items() if k in task_of}
        shown = {rooms.objects[row["pieces"][k][0]]["category"] for k in np.unique(label) if k >= 0}
        if rng.random() < config.paste:
            rgb = np.where((label < 0)[..., None], backgrounds.sample(rgb.shape[:2], rng), rgb).astype(np.uint8)
        if rng.random() < 0.5:
            rgb, label = rgb[:, ::-1].copy(), label[:, ::-1]
            masks = {k: m[:, ::-1] for k, m in masks.items()}
        if rng.random() < config.photometric:
            rgb = photometric(rgb, rng)
        present = [k for k, m in masks.items() if m.sum() >= min_pixels]
        rng.shuffle(present)
        absent = [k for k in keys if k[0] not in shown]
        negatives = [absent[j] for j in rng.choice(len(absent), min(config.negatives, len(absent)), replace=False)]
        chosen = present[:config.slots - len(negatives)] + negatives
        feats = extract(rgb)
        maps = np.stack([masks[k] if k in masks else np.zeros(label.shape, bool) for k in chosen]).astype(np.float32)
        processed = process_targets(maps, grid, config.threshold, config.blur_kernel, config.blur_sigma)
        similarity = _similarity_targets(feats, processed, label, row, chosen, rooms, grid)
        objects = list(dict.fromkeys(o for o, _ in row["pieces"]))
        writer.put(i, feats, processed, [task_of[k] for k in chosen], {"objects": objects, "split": row["group"],
                                                                         "view": row["rgb"], "shown": sorted(shown)},
                   (rgb, maps[0], rooms.tasks[chosen[0][0]][chosen[0][1]][0]) if present else None, similarity)
        bar.update(1)
    bar.close()
    return writer.close()


def _similarity_targets(feats: np.ndarray, masks: np.ndarray, label: np.ndarray, row: dict, chosen, rooms,
                        grid: tuple[int, int]) -> np.ndarray:
    """Per slot: cosine similarity of each patch of the part's category to the part's mean feature (over
    the patches the part covers at least half, or half its best coverage), <= 0.5 and other objects 0;
    empty slots stay 0."""
    unit = feats / (np.linalg.norm(feats, axis=0, keepdims=True) + 1e-6)
    out = np.zeros_like(masks)
    for s, (category, _) in enumerate(chosen):
        peak = float(masks[s].max())
        if peak <= 0:
            continue
        core = masks[s] >= min(0.5, peak / 2)   # a part narrower than a patch: its best-covered patches
        prototype = unit[:, core].mean(1)
        prototype /= np.linalg.norm(prototype) + 1e-6
        pieces = [k for k, (o, _) in enumerate(row["pieces"]) if rooms.objects[o]["category"] == category]
        area = area_pool(np.isin(label, pieces)[None], grid)[0] >= 0.5
        similarity = np.where(area, np.clip(np.einsum("c,chw->hw", prototype, unit), 0, 1), 0)
        out[s] = np.where(similarity > 0.5, similarity, 0)
    return out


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
