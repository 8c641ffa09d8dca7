"""Recompute an annotation folder's maps with another similarity, from the stored fused features.

No backbone runs: each object's maps come from its ``features.npz`` (float16), its regions
(``points.npz``) and ``pixels.npz`` (each foreground pixel takes its nearest point's score, the
same point as when it was annotated), so remapping back reproduces the original maps exactly. Per object, the new maps go into a fresh folder ``maps.SIMILARITY/``; the
object switches to them when its ``meta.json`` is replaced (one atomic rename), and the old folder
is removed after. A killed run leaves every object whole, on its old maps or its new ones; rerunning
finishes the rest (objects already on the target similarity are skipped).
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from ..atomic import write_json
from ..errors import ConfigError
from . import dataset as ds
from .similarity import affordance_scores, check_similarity


@dataclass
class RemapSummary:
    done: int = 0
    skipped: int = 0
    failed: dict = field(default_factory=dict)   # object id -> reason
    seconds: float = 0.0

    def text(self) -> str:
        lines = [f"objects: {self.done} remapped, {self.skipped} already on that similarity, "
                 f"{len(self.failed)} failed; {self.seconds:.0f} s"]
        lines += [f"failed: {k}: {v}" for k, v in sorted(self.failed.items())]
        return "\n".join(lines)


def object_maps(folder: Path, meta: dict, similarity: str) -> Iterator[tuple[int, list[np.ndarray]]]:
    """(instruction index, its map per view) of one stored object under `similarity`."""
    folder = Path(folder)
    features = ds.load_features(folder, meta)
    with np.load(folder / meta["points"]["file"]) as points:
        regions = points["region"].astype(np.int64)
    if len(features) != len(regions):
        raise ConfigError(f"{meta['id']}: {len(features)} stored features for {len(regions)} points")
    pixels = ds.pixel_points(folder, meta)
    size = (meta["camera"]["height"], meta["camera"]["width"])
    for ins in meta["instructions"]:
        score = affordance_scores(features, regions == ins["region"], similarity)
        maps = []
        for rows, cols, nearest in pixels:
            m = np.zeros(size, np.float32)
            m[rows, cols] = score[nearest]
            maps.append(m)
        yield ins["index"], maps


def remap_object(folder: Path, similarity: str) -> bool:
    """Switch one object's maps to `similarity`; False when they already are."""
    folder = Path(folder)
    meta = json.loads((folder / "meta.json").read_text())
    current = meta.get("maps", {}).get("folder", "maps")
    for stale in folder.glob("maps*"):            # a killed remap's half-written or orphaned folder
        if stale.is_dir() and stale.name != current:
            shutil.rmtree(stale)
    if ds.map_similarity(meta) == similarity:
        return False
    new = f"maps.{similarity}"
    (folder / new).mkdir()
    files = {}
    for j, per_view in object_maps(folder, meta, similarity):
        files[j] = []
        for i, m in enumerate(per_view):
            rel = f"{new}/i{j:02d}_v{i:02d}.png"
            ds.save_png(folder / rel, ds.encode_map(m))
            files[j].append(rel)
    for ins in meta["instructions"]:
        ins["maps"] = files[ins["index"]]
    meta["maps"] = {"similarity": similarity, "folder": new,
                    "remapped": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    meta.setdefault("settings", {})["similarity"] = similarity
    write_json(folder / "meta.json", meta)    # the switch
    shutil.rmtree(folder / current, ignore_errors=True)
    return True


def remap(root: str | Path, similarity: str, progress: bool = True) -> RemapSummary:
    """Remap every finished object of an annotation folder; rebuilds the manifest at the end."""
    from tqdm import tqdm

    check_similarity(similarity)
    root = Path(root)
    if not (root / ds.OBJECTS).is_dir():
        raise ConfigError(f"{root} is not an annotation folder (no {ds.OBJECTS}/)")
    folders = sorted(p.parent for p in (root / ds.OBJECTS).glob("*/meta.json"))
    summary, start = RemapSummary(), time.perf_counter()
    try:
        for folder in tqdm(folders, desc="remap", unit="obj", disable=not progress, dynamic_ncols=True):
            try:
                if remap_object(folder, similarity):
                    summary.done += 1
                else:
                    summary.skipped += 1
            except (ConfigError, OSError, ValueError, KeyError) as e:
                summary.failed[folder.name] = str(e)
    finally:
        ds.rebuild_manifest(root)
        summary.seconds = time.perf_counter() - start
    return summary
