"""Turn whatever a user passes as an image into an H x W x 3 uint8 RGB array."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Union

import numpy as np
from PIL import Image, ImageOps, UnidentifiedImageError

from .errors import ImageError

ImageLike = Union[str, os.PathLike, Image.Image, np.ndarray]

# Pillow refuses images above twice this many pixels as decompression bombs; a 100-megapixel photo is
# still a legitimate input, so the limit is raised, and anything above it is refused with a clear error.
MAX_PIXELS = 400_000_000
Image.MAX_IMAGE_PIXELS = MAX_PIXELS // 2


def load_image(image: ImageLike) -> np.ndarray:
    """Return `image` (a path, a PIL image, or an array) as a contiguous H x W x 3 uint8 RGB array.

    Grayscale, RGBA, palette, CMYK and 16-bit images are converted (transparency is composited on
    white); EXIF orientation is applied to files. Arrays must be uint8, uint16, or float in [0, 1],
    shaped H x W, H x W x 1, H x W x 3 or H x W x 4. Anything else raises :class:`ImageError`.
    """
    if isinstance(image, (str, os.PathLike)):
        return _from_pil(_open(Path(image)))
    if isinstance(image, Image.Image):
        return _from_pil(image)
    if isinstance(image, np.ndarray):
        return _from_array(image)
    raise ImageError(f"expected a path, a PIL.Image or a numpy array, got {type(image).__name__}")


def _open(path: Path) -> Image.Image:
    if not path.exists():
        raise ImageError(f"image not found: {path}")
    if path.is_dir():
        raise ImageError(f"image path is a directory: {path}")
    try:
        with Image.open(path) as im:
            im.load()
            return ImageOps.exif_transpose(im)
    except Image.DecompressionBombError as e:
        raise ImageError(f"image too large to decode safely ({path}): {e}") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
        raise ImageError(f"cannot read image {path}: {e}") from None


def _from_pil(im: Image.Image) -> np.ndarray:
    if im.width == 0 or im.height == 0:
        raise ImageError(f"image has zero size ({im.width}x{im.height})")
    if im.mode.startswith("I"):
        # 16-bit files arrive as I;16* or as I (32-bit) holding 0..65535: scale to 8 bits.
        arr = np.asarray(im).astype(np.int64)
        in_16_bits = arr.min() >= 0 and arr.max() <= 65535
        return _from_array(arr.astype(np.uint16) if in_16_bits else _minmax_u8(arr))
    if im.mode == "F":
        return _from_array(_minmax_u8(np.asarray(im)))
    if im.mode == "P":
        im = im.convert("RGBA")
    if im.mode in ("RGBA", "LA", "PA", "RGBa", "La"):
        im = im.convert("RGBA")
        background = Image.new("RGBA", im.size, (255, 255, 255, 255))
        im = Image.alpha_composite(background, im)
    return np.ascontiguousarray(np.asarray(im.convert("RGB"), dtype=np.uint8))


def _minmax_u8(arr: np.ndarray) -> np.ndarray:
    arr = arr.astype(np.float64)
    lo, hi = float(np.nanmin(arr)), float(np.nanmax(arr))
    return ((arr - lo) / (hi - lo) * 255.0 + 0.5).astype(np.uint8) if hi > lo else np.zeros(arr.shape, np.uint8)


def _from_array(arr: np.ndarray) -> np.ndarray:
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (3, 4)):
        raise ImageError(f"image array must be H x W, H x W x 3 or H x W x 4, got shape {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ImageError(f"image has zero size ({arr.shape[1]}x{arr.shape[0]})")
    if arr.dtype == np.uint8:
        u8 = arr
    elif arr.dtype == np.uint16:
        u8 = (arr >> 8).astype(np.uint8)
    elif arr.dtype in (np.float16, np.float32, np.float64):
        if not np.isfinite(arr).all():
            raise ImageError("float image array contains NaN or infinity")
        if arr.min() < 0.0 or arr.max() > 1.0:
            raise ImageError(
                f"float image arrays must lie in [0, 1] (got [{arr.min():.3g}, {arr.max():.3g}]); "
                "pass uint8 for 0..255 data")
        u8 = (arr.astype(np.float32) * 255.0 + 0.5).astype(np.uint8)
    else:
        raise ImageError(f"image array dtype must be uint8, uint16 or float in [0, 1], got {arr.dtype}")
    if u8.ndim == 2:
        u8 = np.repeat(u8[:, :, None], 3, axis=2)
    elif u8.shape[2] == 4:
        alpha = u8[:, :, 3:4].astype(np.float32) / 255.0
        u8 = (u8[:, :, :3] * alpha + 255.0 * (1.0 - alpha) + 0.5).astype(np.uint8)
    return np.ascontiguousarray(u8)
