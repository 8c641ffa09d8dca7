"""Image preprocessing shared by the runtime and the torch model, so both see identical pixels."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from numbers import Integral, Real

import numpy as np
from PIL import Image

from .errors import ConfigError

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
# The ranges a setting must lie in (a manifest is read from outside): pixels are scaled to [0, 1] first.
MIN_STD, MAX_NORM = 1e-3, 10.0
MIN_UPSAMPLE, MAX_UPSAMPLE = 1 / 64, 16.0
MAX_SIDE = 16384


@dataclass(frozen=True)
class Preprocess:
    """The authors' preprocessing with a cap on the longest side.

    The image is scaled by `upsample` (2, as released), but never so far that its longest side exceeds
    `max_side` pixels (``None`` means no cap); each side is then rounded to a multiple of `patch_size`,
    resized with Pillow's bicubic filter, and normalised with the ImageNet mean and std.
    """

    upsample: float = 2.0
    max_side: int | None = 448
    patch_size: int = 14
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD

    def __post_init__(self):
        kinds = {"upsample": (_is_number(self.upsample), "a number"),
                 "max_side": (self.max_side is None or _is_int(self.max_side), "an integer or None"),
                 "patch_size": (_is_int(self.patch_size) and self.patch_size >= 1, "a positive integer")}
        for name, (ok, kind) in kinds.items():
            if not ok:
                raise ConfigError(f"{name} must be {kind}, got {getattr(self, name)!r}")
        for name in ("mean", "std"):
            value = getattr(self, name)
            if not (isinstance(value, tuple) and len(value) == 3 and all(map(_is_number, value))):
                raise ConfigError(f"{name} must be three numbers (one per RGB channel), got {value!r}")
        ranges = {"std": (self.std, MIN_STD, MAX_NORM), "mean": (tuple(map(abs, self.mean)), 0.0, MAX_NORM),
                  "upsample": ((self.upsample,), MIN_UPSAMPLE, MAX_UPSAMPLE), "patch_size": ((self.patch_size,), 1, 64)}
        for name, (values, low, high) in ranges.items():  # a finite number out of range could still give NaN
            if not all(low <= v <= high for v in values):
                raise ConfigError(f"{name} must lie in [{low:g}, {high:g}], got {getattr(self, name)}")
        if self.max_side is not None and not self.patch_size <= self.max_side <= MAX_SIDE:
            raise ConfigError(f"max_side must be from the patch size {self.patch_size} to {MAX_SIDE}, got {self.max_side}")

    def grid(self, height: int, width: int) -> tuple[int, int]:
        """Patch grid (rows, columns) that an image of this size is resized to."""
        scale = self.upsample
        if self.max_side is not None and max(height, width) * scale > self.max_side:
            scale = self.max_side / max(height, width)
        limit = None if self.max_side is None else self.max_side // self.patch_size
        rows, cols = (max(1, round(n * scale / self.patch_size)) for n in (height, width))
        if limit is not None:
            rows, cols = min(rows, limit), min(cols, limit)
        return rows, cols

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        """H x W x 3 uint8 RGB -> 1 x 3 x H' x W' float32 network input."""
        rows, cols = self.grid(*rgb.shape[:2])
        size = (cols * self.patch_size, rows * self.patch_size)
        resized = np.asarray(Image.fromarray(rgb).resize(size, Image.BICUBIC), dtype=np.float32)
        x = (resized / 255.0 - np.asarray(self.mean, np.float32)) / np.asarray(self.std, np.float32)
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Preprocess":
        if not isinstance(d, dict):
            raise ConfigError(f"preprocessing settings must be a table, got {type(d).__name__}")
        unknown = sorted(set(d) - {f.name for f in fields(cls)})
        if unknown:
            raise ConfigError(f"unknown preprocessing setting(s) {', '.join(map(repr, unknown))}")
        d = dict(d)
        for key in ("mean", "std"):
            if isinstance(d.get(key), list):
                d[key] = tuple(d[key])
        return cls(**d)


def _is_int(value) -> bool:
    return isinstance(value, Integral) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool) and np.isfinite(value)
