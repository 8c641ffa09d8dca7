"""Room datasets: staged rooms of objects (:mod:`.rooms`), each rendered from several viewpoints.

``uad-lite annotate rooms --source procedural --out DATA/rooms`` writes::

    OUT/meta.json            settings, objects (category, split, parts), tasks (category -> part -> phrasings),
                             rooms planned and rooms done (the resume point)
    OUT/views/RRRRR_VV.png   RGB
    OUT/labels/RRRRR_VV.png  16-bit labels: 0 the room itself, k + 1 the view's k-th piece
    OUT/views.jsonl          one row per view: files, room, group, support, pieces [[object, part], ...], camera

Objects get an evaluation split before any room is planned (held-out categories and instances), and
each room a group: ``train`` rooms show training objects only, ``heldout`` rooms are built around a
held-out object, ``val`` rooms show training objects but are never trained on. The shipped model trains
on ``train`` and ``heldout``; the held-out study trains on ``train`` alone. Rooms are written in order and
the resume point advances (atomically) only after their files are on disk.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image

from ..atomic import write_atomic, write_json
from ..errors import AssetError, ConfigError
from .assets import Asset
from .rooms import CLOSE_UP_SPAN, PLACEMENT, RoomObject, RoomRenderer, load_pieces, sample_camera, small_objects, stage

FORMAT = "uad-lite-rooms"
FORMAT_VERSION = 1
GROUPS = ("train", "heldout", "val")


@dataclass
class RoomConfig:
    rooms: int = 700
    views: int = 6                          # per room: one overview, every third a close-up of a small object, the rest aimed at one
    objects: tuple[int, int] = (3, 9)       # objects per room, inclusive
    size: tuple[int, int] = (336, 448)      # (height, width) of a view
    heldout_rooms: float = 0.12             # share of rooms built around a held-out object
    val_rooms: float = 0.06                 # share of rooms of training objects kept for validation
    novel_categories: float = 0.15          # share of categories held out from the study
    novel_instances: float = 0.15           # share of the other categories' objects held out
    min_pixels: int = 80                    # a part smaller than this in a view is not asked about there
    seed: int = 0


def assign_splits(assets: list[Asset], config: RoomConfig, askable: set[str] | None = None) -> dict[str, str]:
    """object id -> train | novel_instance | novel_category, seeded. Only categories with several objects
    (and, given `askable`, a part some instruction asks for) are held out; zero shares hold out nothing."""
    rng = np.random.default_rng([config.seed, 17])
    by_category: dict[str, list[str]] = {}
    for a in assets:
        by_category.setdefault(a.category, []).append(a.id)
    candidates = sorted(c for c, ids in by_category.items() if len(ids) > 1 and (askable is None or c in askable))
    count = min(len(candidates) - 1, max(1, round(config.novel_categories * len(by_category)))) \
        if len(candidates) > 1 and config.novel_categories > 0 else 0
    novel = set(rng.choice(candidates, size=count, replace=False).tolist()) if count else set()
    splits = {}
    for category, ids in sorted(by_category.items()):
        ids = sorted(ids)
        held = set()
        if category not in novel and len(ids) > 2 and config.novel_instances > 0:
            held = set(rng.choice(ids, size=max(1, round(config.novel_instances * len(ids))), replace=False).tolist())
        for i in ids:
            splits[i] = "novel_category" if category in novel else "novel_instance" if i in held else "train"
    return splits


def plan_rooms(assets: list[Asset], splits: dict[str, str], config: RoomConfig) -> list[dict]:
    """Each room's group and objects: categories drawn evenly, so rare and common ones come up alike.
    Room r's plan depends on r alone, so a dataset grows by asking for more rooms."""
    train_by_cat: dict[str, list[str]] = {}
    held = [a.id for a in assets if splits[a.id] != "train"]
    category = {a.id: a.category for a in assets}
    for a in assets:
        if splits[a.id] == "train":
            train_by_cat.setdefault(a.category, []).append(a.id)
    cats = sorted(train_by_cat)
    if not cats:
        raise ConfigError("no training objects to stage")
    plans = []
    for r in range(config.rooms):
        rng = np.random.default_rng([config.seed, 23, r])
        roll = rng.random()
        group = "heldout" if roll < config.heldout_rooms and held else "val" if roll < config.heldout_rooms + config.val_rooms else "train"
        n = int(rng.integers(config.objects[0], config.objects[1] + 1))
        chosen = [str(rng.choice(held))] if group == "heldout" else []
        wall_items = 0
        while len(chosen) < n:
            c = cats[rng.integers(len(cats))]
            if PLACEMENT.get(c) == "wall":
                if wall_items >= 2:
                    continue
                wall_items += 1
            pick = str(rng.choice(train_by_cat[c]))
            if pick not in chosen:
                chosen.append(pick)
        plans.append({"room": r, "group": group, "objects": chosen,
                      "anchor": chosen[0] if group == "heldout" else None, "categories": [category[o] for o in chosen]})
    return plans


