"""The annotation dataset on disk: writing one object atomically, the manifest, and the reader.

Layout (see docs/annotation.md)::

    OUT/manifest.jsonl               one row per (object, instruction, view)
    OUT/summary.json                 the last run's summary
    OUT/objects/SLUG/meta.json       asset, cameras, regions, instructions (written last: the object is done)
    OUT/objects/SLUG/points.npz      points, part/link/region labels, PCA features
    OUT/objects/SLUG/features.npz    the points' fused backbone features (float16), to recompute maps
    OUT/objects/SLUG/pixels.npz      per view, the nearest point of each foreground pixel
    OUT/objects/SLUG/overlay.png     the view the VLM saw, coloured by region
    OUT/objects/SLUG/views/NN_{rgb,depth,mask,parts,regions}.png
    OUT/objects/SLUG/maps/iJJ_vNN.png  affordance of instruction JJ in view NN, 16-bit (the folder is
                                     named in meta.json: `annotate remap` writes maps.SIMILARITY/)
    OUT/failed/SLUG.json             why an object failed

An object folder is built under ``OUT/.partial`` and renamed into place in one step, so a killed run
leaves either a whole object or none.
"""

from __future__ import annotations

import json
import os
import random
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from PIL import Image

from ..errors import ConfigError

FORMAT = "uad-lite-annotations"
FORMAT_VERSION = 2          # 2: fused features stored, the maps' similarity recorded
MAP_SCALE = 65535          # maps are stored as round(value * MAP_SCALE) in 16-bit PNGs
OBJECTS, FAILED, PARTIAL, MANIFEST = "objects", "failed", ".partial", "manifest.jsonl"


# -- writing ------------------------------------------------------------------------------------------

def write_json(path: Path, data) -> None:
    """Write JSON atomically (temp file, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def save_png(path: Path, array: np.ndarray) -> None:
    """uint8 (L or RGB) or uint16 (I;16) PNG, lossless."""
    Image.fromarray(np.ascontiguousarray(array)).save(path)


def encode_map(values: np.ndarray) -> np.ndarray:
    return np.round(np.clip(values, 0, 1) * MAP_SCALE).astype(np.uint16)


class ObjectWriter:
    """Files of one object, written into a private folder and published by :meth:`commit`."""

    def __init__(self, root: Path, slug: str):
        self.root, self.slug = Path(root), slug
        self.tmp = self.root / PARTIAL / f"{slug}.{os.getpid()}"
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        (self.tmp / "views").mkdir(parents=True)
        (self.tmp / "maps").mkdir()

    def png(self, rel: str, array: np.ndarray) -> str:
        save_png(self.tmp / rel, array)
        return rel

    def npz(self, rel: str, **arrays) -> str:
        np.savez_compressed(self.tmp / rel, **arrays)
        return rel

    def commit(self, meta: dict) -> Path:
        """Write meta.json and move the folder into place (replacing nothing: a finished object stays)."""
        write_json(self.tmp / "meta.json", meta)
        final = self.root / OBJECTS / self.slug
        final.parent.mkdir(parents=True, exist_ok=True)
        if read_meta(final) is not None:
            shutil.rmtree(self.tmp)
            return final
        if final.exists():                 # a stale folder without a readable meta.json: not a finished object
            shutil.rmtree(final)
        os.replace(self.tmp, final)
        return final

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)


def manifest_rows(meta: dict) -> list[dict]:
    """The manifest rows of one finished object (paths relative to the dataset root)."""
    base = f"{OBJECTS}/{meta['slug']}"
    rows = []
    for ins in meta["instructions"]:
        for view in meta["views"]:
            i = view["index"]
            rows.append({
                "object": meta["id"], "slug": meta["slug"], "category": meta["category"],
                "source": meta["source"], "licence": meta["licence"], "instruction": ins["text"],
                "instruction_index": ins["index"], "part": ins["part"], "view": i,
                "rgb": f"{base}/{view['rgb']}", "depth": f"{base}/{view['depth']}",
                "mask": f"{base}/{view['mask']}", "parts": f"{base}/{view['parts']}",
                "map": f"{base}/{ins['maps'][i]}", "meta": f"{base}/meta.json",
            })
    return rows


META_KEYS = ("id", "slug", "category", "source", "licence", "instructions", "views")


def read_meta(folder: Path) -> dict | None:
    """An object folder's meta.json, or None when it is missing, unreadable or damaged: then the object is
    not finished, and the next run does it again."""
    try:
        meta = json.loads((Path(folder) / "meta.json").read_text())
    except (OSError, ValueError):          # UnicodeDecodeError and JSONDecodeError are ValueErrors
        return None
    return meta if isinstance(meta, dict) and all(k in meta for k in META_KEYS) else None


def finished_metas(root: Path) -> Iterator[dict]:
    for path in sorted((Path(root) / OBJECTS).glob("*/meta.json")):
        meta = read_meta(path.parent)
        if meta is not None:
            yield meta


def rebuild_manifest(root: Path) -> int:
    """Rewrite manifest.jsonl from the finished objects (atomically); returns the row count."""
    root = Path(root)
    tmp = root / f".{MANIFEST}.{os.getpid()}.tmp"
    n = 0
    with open(tmp, "w") as f:
        for meta in finished_metas(root):
            for row in manifest_rows(meta):
                f.write(json.dumps(row) + "\n")
                n += 1
    os.replace(tmp, root / MANIFEST)
    return n


def append_manifest(root: Path, meta: dict) -> None:
    """Append one object's rows in a single write (a torn tail is repaired by the next run's rebuild)."""
    text = "".join(json.dumps(r) + "\n" for r in manifest_rows(meta))
    with open(Path(root) / MANIFEST, "a") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


# -- reading ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Camera:
    intrinsics: np.ndarray      # 3 x 3
    cam_to_world: np.ndarray    # 4 x 4, OpenCV axes (x right, y down, z forward)
    width: int
    height: int


@dataclass(frozen=True)
class AnnotationItem:
    """One <image, instruction, affordance map> triple and everything known about it."""

    root: Path
    object_id: str
    slug: str
    category: str
    source: str
    licence: str
    view: int
    instruction: str
    instruction_index: int
    part: str | None                 # the part the instruction targets, when known (parts provider)
    part_names: tuple[str, ...]      # index i+1 in the parts image is part_names[i]
    camera: Camera
    depth_scale: float
    files: dict = field(hash=False, compare=False)
    similarity: str = "cosine"       # how the map was made (see uad_lite.annotate.similarity)
    part_source: str | None = None   # "asset" (the package's part names), "geometry:RULE", or None

    def path(self, key: str) -> Path:
        """Absolute path of one of the item's files: rgb, depth, mask, parts, regions, map."""
        return self.root / OBJECTS / self.slug / self.files[key]

    @property
    def rgb_path(self) -> Path:
        return self.path("rgb")

    @property
    def map_path(self) -> Path:
        return self.path("map")

    def rgb(self) -> np.ndarray:
        return np.asarray(Image.open(self.path("rgb")).convert("RGB"))

    def depth(self) -> np.ndarray:
        """Metric depth (metres along the optical axis), 0 on the background."""
        return np.asarray(Image.open(self.path("depth")), np.float32) * self.depth_scale

    def mask(self) -> np.ndarray:
        return np.asarray(Image.open(self.path("mask"))) > 0

    def affordance(self) -> np.ndarray:
        """The continuous map, float32 H x W in [0, 1]."""
        return np.asarray(Image.open(self.path("map")), np.float32) / MAP_SCALE

    def part_masks(self) -> dict[str, np.ndarray]:
        """Boolean mask of every part in this view (all False for a part that is hidden)."""
        labels = np.asarray(Image.open(self.path("parts")))
        return {name: labels == i + 1 for i, name in enumerate(self.part_names)}

    def target_mask(self) -> np.ndarray | None:
        """Mask of the part the instruction targets (None when the target part is unknown)."""
        return self.part_masks()[self.part] if self.part in self.part_names else None


