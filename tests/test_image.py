"""load_image: every input a user may pass, and every bad one raising ImageError."""

import numpy as np
import pytest
from PIL import Image

from uad_lite.assets import COFFEE
from uad_lite.errors import ImageError
from uad_lite.image import load_image


def _rgb(h=5, w=7):
    return np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_path_pil_and_array_agree(tmp_path):
    rgb = _rgb()
    Image.fromarray(rgb).save(tmp_path / "x.png")
    for source in (tmp_path / "x.png", str(tmp_path / "x.png"), Image.fromarray(rgb), rgb):
        out = load_image(source)
        assert out.dtype == np.uint8 and out.shape == (5, 7, 3) and out.flags["C_CONTIGUOUS"]
        np.testing.assert_array_equal(out, rgb)


def test_shipped_example():
    assert load_image(COFFEE).shape == (400, 600, 3)


@pytest.mark.parametrize("mode", ["L", "P", "CMYK", "RGBA", "LA", "1", "I;16", "I", "F"])
def test_modes_are_converted(tmp_path, mode):
    im = Image.fromarray(_rgb(8, 6)).convert(mode if mode not in ("I;16", "I", "F") else "L")
    if mode in ("I;16", "I", "F"):
        im = Image.fromarray((np.asarray(im).astype(np.uint16) * 257).astype(np.uint16 if mode == "I;16" else
                                                                             (np.int32 if mode == "I" else np.float32)))
    out = load_image(im)
    assert out.shape == (8, 6, 3) and out.dtype == np.uint8


def test_16_bit_png_is_scaled(tmp_path):
    ramp = (np.arange(12, dtype=np.uint16).reshape(3, 4) * 5000)
    Image.fromarray(ramp).save(tmp_path / "deep.png")
    out = load_image(tmp_path / "deep.png")
    np.testing.assert_array_equal(out[..., 0], (ramp >> 8).astype(np.uint8))


def test_transparency_is_composited_on_white():
    rgba = np.zeros((2, 2, 4), np.uint8)
    rgba[0, 0] = (255, 0, 0, 255)  # opaque red stays red, transparent black becomes white
    out = load_image(Image.fromarray(rgba, "RGBA"))
    assert tuple(out[0, 0]) == (255, 0, 0) and tuple(out[1, 1]) == (255, 255, 255)
    np.testing.assert_array_equal(load_image(rgba), out)


def test_exif_orientation_is_applied(tmp_path):
    im = Image.fromarray(_rgb(4, 10))
    exif = im.getexif()
    exif[0x0112] = 6  # rotate 90 degrees clockwise to display
    im.save(tmp_path / "rot.jpg", exif=exif)
    assert load_image(tmp_path / "rot.jpg").shape == (10, 4, 3)
    opened = Image.open(tmp_path / "rot.jpg")            # a PIL image is turned the same way as its file
    np.testing.assert_array_equal(load_image(opened), load_image(tmp_path / "rot.jpg"))


def test_images_above_the_pixel_cap_are_refused(tmp_path, monkeypatch):
    import warnings

    from uad_lite import image

    Image.fromarray(_rgb(40, 30)).save(tmp_path / "x.png")
    opened = Image.open(tmp_path / "x.png")
    monkeypatch.setattr(image, "MAX_PIXELS", 1000)
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 1000)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                   # no DecompressionBombWarning on the way
        for source in (tmp_path / "x.png", opened, _rgb(40, 30)):
            with pytest.raises(ImageError, match="megapixels"):
                load_image(source)
        monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 500)  # twice Pillow's limit: its error, our message
        with pytest.raises(ImageError, match="the most uad-lite accepts"):
            load_image(tmp_path / "x.png")
    assert load_image(_rgb(20, 30)).shape == (20, 30, 3)


def test_large_images_are_converted_a_band_at_a_time(monkeypatch):
    from uad_lite import image

    rgba = np.random.default_rng(3).integers(0, 256, (61, 17, 4), dtype=np.uint8)
    pil = Image.fromarray(rgba, "RGBA")
    whole = load_image(pil)
    monkeypatch.setattr(image, "BAND_PIXELS", 40)          # bands of two rows
    np.testing.assert_array_equal(load_image(pil), whole)
    np.testing.assert_array_equal(load_image(pil.convert("P")), load_image(pil.convert("P").convert("RGBA")))


def test_array_dtypes():
    rgb = _rgb()
    np.testing.assert_array_equal(load_image(rgb.astype(np.float32) / 255.0), rgb)
    np.testing.assert_array_equal(load_image(rgb.astype(np.uint16) * 257), rgb)
    gray = load_image(rgb[..., 0])
    assert gray.shape == (5, 7, 3) and (gray[..., 0] == gray[..., 2]).all()
    assert load_image(rgb[..., :1]).shape == (5, 7, 3)


@pytest.mark.parametrize("bad, message", [
    (np.zeros((0, 5, 3), np.uint8), "zero size"),
    (np.zeros((4, 5, 2), np.uint8), "shape"),
    (np.zeros((4, 5, 3, 1), np.uint8), "shape"),
    (np.zeros(5, np.uint8), "shape"),
    (np.zeros((4, 5, 3), np.int64), "dtype"),
    (np.zeros((4, 5, 3), bool), "dtype"),
    (np.full((4, 5, 3), 2.0), r"\[0, 1\]"),
    (np.full((4, 5, 3), np.nan), "NaN"),
    ("not an image object".encode(), "expected a path"),
    (12, "expected a path"),
])
def test_bad_arrays_and_objects(bad, message):
    with pytest.raises(ImageError, match=message):
        load_image(bad)


def test_bad_files(tmp_path):
    with pytest.raises(ImageError, match="not found"):
        load_image(tmp_path / "missing.jpg")
    with pytest.raises(ImageError, match="directory"):
        load_image(tmp_path)
    (tmp_path / "junk.jpg").write_bytes(b"\xff\xd8\xff\xe0 this is not really a jpeg")
    with pytest.raises(ImageError, match="cannot read"):
        load_image(tmp_path / "junk.jpg")
    Image.fromarray(_rgb(64, 64)).save(tmp_path / "cut.png")
    data = (tmp_path / "cut.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(ImageError, match="cannot read"):
        load_image(tmp_path / "cut.png")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(ImageError):
        load_image(tmp_path / "empty.png")


@pytest.mark.parametrize("kind", ["I;16", "F"])
def test_deep_and_float_images_are_converted_a_band_at_a_time(tmp_path, kind):
    """A 16-bit PNG and a float TIFF need no float64 copy of the whole image: numpy's peak stays near the
    output's own size (3 bytes a pixel), not many times the input's."""
    import tracemalloc

    side = 1500
    ramp = np.linspace(0, 1, side * side, dtype=np.float32).reshape(side, side)
    path = tmp_path / ("deep.png" if kind == "I;16" else "float.tif")
    Image.fromarray((ramp * 65535).astype(np.uint16) if kind == "I;16" else ramp).save(path)
    tracemalloc.start()
    try:
        out = load_image(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert out.shape == (side, side, 3) and out[0, 0, 0] == 0 and out[-1, -1, 0] == 255
    assert peak < 1.5 * out.nbytes, peak / out.nbytes


def test_a_fifo_is_refused_not_waited_on(tmp_path):
    import os

    os.mkfifo(tmp_path / "pipe.png")
    with pytest.raises(ImageError, match="not a regular file"):
        load_image(tmp_path / "pipe.png")
