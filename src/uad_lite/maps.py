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

POINT_GRID = 256  # AffordanceMap.points searches a grid of at most about this many cells per side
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
    return _assemble(overlay_bands(image, values, alpha, vmax), values.shape)


def _assemble(bands: Iterator[tuple[int, np.ndarray]], shape: tuple[int, int]) -> Image.Image:
    out = Image.new("RGB", shape[::-1])
    for top, band in bands:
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

    `array` is float32, H x W (the input image's size), values in [0, 1]. With a calibrated bundle (the
    default one is) the values are probabilities: the maximum, :attr:`score`, is how likely the peak lies on
    the asked part, and is low when the image does not show the asked thing at all.
    """

    array: np.ndarray
    image: np.ndarray
    instruction: str

    @property
    def shape(self) -> tuple[int, int]:
        return self.array.shape

    @property
    def score(self) -> float:
        """The map's maximum: the probability that :meth:`peak` lies on the asked part (calibrated bundles);
        below about 0.2 the image most likely does not show it."""
        return float(self.array.max())

    def peak(self) -> tuple[int, int]:
        """(x, y) pixel of the maximum."""
        y, x = np.unravel_index(int(np.argmax(self.array)), self.array.shape)
        return int(x), int(y)

    def points(self, k: int = 5, min_distance: int | None = None, border: int | None = None) -> list[tuple[int, int]]:
        """Up to `k` (x, y) pixels, best first: local maxima of the map with a value above 0, each at least
        `min_distance` pixels from every better one (default: a tenth of the shorter side) and `border` pixels
        from the image's edge (default: a fiftieth of it). Candidates to try in turn, e.g. grasp points."""
        if k < 1:
            raise ConfigError(f"points: k must be at least 1, got {k}")
        h, w = self.array.shape
        side = min(h, w)
        min_distance = max(1, side // 10) if min_distance is None else min_distance
        border = max(1, side // 50) if border is None else border
        if min_distance < 1 or border < 0:
            raise ConfigError(f"points: min_distance must be at least 1 and border at least 0, got "
                              f"{min_distance} and {border}")
        inner = self.array[border:h - border, border:w - border]
        if inner.size == 0:
            return []
        # Local maxima on a block-max grid of at most about POINT_GRID cells a side, refined inside their block.
        step = max(1, -(-side // POINT_GRID))
        rows, cols = -(-inner.shape[0] // step), -(-inner.shape[1] // step)
        padded = np.zeros((rows * step, cols * step), np.float32)
        padded[:inner.shape[0], :inner.shape[1]] = inner
        blocks = padded.reshape(rows, step, cols, step).max(axis=(1, 3))
        ring = np.pad(blocks, 1, constant_values=-np.inf)
        around = np.max([ring[dy:dy + rows, dx:dx + cols] for dy in range(3) for dx in range(3)], axis=0)
        candidates = np.flatnonzero((blocks >= around) & (blocks > 0))
        found: list[tuple[int, int]] = []
        for index in candidates[np.argsort(-blocks.ravel()[candidates], kind="stable")]:
            by, bx = divmod(int(index), cols)
            cell = padded[by * step:(by + 1) * step, bx * step:(bx + 1) * step]
            dy, dx = np.unravel_index(int(np.argmax(cell)), cell.shape)
            x, y = bx * step + dx + border, by * step + dy + border
            if all((x - px) ** 2 + (y - py) ** 2 >= min_distance ** 2 for px, py in found):
                found.append((int(x), int(y)))
                if len(found) == k:
                    break
        return found

    def mask(self, threshold: float = 0.5) -> np.ndarray:
        """Boolean H x W mask of the pixels whose affordance is at least `threshold`."""
        return self.array >= threshold

    def overlay(self, alpha: float = 0.6, normalize: bool = False) -> Image.Image:
        """The map as a heat overlay on the image (PIL RGB image), its values as they are (blue 0, red 1).
        With `normalize` the map is divided by its maximum first, so that a faint map still shows where it
        points; the overlay then says so in its top-left corner."""
        return _assemble(self._bands(alpha, normalize), self.array.shape)

    def _bands(self, alpha: float, normalize: bool) -> Iterator[tuple[int, np.ndarray]]:
        peak = float(self.array.max())
        vmax = peak if normalize and peak > 0 else 1.0
        bands = overlay_bands(self.image, self.array, alpha, vmax)
        return _captioned(bands, f"rescaled: max {peak:.3f} shown as 1") if vmax != 1.0 else bands

    def save(self, path: str | os.PathLike, alpha: float = 0.6, normalize: bool = False) -> None:
        """Write :meth:`overlay` to an image file (PNG, JPEG, ... by extension: `OVERLAY_FORMATS`). A PNG is
        written a band of rows at a time, so a huge map needs no second copy of the image."""
        fmt = overlay_format(path)
        if not Path(path).parent.is_dir():
            raise ConfigError(f"cannot write the overlay to {path}: the folder {Path(path).parent} does not exist")
        try:
            with atomic_path(path) as tmp:  # a killed write leaves the old file or none, never half a one
                if fmt == "PNG":
                    h, w = self.array.shape
                    write_png(tmp, self._bands(alpha, normalize), w, h)
                else:
                    self.overlay(alpha, normalize).save(tmp, format=fmt)
        except OSError as e:
            raise ConfigError(f"cannot write the overlay to {path}: {e.strerror or e}") from None

    def __repr__(self) -> str:
        h, w = self.array.shape
        return f"AffordanceMap({self.instruction!r}, {w}x{h}, score={self.score:.3f} at {self.peak()})"


def _captioned(bands: Iterator[tuple[int, np.ndarray]], caption: str) -> Iterator[tuple[int, np.ndarray]]:
    """`bands` with `caption` written white on black into the top-left corner of the first one."""
    from PIL import ImageDraw

    for top, band in bands:
        if top == 0:
            image = Image.fromarray(band)
            draw = ImageDraw.Draw(image)
            left, upper, right, lower = draw.textbbox((3, 2), caption)
            draw.rectangle((0, 0, right + 3, lower + 2), fill=(0, 0, 0))
            draw.text((3, 2), caption, fill=(255, 255, 255))
            band = np.asarray(image)
        yield top, band
