"""Scene synthesis for training: rendered single objects pasted, several at a time, on real textures.

The annotation pipeline renders each object alone on an empty background, but the model is used on
cluttered real photos. Offline, the closest we get to the authors' "objects pasted on real backgrounds"
is this: floor, wall, table and fabric textures that registry packages ship (robosuite, metaworld,
gymnasium-robotics, libero assets) or procedural noise as the background, 1-4 objects at random scales,
positions, flips and colour shifts on top, and every instruction's target cut where a later object
occludes it. An instruction whose object is absent gets an all-zero target.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageEnhance

from ..annotate.assets import packaged_textures

@lru_cache(maxsize=256)
def _texture(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        im = im.convert("RGB")
        im.thumbnail((1024, 1024))
        return np.asarray(im)


@dataclass
class ObjectView:
    """One rendered view of one object with its affordance maps (instruction -> H x W in [0, 1])."""

    rgb: np.ndarray
    mask: np.ndarray
    maps: dict[str, np.ndarray]
    object_id: str
    category: str = ""


@dataclass
class Scene:
    rgb: np.ndarray                                # canvas, H x W x 3 uint8
    targets: dict[str, np.ndarray]                 # instruction -> H x W map in [0, 1]
    objects: list[str] = field(default_factory=list)


def fractal_noise(shape: tuple[int, int], rng: np.random.Generator, octaves: int = 5) -> np.ndarray:
    """Smooth random field in [0, 1]: a sum of upsampled white noise at halving scales."""
    h, w = shape
    field_ = np.zeros(shape, np.float32)
    for octave in range(octaves):
        cells = 2 ** (octave + 1)
        noise = rng.random((cells, max(2, cells * w // h))).astype(np.float32)
        up = np.asarray(Image.fromarray(noise, mode="F").resize((w, h), Image.BICUBIC))
        field_ += up / (2 ** octave)
    field_ -= field_.min()
    return field_ / max(float(field_.max()), 1e-6)


class Backgrounds:
    """Random backgrounds: crops of texture images, procedural noise, or a wall-over-table split of two."""

    def __init__(self, textures: list[Path] | None = None, texture_share: float = 0.7):
        self.textures = list(packaged_textures() if textures is None else textures)
        self.texture_share = texture_share if self.textures else 0.0

    def sample(self, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
        if rng.random() < 0.35:  # a tabletop: one surface above a horizon, another below
            h = shape[0]
            horizon = int(h * rng.uniform(0.2, 0.6))
            top, bottom = self._one((horizon, shape[1]), rng), self._one((h - horizon, shape[1]), rng)
            return np.concatenate([top, bottom], 0)
        return self._one(shape, rng)

    def _one(self, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
        h, w = shape
        if rng.random() < self.texture_share:
            tex = _texture(self.textures[rng.integers(len(self.textures))])
            scale = rng.uniform(0.5, 2.0)
            tw, th = max(w, int(w * scale)), max(h, int(h * scale))
            tex = np.asarray(Image.fromarray(tex).resize((tw, th), Image.BILINEAR))
            y, x = rng.integers(0, th - h + 1), rng.integers(0, tw - w + 1)
            out = tex[y:y + h, x:x + w].astype(np.float32)
            out = out * rng.uniform(0.6, 1.3) + rng.uniform(-30, 30, 3)
        else:
            base = rng.uniform(30, 230, 3)
            other = rng.uniform(30, 230, 3)
            t = fractal_noise(shape, rng)[..., None]
            out = base * (1 - t) + other * t + rng.normal(0, 4, (h, w, 1))
        return np.clip(out, 0, 255).astype(np.uint8)


def photometric(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A camera's look on a render: colour jitter, and at random a slight blur or JPEG compression."""
    from io import BytesIO

    from PIL import ImageFilter

    im = Image.fromarray(_jitter(rgb, rng))
    roll = rng.random()
    if roll < 0.3:
        im = im.filter(ImageFilter.GaussianBlur(float(rng.uniform(0.3, 1.2))))
    elif roll < 0.6:
        buffer = BytesIO()
        im.save(buffer, "JPEG", quality=int(rng.integers(35, 90)))
        im = Image.open(buffer).convert("RGB")
    return np.asarray(im)


