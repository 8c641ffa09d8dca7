"""Turn whatever a user passes as an image into an H x W x 3 uint8 RGB array."""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Union

import numpy as np
from PIL import ExifTags, Image, ImageOps, UnidentifiedImageError

from .errors import ImageError

ImageLike = Union[str, os.PathLike, Image.Image, np.ndarray]

# The most pixels an input may have. A query holds the image (3 bytes a pixel) and its map (4 bytes a
# pixel), and writing an overlay adds as much again: about 1 GB at this cap, beside the model.
MAX_PIXELS = 120_000_000
# Pillow's own limit (``Image.MAX_IMAGE_PIXELS``, the host program's to set) is left as it is: a file is
# checked against MAX_PIXELS from its header, Pillow's warning above its limit is not heeded, and only what
# Pillow refuses outright (twice its limit) stays refused.
BAND_PIXELS = 1 << 18   # huge images are converted, blended and resized this many pixels at a time
# The file formats read: each one's header gives the size before any pixel is decoded (a container such
# as ICO or PSD may decode a whole embedded image while it is opened, before its size can be checked).
FORMATS = ("PNG", "JPEG", "WEBP", "GIF", "BMP", "TIFF", "PPM")


def load_image(image: ImageLike) -> np.ndarray:
    """Return `image` (a path, a PIL image, or an array) as a contiguous H x W x 3 uint8 RGB array.

    Grayscale, RGBA, palette, CMYK and 16-bit images are converted (transparency is composited on
    white); EXIF orientation is applied to files and PIL images. Arrays must be uint8, uint16, or float
    in [0, 1], shaped H x W, H x W x 1, H x W x 3 or H x W x 4. Anything else, and anything larger than
    `MAX_PIXELS`, raises :class:`ImageError`.
    """
    if isinstance(image, (str, os.PathLike)):
        return _from_pil(_open(Path(image)))
    if isinstance(image, Image.Image):
        return _from_pil(image)
    if isinstance(image, np.ndarray):
        return _from_array(image)
    raise ImageError(f"expected a path, a PIL.Image or a numpy array, got {type(image).__name__}")


def check_size(width: int, height: int) -> None:
    """Raise :class:`ImageError` for a zero-size image or one above `MAX_PIXELS`."""
    if width == 0 or height == 0:
        raise ImageError(f"image has zero size ({width}x{height})")
    if width * height > MAX_PIXELS:
        raise ImageError(f"image has {width}x{height} = {width * height / 1e6:.0f} megapixels, more than the "
                         f"{MAX_PIXELS / 1e6:.0f} uad-lite accepts; downscale it first")


def _open(path: Path) -> Image.Image:
    if not path.exists():
        raise ImageError(f"image not found: {path}")
    if path.is_dir():
        raise ImageError(f"image path is a directory: {path}")
    if not path.is_file():  # a FIFO or a device would block the read, or never end
        raise ImageError(f"image path is not a regular file: {path}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")     # Pillow's notes on damaged files and its size warning (see MAX_PIXELS)
            with Image.open(path, formats=FORMATS) as im:  # reads the header: the size is checked before decoding
                if im.width * im.height > MAX_PIXELS:
                    raise Image.DecompressionBombError(path)
                check_size(*im.size)
                im.load()
                return im
    except Image.DecompressionBombError:  # above MAX_PIXELS, or above twice Pillow's limit
        raise ImageError(f"image {path} has more than {MAX_PIXELS / 1e6:.0f} megapixels, the most uad-lite "
                         f"accepts; downscale it first") from None
    except ImageError:
        raise
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
        raise ImageError(f"cannot read image {path}: {e}") from None


def _from_pil(im: Image.Image) -> np.ndarray:
    check_size(im.width, im.height)
    if im.getexif().get(ExifTags.Base.Orientation, 1) != 1:
        im = ImageOps.exif_transpose(im)
    convert = _one_channel_to_u8(im) if im.mode.startswith(("I", "F")) else lambda band: np.asarray(_rgb(band))
    out = np.empty((im.height, im.width, 3), np.uint8)
    rows = max(1, BAND_PIXELS // im.width)
    for top in range(0, im.height, rows):  # a band at a time: a huge image is never held twice over
        out[top:top + rows] = convert(im.crop((0, top, im.width, min(top + rows, im.height))))
    return out


def _one_channel_to_u8(im: Image.Image):
    """A band converter of a 16-bit, 32-bit or float image to gray RGB: 16-bit files (I;16*, or I holding
    0..65535) keep their high byte, anything else is scaled from its minimum to its maximum."""
    lo, hi = im.getextrema()
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ImageError("the image holds NaN or infinite values")
    if im.mode.startswith("I") and lo >= 0 and hi <= 65535:
        def gray(band):
            return (np.asarray(band).astype(np.uint16) >> 8).astype(np.uint8)
    else:
        scale = 255.0 / (hi - lo) if hi > lo else 0.0

        def gray(band):
            return ((np.asarray(band, np.float32) - np.float32(lo)) * np.float32(scale) + 0.5).astype(np.uint8)
    return lambda band: np.repeat(gray(band)[:, :, None], 3, axis=2)


def _rgb(im: Image.Image) -> Image.Image:
    """`im` in mode RGB, transparency composited on white."""
    if im.mode == "P":
        im = im.convert("RGBA")
    if im.mode in ("RGBA", "LA", "PA", "RGBa", "La"):
        im = im.convert("RGBA")
        background = Image.new("RGBA", im.size, (255, 255, 255, 255))
        im = Image.alpha_composite(background, im)
    return im if im.mode == "RGB" else im.convert("RGB")


def _from_array(arr: np.ndarray) -> np.ndarray:
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (3, 4)):
        raise ImageError(f"image array must be H x W, H x W x 3 or H x W x 4, got shape {arr.shape}")
    check_size(arr.shape[1], arr.shape[0])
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
