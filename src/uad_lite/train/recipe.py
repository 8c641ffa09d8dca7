"""The whole training run: splits, feature cache, head training, held-out evaluation set.

``uad-lite train --data DIR --out CKPT`` calls :func:`run` for an annotation folder and :func:`run_rooms`
for a room dataset (``uad-lite annotate rooms``). Files it writes beside the checkpoint:
``CKPT.splits.json`` (the held-out objects, categories and instructions), ``CKPT.features/`` (the
feature cache), ``CKPT.loss.png`` (loss curves) and ``CKPT.heldout/`` (the rendered evaluation splits
as a mask dataset, for ``uad-lite eval --dataset mask:CKPT.heldout``).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from ..annotate.dataset import AnnotationDataset
from ..errors import ConfigError
from .cache import CACHE_VERSION, FeatureCache, build_cache, build_room_cache
from .data import Splits, hold_out_phrasings, make_splits, training_views, write_heldout, write_room_heldout
from .trainer import TrainConfig, init_distributed, train


def companion(out: Path, suffix: str) -> Path:
    return out.with_name(out.name + suffix)


def feature_extractors(config: TrainConfig, backbone=None, text_encoder=None):
    """(extract(rgb) -> C x rows x cols features, embed(texts) -> N x D, C) for the config's model.

    Given no modules, the default bundle's onnxruntime graphs are used when they are that backbone and
    text encoder with that preprocessing (the features the runtime will see, ~30 % faster than torch);
    otherwise the torch modules are loaded from ``config.model`` (or taken as given)."""
    if backbone is None and text_encoder is None:
        runtime = _matching_bundle(config)
        if runtime is not None:
            return (lambda rgb: runtime.features(rgb).features[0]), runtime.embed, runtime.bundle.manifest["backbone"]["dim"]
    from ..nn.backbones import load_backbone
    from ..nn.text import load_text_encoder

    backbone = backbone or load_backbone(**config.model.backbone)
    text = text_encoder or load_text_encoder(**config.model.text_encoder)
    preprocess = config.model.preprocess

    @torch.no_grad()
    def extract(rgb: np.ndarray) -> np.ndarray:
        return backbone(torch.from_numpy(preprocess(rgb)))[0].numpy()

    return extract, (lambda texts: np.asarray(text.encode(texts))), backbone.dim


def _matching_bundle(config: TrainConfig):
    """The default bundle's model if it runs exactly ``config.model``'s backbone, text encoder and preprocessing."""
    from ..errors import UADError
    from ..preprocess import Preprocess
    from ..runtime import load

    try:
        model = load()
    except UADError:
        return None
    manifest = model.bundle.manifest
    wanted = config.model
    same = (manifest["backbone"].get("provenance", {}).get("backbone") == wanted.backbone.get("name")
            and manifest["backbone"].get("provenance", {}).get("source") == wanted.backbone.get("source")
            and manifest["backbone"].get("layer") == wanted.backbone.get("layer")
            and manifest["text_encoder"].get("name") == wanted.text_encoder.get("name")
            and Preprocess.from_dict(manifest["preprocess"]) == wanted.preprocess and "path" not in wanted.backbone)
    return model if same else None


def is_room_dataset(data: str | os.PathLike) -> bool:
    from ..annotate.room_dataset import FORMAT

    meta = Path(data) / "meta.json"
    try:
        return meta.is_file() and json.loads(meta.read_text()).get("format") == FORMAT
    except (OSError, ValueError):
        return False


def room_cache(rooms, config: TrainConfig, folder: Path, backbone=None, text_encoder=None) -> FeatureCache:
    """The feature cache of a room dataset (built, or resumed, or read as it is when complete)."""
    model = config.model.to_dict()
    fingerprint = {"features": {k: model[k] for k in ("backbone", "text_encoder", "preprocess")},  # not the head
                   "data": str(rooms.folder.resolve()), "views": len(rooms)}
    if (folder / "meta.json").exists():
        done = FeatureCache(folder)
        if done.complete and done.meta.get("fingerprint") == json.loads(json.dumps(fingerprint)) \
                and done.meta.get("version") == CACHE_VERSION:
            return done
    extract, embed, dim = feature_extractors(config, backbone, text_encoder)
    grid = config.model.preprocess.grid(*rooms.meta["config"]["size"])
    return build_room_cache(folder, rooms, extract, embed, grid, dim, config.cache, fingerprint)


def run_rooms(data: str | os.PathLike, out: str | os.PathLike, config: TrainConfig, resume: bool = False,
              cache_dir: str | os.PathLike | None = None, log=print, backbone=None, text_encoder=None):
    """Train a head on a room dataset: its feature cache (one scene per view), then the epochs, then the
    rendered held-out evaluation set. Held-out phrasings (``config.splits.novel_instruction``) and the
    groups trained on (``config.train_groups``) make the difference between the shipped model and the
    held-out study; both can share one cache (`cache_dir`)."""
    from ..annotate.room_dataset import RoomDataset

    out = Path(out)
    rooms = RoomDataset(data)
    if not rooms.complete or not len(rooms):
        raise ConfigError(f"{data}: the room dataset is unfinished ({rooms.meta['done']} of {rooms.meta['rooms']} "
                          "rooms); rerun `uad-lite annotate rooms` to finish it")
    split_path = companion(out, ".splits.json")
    if resume and split_path.exists():
        splits = Splits.load(split_path)
    else:
        splits = Splits(sorted(o for o, m in rooms.objects.items() if m["split"] == "train"), [],
                        sorted(o for o, m in rooms.objects.items() if m["split"] == "novel_instance"),
                        sorted({m["category"] for m in rooms.objects.values() if m["split"] == "novel_category"}),
                        hold_out_phrasings(rooms.tasks, config.splits))
        split_path.parent.mkdir(parents=True, exist_ok=True)
        splits.save(split_path)
    groups = {r["group"] for r in rooms.views}
    log(f"{len(rooms)} views of {rooms.meta['rooms']} rooms ({len(rooms.objects)} objects); training on groups "
        f"{', '.join(config.train_groups)}; held out: {len(splits.novel_instance_objects)} instances, "
        f"{len(splits.novel_categories)} categories, {len(splits.novel_instructions)} phrasings")
    if not set(config.train_groups) & groups:
        raise ConfigError(f"{data} has no views of the groups {', '.join(config.train_groups)}")
    cache = room_cache(rooms, config, Path(cache_dir) if cache_dir else companion(out, ".features"), backbone,
                       text_encoder)
    meta = {"data": {"path": str(Path(data).resolve()), "kind": "rooms", "views": len(rooms),
                     "rooms": rooms.meta["rooms"], "objects": len(rooms.objects),
                     "categories": len({m["category"] for m in rooms.objects.values()}), "scenes": cache.meta["scenes"]},
            "splits": asdict(splits)}
    checkpoint = train(cache, config, out, resume=resume, meta=meta, log=log, exclude=set(splits.novel_instructions))
    counts = write_room_heldout(rooms, splits, companion(out, ".heldout"), seed=config.seed)
    log(f"held-out evaluation set written to {companion(out, '.heldout')}: {counts}")
    return checkpoint


def run(data: str | os.PathLike, out: str | os.PathLike, config: TrainConfig, resume: bool = False,
        cache_dir: str | os.PathLike | None = None, log=print,
        backbone=None, text_encoder=None):
    """Train a head on an annotation folder (or, for a room dataset, :func:`run_rooms`). `backbone` and
    `text_encoder` replace the modules the config names (for custom or test models); by default they are
    loaded from ``config.model``."""
    if is_room_dataset(data):
        return run_rooms(data, out, config, resume, cache_dir, log, backbone, text_encoder)
    out = Path(out)
    ddp = init_distributed()
    dataset = AnnotationDataset(data)
    if len(dataset) == 0:
        raise ConfigError(f"{data} holds no finished objects")
    split_path = companion(out, ".splits.json")
    if resume and split_path.exists():
        splits = Splits.load(split_path)
    else:
        splits = make_splits(dataset, config.splits)
        if ddp.main:
            split_path.parent.mkdir(parents=True, exist_ok=True)
            splits.save(split_path)
    views, assignment = training_views(dataset, splits)
    log(f"{dataset}; training on {len(splits.train_objects)} objects ({len(views)} views), validating on "
        f"{len(splits.val_objects)}; held out: {len(splits.novel_instance_objects)} instances, "
        f"{len(splits.novel_categories)} categories, {len(splits.novel_instructions)} instructions")
    preprocess = config.model.preprocess
    grid = preprocess.grid(*config.cache.canvas)
    fingerprint = {"model": config.model.to_dict(), "data": str(Path(data).resolve()), "items": len(dataset),
                   "splits": hashlib.sha256(json.dumps(asdict(splits), sort_keys=True).encode()).hexdigest()}
    folder = Path(cache_dir) if cache_dir else companion(out, ".features")
    if ddp.main:
        extract, embed, dim = feature_extractors(config, backbone, text_encoder)
        cache = build_cache(folder, views, assignment, extract, embed, grid, dim, config.cache, fingerprint)
    if ddp.world > 1:
        torch.distributed.barrier()
    cache = FeatureCache(folder)
    meta = {"data": {"path": str(Path(data).resolve()), "objects": len(dataset.objects()),
                     "categories": len(dataset.categories()), "instructions": len(dataset.instructions()),
                     "items": len(dataset), "scenes": cache.meta["scenes"]},
            "splits": asdict(splits)}
    checkpoint = train(cache, config, out, resume=resume, meta=meta, log=log)
    if ddp.main:
        counts = write_heldout(dataset, splits, companion(out, ".heldout"), seed=config.seed)
        log(f"held-out evaluation set written to {companion(out, '.heldout')}: {counts}")
    return checkpoint
