"""The result of a query: an affordance map at the input image's resolution."""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
from PIL import Image

from .atomic import atomic_path
from .errors import ConfigError
from .image import BAND_PIXELS

# File extensions an overlay can be written as, and Pillow's format for each.
OVERLAY_FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG", ".webp": "WEBP", ".tif": "TIFF",
                   ".tiff": "TIFF", ".bmp": "BMP"}


def _jet_lut() -> np.ndarray:
    x = np.linspace(0.0, 1.0, 256)
    rgb = np.clip(np.stack([1.5 - np.abs(4 * x - 3), 1.5 - np.abs(4 * x - 2), 1.5 - np.abs(4 * x - 1)], 1), 0, 1)
    return (rgb * 255 + 0.5).astype(np.uint8)


JET = _jet_lut()


def heat_overlay(image: np.ndarray, values: np.ndarray, alpha: float = 0.6, vmax: float = 1.0) -> Image.Image:
    """Blend a jet-coloured map (``values / vmax``, clipped to [0, 1]) onto an RGB image, more opaque where
    the map is high."""
    out = Image.new("RGB", values.shape[::-1])
    for top, band in overlay_bands(image, values, alpha, vmax):
        out.paste(Image.fromarray(band), (0, top))
    return out


def overlay_bands(image: np.ndarray, values: np.ndarray, alpha: float, vmax: float) -> Iterator[tuple[int, np.ndarray]]:
    """(first row, rows x W x 3 uint8) bands of :func:`heat_overlay`, top to bottom: a huge overlay is
    computed with temporaries of a band's size."""
    height, width = values.shape
    rows = max(1, BAND_PIXELS // width)
    for top in range(0, height, rows):
        band = values[top:top + rows] / np.float32(vmax)
        np.clip(band, 0.0, 1.0, out=band)
        heat = JET[(band * 255).astype(np.uint8)]
        weight = (alpha * band)[..., None]
        blended = image[top:top + rows].astype(np.float32)
        blended *= 1.0 - weight
        blended += heat * weight
        blended += 0.5
        yield top, blended.astype(np.uint8)


def write_png(path: str | os.PathLike, bands: Iterator[tuple[int, np.ndarray]], width: int, height: int) -> None:
    """Write RGB bands (as :func:`overlay_bands` yields them) to a PNG file as they come, never holding the
    whole image: each row Sub-filtered, zlib level 1 (faster than Pillow's encoder, within 3 % of its size
    at its fastest level)."""
    def chunk(kind: bytes, data: bytes) -> None:
        f.write(struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data)))

    deflate = zlib.compressobj(1)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))  # 8-bit RGB, not interlaced
        for _, band in bands:
            rows = band.reshape(len(band), width * 3)
            filtered = np.empty((len(rows), 1 + width * 3), np.uint8)
            filtered[:, 0] = 1                                   # filter type Sub: the byte minus its left pixel's
            filtered[:, 1:4] = rows[:, :3]
            np.subtract(rows[:, 3:], rows[:, :-3], out=filtered[:, 4:])
            data = deflate.compress(filtered.tobytes())
            if data:
                chunk(b"IDAT", data)
        chunk(b"IDAT", deflate.flush())
        chunk(b"IEND", b"")


def overlay_format(path: str | os.PathLike) -> str:
    """Pillow's format for an overlay file, from its extension; :class:`ConfigError` for an unknown one."""
    suffix = Path(path).suffix.lower()
    if suffix not in OVERLAY_FORMATS:
        raise ConfigError(f"cannot write an overlay as {suffix or 'a file without extension'} ({path}); use one of "
                          f"{', '.join(OVERLAY_FORMATS)}")
    return OVERLAY_FORMATS[suffix]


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
        return heat_overlay(self.image, self.array, alpha, self._vmax(normalize))

    def _vmax(self, normalize: bool) -> float:
        peak = float(self.array.max())
        return peak if normalize and peak > 0 else 1.0

    def save(self, path: str | os.PathLike, alpha: float = 0.6, normalize: bool = True) -> None:
        """Write the overlay to an image file (PNG, JPEG, ... by extension: `OVERLAY_FORMATS`). A PNG is
        written a band of rows at a time, so a huge map needs no second copy of the image."""
        fmt = overlay_format(path)
        if not Path(path).parent.is_dir():
            raise ConfigError(f"cannot write the overlay to {path}: the folder {Path(path).parent} does not exist")
        try:
            with atomic_path(path) as tmp:  # a killed write leaves the old file or none, never half a one
                if fmt == "PNG":
                    h, w = self.array.shape
                    write_png(tmp, overlay_bands(self.image, self.array, alpha, self._vmax(normalize)), w, h)
                else:
                    self.overlay(alpha, normalize).save(tmp, format=fmt)
        except OSError as e:
            raise ConfigError(f"cannot write the overlay to {path}: {e.strerror or e}") from None

    def __repr__(self) -> str:
        h, w = self.array.shape
        return (f"AffordanceMap({self.instruction!r}, {w}x{h}, max={self.array.max():.3f} at {self.peak()})")
