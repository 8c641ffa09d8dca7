"""Dataset adapters: each reads a benchmark folder into a list of :class:`Item` rows.

- :class:`MaskDataset` (kind ``mask``): a folder with an ``annotations.jsonl`` of
  ``{"image", "mask", <text fields>..., "split"?}`` rows whose paths are relative to the folder
  (the layout of the RoboAfford dev set and of the rendered held-out splits). Masks are binary images
  (> 127 is inside). The text field is chosen by name; an optional ``split`` groups the report.
- :class:`AGD20K` (kind ``agd20k``): the Seen and Unseen test splits as distributed,
  ``<split>/testset/egocentric/<action>/<object>/*.jpg`` with ground-truth heatmaps
  ``<split>/testset/GT/<action>/<object>/<stem>.png``; prompts "region to {action} the {object}",
  with the paper's five rewrites.

Use :func:`open_dataset` with a ``KIND:PATH`` spec.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from ..errors import ConfigError, DatasetError

DEFAULT_SPLIT = "all"


@dataclass(frozen=True)
class Item:
    """One query of a benchmark: an image, a text and the ground truth to score the map against."""

    id: str        # unique within the dataset, stable while the dataset does not change
    split: str
    image: Path
    target: Path   # binary mask (mask datasets) or heatmap (AGD20K)
    text: str


def _read_gray(path: Path) -> np.ndarray:
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("L"))
    except (OSError, UnidentifiedImageError, ValueError) as e:
        raise DatasetError(f"cannot read ground truth {path}: {e}") from None


class MaskDataset:
    """Images with binary part masks and an instruction per row (see the module docstring)."""

    kind = "mask"
    target_kind = "mask"
    protocols = ("mask",)
    ANNOTATIONS = "annotations.jsonl"

    def __init__(self, root: str | Path, text_field: str = "instruction"):
        self.root = Path(root)
        self.text_field = text_field
        self.skipped: list[str] = []
        path = self.root / self.ANNOTATIONS
        if not self.root.is_dir():
            raise DatasetError(f"mask dataset folder not found: {self.root}")
        if not path.is_file():
            raise DatasetError(f"{self.root} is not a mask dataset: {self.ANNOTATIONS} is missing")
        self._annotations = path.read_bytes()
        self.items = self._parse(path)
        if not self.items:
            raise DatasetError(f"{path} has no rows")

    def _parse(self, path: Path) -> list[Item]:
        items = []
        for lineno, line in enumerate(self._annotations.decode("utf-8", errors="replace").splitlines(), 1):
            if not line.strip():
                continue
            where = f"{path}, line {lineno}"
            try:
                row = json.loads(line)
            except json.JSONDecodeError as e:
                raise DatasetError(f"{where}: not JSON ({e.msg})") from None
            if not isinstance(row, dict):
                raise DatasetError(f"{where}: a row must be a JSON object")
            for key in ("image", "mask", self.text_field):
                if not isinstance(row.get(key), str) or not row[key].strip():
                    fields = ", ".join(k for k, v in row.items() if isinstance(v, str))
                    raise DatasetError(f"{where}: needs a non-empty string {key!r} (its string fields: {fields})")
            split = row.get("split", DEFAULT_SPLIT)
            if not isinstance(split, str) or not split.strip():
                raise DatasetError(f"{where}: 'split' must be a non-empty string")
            image, mask = self.root / row["image"], self.root / row["mask"]
            for p in (image, mask):
                if not p.is_file():
                    raise DatasetError(f"{where}: file not found: {p}")
            items.append(Item(f"{lineno:05d}-{Path(row['mask']).stem}", split.strip(), image, mask,
                              row[self.text_field].strip()))
        return items

    def load_target(self, item: Item) -> np.ndarray:
        """The item's mask as an H x W bool array."""
        return _read_gray(item.target) > 127

    def fingerprint(self) -> str:
        return hashlib.sha256(self._annotations + b"\0" + self.text_field.encode()).hexdigest()

    def describe(self) -> dict:
        return {"kind": self.kind, "path": str(self.root.resolve()), "text_field": self.text_field,
                "items": len(self.items), "fingerprint": self.fingerprint()}