class AnnotationDataset:
    """The triples of an annotation folder, for training and held-out evaluation.

    >>> ds = AnnotationDataset("/data/annotations")
    >>> train, test = ds.split(by="category", fraction=0.2, seed=0)
    >>> item = train[0]; item.rgb(), item.instruction, item.affordance(), item.target_mask()
    """

    def __init__(self, root: str | os.PathLike, items: list[AnnotationItem] | None = None):
        self.root = Path(root)
        if items is None:
            if not (self.root / OBJECTS).is_dir():
                raise ConfigError(f"{self.root} is not an annotation folder (no {OBJECTS}/)")
            items = [item for meta in finished_metas(self.root) for item in _items(self.root, meta)]
        self.items = items

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> AnnotationItem:
        return self.items[i]

    def __iter__(self) -> Iterator[AnnotationItem]:
        return iter(self.items)

    def __repr__(self) -> str:
        return (f"AnnotationDataset({str(self.root)!r}: {len(self)} items, {len(self.objects())} objects, "
                f"{len(self.categories())} categories, {len(self.instructions())} instructions)")

    def objects(self) -> list[str]:
        return sorted({i.object_id for i in self.items})

    def categories(self) -> list[str]:
        return sorted({i.category for i in self.items})

    def similarities(self) -> list[str]:
        """The similarities the maps were made with (one, unless objects were remapped apart)."""
        return sorted({i.similarity for i in self.items})

    def instructions(self) -> list[str]:
        return sorted({i.instruction for i in self.items})

    def subset(self, keep: Callable[[AnnotationItem], bool]) -> "AnnotationDataset":
        return AnnotationDataset(self.root, [i for i in self.items if keep(i)])

    def split(self, by: str = "object", fraction: float = 0.2, seed: int = 0,
              holdout: list[str] | None = None) -> tuple["AnnotationDataset", "AnnotationDataset"]:
        """(train, held out), never sharing a value of `by` (``object``, ``category``, ``instruction``,
        ``source``): `holdout` names the held-out values, else a seeded `fraction` of them is drawn."""
        key = {"object": "object_id", "category": "category", "instruction": "instruction", "source": "source"}.get(by)
        if key is None:
            raise ConfigError(f"split by object, category, instruction or source, not {by!r}")
        values = sorted({getattr(i, key) for i in self.items})
        if holdout is None:
            if not 0 < fraction < 1:
                raise ConfigError(f"fraction must be in (0, 1), got {fraction}")
            k = max(1, round(fraction * len(values))) if len(values) > 1 else 0
            holdout = random.Random(seed).sample(values, k)
        held = set(holdout)
        return (self.subset(lambda i: getattr(i, key) not in held), self.subset(lambda i: getattr(i, key) in held))