def _jitter(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    im = Image.fromarray(rgb)
    for enhancer in (ImageEnhance.Brightness, ImageEnhance.Contrast, ImageEnhance.Color):
        im = enhancer(im).enhance(rng.uniform(0.7, 1.3))
    out = np.asarray(im).astype(np.float32) * rng.uniform(0.85, 1.15, 3)
    return np.clip(out, 0, 255).astype(np.uint8)


def _crop_to_object(view: ObjectView, margin: int = 2):
    ys, xs = np.nonzero(view.mask)
    if len(ys) == 0:
        return None
    y0, y1 = max(0, ys.min() - margin), min(view.mask.shape[0], ys.max() + 1 + margin)
    x0, x1 = max(0, xs.min() - margin), min(view.mask.shape[1], xs.max() + 1 + margin)
    return (slice(y0, y1), slice(x0, x1))


class SceneComposer:
    """Pastes object views onto a background canvas and carries their maps along.

    `size` is (height, width) of the canvas; each object's longer side becomes a random fraction
    `scale` of the canvas height.
    """

    def __init__(self, backgrounds: Backgrounds, size: tuple[int, int] = (336, 448),
                 scale: tuple[float, float] = (0.3, 0.9), augment: bool = True):
        self.backgrounds = backgrounds
        self.size = size
        self.scale = scale
        self.augment = augment  # False: the baseline without augmentation, each view as rendered, centred

    def compose(self, views: list[ObjectView], rng: np.random.Generator, negatives: list[str] = ()) -> Scene:
        h, w = self.size
        if self.augment:
            canvas = self.backgrounds.sample(self.size, rng).astype(np.uint8).copy()
        else:
            views = views[:1]
            canvas = np.empty((h, w, 3), np.uint8)
            canvas[:] = views[0].rgb[0, 0]  # the render's own background colour
        targets: dict[str, np.ndarray] = {}
        owner = np.full(self.size, -1, np.int32)     # which pasted object each pixel shows
        pasted: list[tuple[int, dict[str, np.ndarray]]] = []
        for index, view in enumerate(views):
            box = _crop_to_object(view)
            if box is None:
                continue
            rgb, mask = view.rgb[box], view.mask[box]
            maps = {k: m[box] for k, m in view.maps.items()}
            if self.augment and rng.random() < 0.5:
                rgb, mask = rgb[:, ::-1], mask[:, ::-1]
                maps = {k: m[:, ::-1] for k, m in maps.items()}
            longest = max(rgb.shape[:2])
            factor = (rng.uniform(*self.scale) if self.augment else 0.85) * h / longest
            oh, ow = max(2, int(rgb.shape[0] * factor)), max(2, int(rgb.shape[1] * factor))
            oh, ow = min(oh, h), min(ow, w)
            rgb = np.asarray(Image.fromarray(np.ascontiguousarray(rgb)).resize((ow, oh), Image.BILINEAR))
            if self.augment:
                rgb = _jitter(rgb, rng)
            mask = np.asarray(Image.fromarray(np.ascontiguousarray(mask).astype(np.uint8) * 255)
                              .resize((ow, oh), Image.BILINEAR)) > 127
            maps = {k: np.asarray(Image.fromarray(np.ascontiguousarray(m, np.float32), mode="F")
                                  .resize((ow, oh), Image.BILINEAR)) for k, m in maps.items()}
            y, x = (rng.integers(0, h - oh + 1), rng.integers(0, w - ow + 1)) if self.augment else ((h - oh) // 2, (w - ow) // 2)
            region = (slice(y, y + oh), slice(x, x + ow))
            canvas[region][mask] = rgb[mask]
            owner[region][mask] = index
            full_maps = {}
            for k, m in maps.items():
                full = np.zeros(self.size, np.float32)
                full[region] = np.where(mask, m, 0.0)
                full_maps[k] = full
            pasted.append((index, full_maps))
        for index, maps in pasted:
            visible = owner == index
            for k, m in maps.items():
                t = np.where(visible, m, 0.0).astype(np.float32)
                targets[k] = np.maximum(targets[k], t) if k in targets else t
        for k in negatives:
            targets.setdefault(k, np.zeros(self.size, np.float32))
        return Scene(canvas, targets, [views[i].object_id for i, _ in pasted])