# The paper's appendix: AGD20K (action, object) pairs whose ground truth marks a specific region.
AGD20K_REWRITES = {
    ("hit", "axe"): "handle of axe to hold during hitting",
    ("ride", "bicycle"): "region to sit on and push the bicycle",
    ("pour", "cup"): "handle of the cup to hold while pouring",
    ("wash", "cup"): "rim of the cup to wash",
    ("hold", "cup"): "handle to hold the cup",
}
AGD20K_IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


def agd20k_prompt(action: str, obj: str) -> str:
    """The instruction for an AGD20K (action, object) folder pair, as the paper formats it."""
    rewrite = AGD20K_REWRITES.get((action, obj))
    return rewrite or f"region to {action.replace('_', ' ')} the {obj.replace('_', ' ')}"


class AGD20K:
    """AGD20K's test splits. `root` is the AGD20K folder (both splits), a split folder, or a testset folder.

    Images without a ground-truth file are left out and listed in :attr:`skipped`.
    """

    kind = "agd20k"
    target_kind = "heatmap"
    protocols = ("uad", "locate")

    def __init__(self, root: str | Path):
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(f"AGD20K folder not found: {self.root}")
        self.skipped: list[str] = []
        self.items: list[Item] = []
        testsets = self._testsets()
        if not testsets:
            raise DatasetError(f"{self.root} holds no AGD20K test split (expected Seen/testset/egocentric and "
                               "Seen/testset/GT, or the same under Unseen, or a testset folder itself)")
        for split, folder in testsets:
            self.items += self._scan(split, folder)
        if not self.items:
            raise DatasetError(f"{self.root}: no egocentric test image has a ground-truth heatmap")

    @staticmethod
    def _is_testset(folder: Path) -> bool:
        return (folder / "egocentric").is_dir() and (folder / "GT").is_dir()

    def _testsets(self) -> list[tuple[str, Path]]:
        def split_name(folder: Path) -> str:
            return folder.parent.name if folder.name == "testset" else folder.name

        for folder in (self.root, self.root / "testset"):
            if self._is_testset(folder):
                return [(split_name(folder), folder)]
        found = []
        for split in ("Seen", "Unseen"):
            for folder in (self.root / split / "testset", self.root / split):
                if self._is_testset(folder):
                    found.append((split, folder))
                    break
        return found

    def _scan(self, split: str, folder: Path) -> list[Item]:
        items = []
        for action_dir in sorted(p for p in (folder / "egocentric").iterdir() if p.is_dir()):
            for object_dir in sorted(p for p in action_dir.iterdir() if p.is_dir()):
                action, obj = action_dir.name, object_dir.name
                text = agd20k_prompt(action, obj)
                for image in sorted(object_dir.iterdir()):
                    if image.suffix.lower() not in AGD20K_IMAGE_SUFFIXES:
                        continue
                    gt = folder / "GT" / action / obj / f"{image.stem}.png"
                    item_id = f"{split}/{action}/{obj}/{image.stem}"
                    if gt.is_file():
                        items.append(Item(item_id, split, image, gt, text))
                    else:
                        self.skipped.append(f"{item_id}: no ground truth {gt}")
        return items

    def load_target(self, item: Item) -> np.ndarray:
        """The item's heatmap as H x W float32 in [0, 1] (grayscale / 255)."""
        return _read_gray(item.target).astype(np.float32) / 255.0

    def fingerprint(self) -> str:
        names = "\n".join(f"{i.id}\t{i.image.name}\t{i.text}" for i in self.items)
        return hashlib.sha256(names.encode()).hexdigest()

    def describe(self) -> dict:
        return {"kind": self.kind, "path": str(self.root.resolve()), "items": len(self.items),
                "skipped": len(self.skipped), "fingerprint": self.fingerprint()}


DATASET_KINDS = ("mask", "agd20k")


def open_dataset(spec: str, text_field: str | None = None):
    """Open a dataset from ``KIND:PATH`` (kinds: ``mask``, ``agd20k``); `text_field` applies to mask datasets."""
    kind, sep, path = spec.partition(":")
    if not sep or not path or kind not in DATASET_KINDS:
        raise ConfigError(f"--dataset must be KIND:PATH with KIND one of {', '.join(DATASET_KINDS)}, got {spec!r}")
    if kind == "mask":
        return MaskDataset(path, text_field or "instruction")
    if text_field is not None:
        raise ConfigError("--text-field applies to mask datasets only (AGD20K prompts are built from its folders)")
    return AGD20K(path)