def map_similarity(meta: dict) -> str:
    """The similarity an object's maps were made with (format 1 datasets: raw cosine)."""
    return meta.get("maps", {}).get("similarity", "cosine")


def part_source(meta: dict) -> str | None:
    return meta.get("part_source", "asset" if meta.get("named_parts") else None)


def _items(root: Path, meta: dict) -> list[AnnotationItem]:
    cam = meta["camera"]
    intrinsics = np.asarray(cam["intrinsics"], float)
    out = []
    for ins in meta["instructions"]:
        for view in meta["views"]:
            i = view["index"]
            files = {k: view[k] for k in ("rgb", "depth", "mask", "parts", "regions")}
            files["map"] = ins["maps"][i]
            out.append(AnnotationItem(
                root, meta["id"], meta["slug"], meta["category"], meta["source"], meta["licence"], i,
                ins["text"], ins["index"], ins["part"], tuple(meta["parts"]),
                Camera(intrinsics, np.asarray(view["cam_to_world"], float), cam["width"], cam["height"]),
                float(cam["depth_scale"]), files, map_similarity(meta), part_source(meta)))
    return out


# -- an object's stored arrays (to recompute its maps) ------------------------------------------------

def pixel_points(folder: Path, meta: dict) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per view, the foreground pixels' (rows, cols) and the index of each one's nearest point, as
    the maps were projected when the object was annotated."""
    folder = Path(folder)
    info = meta.get("pixels")
    if not info or not (folder / info["file"]).is_file():
        raise ConfigError(f"{meta['id']}: stored without its pixel-to-point index (dataset format "
                          f"{meta.get('format_version', 1)}); annotate it again to recompute its maps")
    out = []
    with np.load(folder / info["file"]) as data:
        for view in meta["views"]:
            rows, cols = np.nonzero(np.asarray(Image.open(folder / view["mask"])) > 0)
            out.append((rows, cols, data[f"v{view['index']:02d}"].astype(np.int64)))
    return out


def load_features(folder: Path, meta: dict) -> np.ndarray:
    """The object's fused point features (N x C float32); ConfigError for objects stored without them."""
    info = meta.get("features")
    if not info or not (Path(folder) / info["file"]).is_file():
        raise ConfigError(f"{meta['id']}: stored without its fused features (dataset format "
                          f"{meta.get('format_version', 1)}); annotate it again to recompute its maps")
    with np.load(Path(folder) / info["file"]) as data:
        return data["features"].astype(np.float32)


# -- what a folder holds ------------------------------------------------------------------------------

def folder_stats(root: str | os.PathLike) -> dict:
    """Counts of an annotation folder: in total and by source, category and part source (objects,
    categories, (object, instruction) pairs, distinct instructions, views, triples), and the failures
    by reason."""
    root = Path(root)
    metas = list(finished_metas(root))

    def count(group: list[dict]) -> dict:
        return {"objects": len(group), "categories": len({m["category"] for m in group}),
                "instructions": sum(len(m["instructions"]) for m in group),
                "distinct_instructions": len({i["text"] for m in group for i in m["instructions"]}),
                "views": sum(len(m["views"]) for m in group),
                "triples": sum(len(m["instructions"]) * len(m["views"]) for m in group)}

    def by(key) -> dict:
        groups: dict[str, list[dict]] = {}
        for m in metas:
            groups.setdefault(str(key(m)), []).append(m)
        return {k: count(v) for k, v in sorted(groups.items())}

    failures: dict[str, int] = {}
    for path in sorted((root / FAILED).glob("*.json")):
        try:
            reason = json.loads(path.read_text())["reason"]
        except (OSError, ValueError, KeyError):
            reason = "unreadable failure record"
        failures[reason] = failures.get(reason, 0) + 1
    return {"total": count(metas), "by_source": by(lambda m: m["source"]), "by_category": by(lambda m: m["category"]),
            "by_part_source": by(part_source), "similarities": sorted({map_similarity(m) for m in metas}),
            "failed": sum(failures.values()), "failures": dict(sorted(failures.items(), key=lambda kv: -kv[1]))}
