"""Evaluate the model and its baselines on a dataset, item by item, in one pass.

Each image is loaded and put through the backbone once; every method is scored on it under the same
protocol. Finished items go to the store at once, so a killed run resumes where it stopped.
"""

from __future__ import annotations

import hashlib
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from ..errors import MetricError
from ..image import load_image
from ..runtime import Model
from .baselines import MODEL, Scene
from .protocols import Protocol
from .store import MemoryStore

FIGURE_SIDE = 320  # figure panels are stored at most this large


@dataclass
class Evaluation:
    """What a run produced: one record per item, and the stored figure data of the drawn items."""

    dataset: object
    protocol: Protocol
    methods: list[str]
    records: list[dict]
    figures: list[tuple[dict, dict[str, np.ndarray]]]
    run: dict = field(default_factory=dict)

    @property
    def scored(self) -> list[dict]:
        return [r for r in self.records if "scores" in r]

    @property
    def skipped(self) -> list[dict]:
        return [r for r in self.records if "skipped" in r]


def run_signature(dataset, protocol: Protocol, model: Model | None, methods: list) -> dict:
    """What identifies a run: a report folder resumes only a run with the same signature."""
    signature = {"dataset": dataset.describe(), "protocol": protocol.name, "metrics": list(protocol.metrics),
                 "methods": [m.name for m in methods], "model": None}
    if model is not None:
        manifest = (model.bundle.path / "manifest.json").read_bytes()
        signature["model"] = {"name": model.bundle.name, "path": str(model.bundle.path.resolve()),
                              "manifest_sha256": hashlib.sha256(manifest).hexdigest(),
                              "precision": model.precision, "max_side": model.preprocess.max_side}
    return signature


def figure_indices(n_items: int, n_figures: int, seed: int = 0) -> set[int]:
    """Which items get a figure row: all of them, or a seeded sample of `n_figures`."""
    if n_figures >= n_items:
        return set(range(n_items))
    return {int(i) for i in np.random.default_rng(seed).choice(n_items, size=max(0, n_figures), replace=False)}


def _relative(path, root) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


def _thumbnail(values: np.ndarray, side: int = FIGURE_SIDE) -> np.ndarray:
    h, w = values.shape[:2]
    scale = min(1.0, side / max(h, w))
    if scale == 1.0:
        return values
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    if values.ndim == 3:
        return np.asarray(Image.fromarray(values).resize(size, Image.BILINEAR))
    return np.asarray(Image.fromarray(values.astype(np.float32), mode="F").resize(size, Image.BILINEAR))


def evaluate(dataset, protocol: Protocol, methods: list, model: Model | None = None, store=None,
             n_figures: int = 24, seed: int = 0, limit: int | None = None, progress: bool = True) -> Evaluation:
    """Score every method on every item of `dataset` (the first `limit` items when given).

    `store` (a :class:`~.store.ResultStore` to resume from and write to, default in memory) keeps each
    finished item; items already in it are not recomputed. An item whose ground truth no map could be
    scored against (an empty mask, a constant heatmap) is recorded as skipped, with the reason.
    """
    from tqdm import tqdm

    store = store if store is not None else MemoryStore()
    items = dataset.items[:limit] if limit else dataset.items
    drawn = figure_indices(len(items), n_figures, seed)
    preprocess = protocol.preprocess(model.preprocess) if model is not None else None
    scene = scene_image = image_shape = None

    def finished(index: int, item) -> bool:
        done = store.records.get(item.id)
        return done is not None and ("skipped" in done or index not in drawn or store.load_maps(index) is not None)

    bar = tqdm(items, desc=f"eval {dataset.kind}/{protocol.name}", unit="item", disable=not progress)
    for index, item in enumerate(bar):
        if finished(index, item):
            continue
        record = {"id": item.id, "split": item.split, "text": item.text, "image": _relative(item.image, dataset.root)}
        if scene_image != item.image:  # consecutive rows on one image share its features
            rgb = load_image(item.image)
            image_shape, scene_image = rgb.shape[:2], item.image
            scene = Scene(protocol.view_image(rgb), model, preprocess)
        target = protocol.view_target(dataset.load_target(item), image_shape)
        try:
            protocol.check_target(target)
        except MetricError as e:
            record["skipped"] = str(e)
            store.add(record)
            continue
        maps = {m.name: protocol.finish(m.predict(scene, item.text), target) for m in methods}
        record["scores"] = {name: protocol.score(pred, target) for name, pred in maps.items()}
        if MODEL in maps:  # what the model's values say: checked against its peak hit (calibration)
            record["model_max"] = float(maps[MODEL].max())
        if index in drawn:
            arrays = {"image": _thumbnail(scene.rgb), "target": _thumbnail(target.astype(np.float32))}
            arrays.update({f"map_{name}": _thumbnail(pred.astype(np.float32)) for name, pred in maps.items()})
            store.save_maps(index, arrays)
        if item.id not in store.records:
            store.add(record)
    bar.close()
    records = [store.records[i.id] for i in items]
    figures = []
    for index in sorted(drawn):
        arrays = store.load_maps(index)
        if arrays is not None and "scores" in records[index]:
            figures.append((records[index], arrays))
    return Evaluation(dataset, protocol, [m.name for m in methods], records, figures,
                      run_signature(dataset, protocol, model, methods))


def evaluate_into(dataset, protocol, model, methods, report: Path | None, *, restart: bool = False, figures: int = 24,
                  seed: int = 0, limit: int | None = None, bootstrap: int = 2000) -> tuple:
    """Score `methods` on one dataset (resuming from `report` when given), as ``uad-lite eval`` does: the
    evaluation, its summary and the files written."""
    from .report import summarize, write_report
    from .store import ResultStore

    if dataset.skipped:
        print(f"uad-lite: note: {len(dataset.skipped)} images have no ground truth and are left out "
              f"(first: {dataset.skipped[0]})", file=sys.stderr)
    if report:
        store = ResultStore(report, run_signature(dataset, protocol, model, methods), restart=restart)
    else:
        store = MemoryStore()
    evaluation = evaluate(dataset, protocol, methods, model, store, n_figures=figures if report else 0,
                          seed=seed, limit=limit)
    summary = summarize(evaluation, resamples=bootstrap, seed=seed)
    return evaluation, summary, (write_report(evaluation, report, summary) if report else [])
