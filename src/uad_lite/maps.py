"""The result of a query: an affordance map at the input image's resolution."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from PIL import Image


def _jet_lut() -> np.ndarray:
    x = np.linspace(0.0, 1.0, 256)
    rgb = np.clip(np.stack([1.5 - np.abs(4 * x - 3), 1.5 - np.abs(4 * x - 2), 1.5 - np.abs(4 * x - 1)], 1), 0, 1)
    return (rgb * 255 + 0.5).astype(np.uint8)


JET = _jet_lut()


def heat_overlay(image: np.ndarray, values: np.ndarray, alpha: float = 0.6) -> Image.Image:
    """Blend a jet-coloured map in [0, 1] onto an RGB image, more opaque where the map is high."""
    values = np.clip(values, 0.0, 1.0)
    heat = JET[(values * 255).astype(np.uint8)].astype(np.float32)
    weight = (alpha * values)[..., None]
    blended = image.astype(np.float32) * (1.0 - weight) + heat * weight
    return Image.fromarray((blended + 0.5).astype(np.uint8))


@dataclass
class AffordanceMap:
    """Per-pixel affordance for one instruction on one image.

    `array` is float32, H x W (the input image's size), values in [0, 1].
    """

    array: np.ndarray
    image: np.ndarray
    instruction: str

    @property
    def shape(self) -> tuple[int, int]:
        return self.array.shape

    def peak(self) -> tuple[int, int]:
        """(x, y) pixel of the maximum."""
        y, x = np.unravel_index(int(np.argmax(self.array)), self.array.shape)
        return int(x), int(y)

    def mask(self, threshold: float = 0.5) -> np.ndarray:
        """Boolean H x W mask of the pixels whose affordance is at least `threshold`."""
        return self.array >= threshold

    def overlay(self, alpha: float = 0.6, normalize: bool = True) -> Image.Image:
        """The map as a heat overlay on the image (PIL RGB image). With `normalize` the map is divided by
        its maximum first, so that a map whose values are all low still shows where it points;
        ``normalize=False`` draws the values as they are."""
        peak = float(self.array.max())
        values = self.array / peak if normalize and peak > 0 else self.array
        return heat_overlay(self.image, values, alpha)

    def save(self, path: str | os.PathLike, alpha: float = 0.6, normalize: bool = True) -> None:
        """Write the overlay to an image file (PNG, JPEG, ... by extension)."""
        self.overlay(alpha, normalize).save(path)

    def __repr__(self) -> str:
        h, w = self.array.shape
        return (f"AffordanceMap({self.instruction!r}, {w}x{h}, max={self.array.max():.3f} at {self.peak()})")
