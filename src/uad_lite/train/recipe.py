"""The whole training run: splits, feature cache, head training, held-out evaluation set.

``uad-lite train --data DIR --out CKPT`` calls :func:`run`. Files it writes beside the checkpoint:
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
from .cache import FeatureCache, build_cache
from .data import Splits, make_splits, training_views, write_heldout
from .trainer import TrainConfig, init_distributed, train


def companion(out: Path, suffix: str) -> Path:
    return out.with_name(out.name + suffix)


def run(data: str | os.PathLike, out: str | os.PathLike, config: TrainConfig, resume: bool = False,
        cache_dir: str | os.PathLike | None = None, log=print,
        backbone=None, text_encoder=None):
    """Train a head on an annotation folder. `backbone` and `text_encoder` replace the modules the config
    names (for custom or test models); by default they are loaded from ``config.model``."""
    from ..nn.backbones import load_backbone
    from ..nn.text import load_text_encoder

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
        backbone = backbone or load_backbone(**config.model.backbone)
        text = text_encoder or load_text_encoder(**config.model.text_encoder)

        @torch.no_grad()
        def extract(rgb: np.ndarray) -> np.ndarray:
            return backbone(torch.from_numpy(preprocess(rgb)))[0].numpy()

        cache = build_cache(folder, views, assignment, extract, lambda t: np.asarray(text.encode(t)), grid,
                            backbone.dim, config.cache, fingerprint)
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