class RoomDataset:
    """Read side of a room dataset."""

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)
        meta_path = self.folder / "meta.json"
        if not meta_path.is_file():
            raise ConfigError(f"{self.folder} is not a room dataset (no meta.json)")
        self.meta = json.loads(meta_path.read_text())
        if self.meta.get("format") != FORMAT:
            raise ConfigError(f"{meta_path} is not a {FORMAT} manifest")
        path = self.folder / "views.jsonl"
        self.views = [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []

    @property
    def complete(self) -> bool:
        return self.meta["done"] == self.meta["rooms"]

    @property
    def objects(self) -> dict[str, dict]:
        return self.meta["objects"]

    @property
    def tasks(self) -> dict[str, dict[str, list[str]]]:
        return self.meta["tasks"]

    def __len__(self) -> int:
        return len(self.views)

    def load(self, index: int) -> tuple[np.ndarray, np.ndarray, dict]:
        """(rgb H x W x 3 uint8, label H x W int32 with -1 for the room, the view's row)."""
        row = self.views[index]
        with Image.open(self.folder / row["rgb"]) as im:
            rgb = np.asarray(im.convert("RGB"))
        with Image.open(self.folder / row["label"]) as im:
            label = np.asarray(im, np.int32) - 1
        return rgb, label, row

    def part_masks(self, label: np.ndarray, row: dict) -> dict[tuple[str, str], np.ndarray]:
        """(category, part) -> mask of every piece of that part on any object of that category."""
        out: dict[tuple[str, str], np.ndarray] = {}
        for k in np.unique(label):
            if k < 0:
                continue
            obj, part = row["pieces"][k]
            key = (self.objects[obj]["category"], part)
            hit = label == k
            out[key] = out[key] | hit if key in out else hit
        return out


def build_rooms(out: str | os.PathLike, assets: list[Asset], provider, config: RoomConfig = RoomConfig(),
                surfaces: list[np.ndarray] | None = None, progress: bool = True, log=print) -> RoomDataset:
    """Render a room dataset (resuming a partial one). `provider` names each part's task phrasings
    (``provider.instructions(category, part)``: the ``parts`` provider does)."""
    from tqdm import tqdm

    if not hasattr(provider, "instructions"):
        raise ConfigError(f"rooms need a provider that phrases each part's task (the `parts` provider); "
                          f"{getattr(provider, 'name', provider)!r} does not")
    if not assets:
        raise ConfigError("no assets to stage")
    out = Path(out)
    (out / "views").mkdir(parents=True, exist_ok=True)
    (out / "labels").mkdir(parents=True, exist_ok=True)
    by_id = {a.id: a for a in assets}
    if len(by_id) != len(assets):
        raise ConfigError("asset ids are not unique")
    splits: dict[str, str] = {}
    load = lru_cache(maxsize=4096)(lambda oid: load_pieces(by_id[oid], splits.get(oid, "train")))
    first = {}
    for a in assets:
        first.setdefault(a.category, a.id)
    askable = {c for c, oid in first.items() if any(provider.instructions(c, p) for p in load(oid).parts)}
    splits = assign_splits(assets, config, askable)
    load.cache_clear()
    plans = plan_rooms(assets, splits, config)
    settings = {k: v for k, v in json.loads(json.dumps(asdict(config))).items() if k != "rooms"}
    identity = {"format": FORMAT, "format_version": FORMAT_VERSION, "config": settings, "assets": sorted(by_id)}
    meta_path = out / "meta.json"
    rows: list[dict] = []
    if meta_path.exists():
        meta = json.loads(meta_path.read_text())
        if {k: meta.get(k) for k in identity} != identity:
            raise ConfigError(f"{out} holds rooms built with other settings or objects; use another folder")
        done = min(meta["done"], len(plans))
        meta["rooms"] = len(plans)          # more rooms than before extend the dataset
        rows = [json.loads(x) for x in (out / "views.jsonl").read_text().splitlines()]
        rows = [r for r in rows if r["room"] < done]
    else:
        meta = {**identity, "objects": {}, "tasks": {}, "rooms": len(plans), "done": 0, "seconds": 0.0}
        done = 0
    surfaces = surfaces or []
    clock = time.time()
    bar = tqdm(total=len(plans), initial=done, desc="rooms", unit="room", disable=not progress)
    for plan in plans[done:]:
        rng = np.random.default_rng([config.seed, 101, plan["room"]])
        objects: list[RoomObject] = []
        for oid in plan["objects"]:
            try:
                objects.append(load(oid))
            except AssetError as e:
                log(f"room {plan['room']}: skipping {oid}: {e}")
        for obj in objects:
            _record_object(meta, obj, provider)
        room = stage(objects, rng, surfaces)
        if room.placed:
            rows += _render_room(out, room, plan, config, rng)
        if (plan["room"] + 1) % 10 == 0 or plan["room"] + 1 == len(plans):
            meta["seconds"] = round(meta["seconds"] + time.time() - clock, 1)
            clock = time.time()
            _commit(out, meta, rows, plan["room"] + 1)
        bar.update(1)
    bar.close()
    return RoomDataset(out)


def _record_object(meta: dict, obj: RoomObject, provider) -> None:
    meta["objects"].setdefault(obj.id, {"category": obj.category, "split": obj.split, "parts": obj.parts})
    tasks = meta["tasks"].setdefault(obj.category, {})
    for part in obj.parts:
        if part not in tasks:
            tasks[part] = list(provider.instructions(obj.category, part))


def _render_room(out: Path, room, plan: dict, config: RoomConfig, rng) -> list[dict]:
    rows = []
    anchors = [i for i, p in enumerate(room.placed) if p.obj.id == plan["anchor"]] if plan["anchor"] else []
    small = small_objects(room)
    with RoomRenderer(room, config.size) as renderer:
        for v in range(config.views):
            if v == 0 and not anchors:
                eye, target, fovy = sample_camera(room, rng)
            elif v % 2 == 1 and anchors:
                eye, target, fovy = sample_camera(room, rng, anchors[0])
            elif v % 3 == 1 and small and not anchors:    # every third view a close-up of a small object, in turn
                eye, target, fovy = sample_camera(room, rng, small[(v // 3) % len(small)], CLOSE_UP_SPAN)
            else:
                eye, target, fovy = sample_camera(room, rng, int(rng.integers(len(room.placed))))
            view = renderer.render(eye, target, fovy)
            stem = f"{plan['room']:05d}_{v:02d}"
            Image.fromarray(view.rgb).save(out / "views" / f"{stem}.png", compress_level=1)
            Image.fromarray((view.label + 1).astype(np.uint16)).save(out / "labels" / f"{stem}.png", compress_level=1)
            pieces = [[room.placed[o].obj.id, part] for o, part in view.pieces]
            rows.append({"rgb": f"views/{stem}.png", "label": f"labels/{stem}.png", "room": plan["room"], "view": v,
                         "group": plan["group"], "support": room.support, "pieces": pieces, "camera": view.camera})
    return rows


def _commit(out: Path, meta: dict, rows: list[dict], done: int) -> None:
    """Publish the views of the first `done` rooms: the rows first, then the resume point."""
    write_atomic(out / "views.jsonl", "".join(json.dumps(r) + "\n" for r in rows))
    meta["done"] = done
    write_json(out / "meta.json", meta)
