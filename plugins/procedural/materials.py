"""Materials of the procedural factory: colour families, surface finishes and procedural textures.

A :class:`Material` is what MuJoCo needs to draw a part: an RGBA colour, specular and shininess, and
optionally a texture image (procedural patterns, or texture images that registry packages ship).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Colour families as (low, high) RGB in [0, 1]; a sample is uniform in the box.
COLOURS = {
    "white": ((0.85, 0.85, 0.83), (0.98, 0.98, 0.97)),
    "cream": ((0.85, 0.78, 0.62), (0.97, 0.92, 0.80)),
    "black": ((0.03, 0.03, 0.03), (0.15, 0.15, 0.16)),
    "grey": ((0.35, 0.35, 0.36), (0.65, 0.65, 0.66)),
    "red": ((0.55, 0.05, 0.04), (0.90, 0.25, 0.18)),
    "orange": ((0.85, 0.40, 0.05), (1.00, 0.60, 0.20)),
    "yellow": ((0.85, 0.70, 0.10), (1.00, 0.90, 0.35)),
    "green": ((0.10, 0.40, 0.12), (0.45, 0.75, 0.35)),
    "blue": ((0.05, 0.15, 0.45), (0.35, 0.55, 0.90)),
    "pastel": ((0.65, 0.65, 0.65), (0.95, 0.95, 0.95)),
    "brown": ((0.30, 0.16, 0.07), (0.55, 0.35, 0.18)),
    "wood": ((0.45, 0.28, 0.12), (0.80, 0.60, 0.38)),
    "metal": ((0.55, 0.55, 0.57), (0.85, 0.85, 0.87)),
    "dark metal": ((0.15, 0.15, 0.16), (0.35, 0.35, 0.37)),
    "brass": ((0.65, 0.50, 0.20), (0.85, 0.70, 0.35)),
    "glass": ((0.70, 0.80, 0.80), (0.92, 0.97, 0.97)),
    "terracotta": ((0.55, 0.25, 0.12), (0.78, 0.42, 0.25)),
    "soil": ((0.14, 0.09, 0.05), (0.32, 0.22, 0.13)),
    "leaf": ((0.08, 0.30, 0.06), (0.30, 0.60, 0.20)),
}
FINISHES = {  # specular, shininess, reflectance
    "matte": (0.05, 0.1, 0.0),
    "satin": (0.3, 0.35, 0.0),
    "glossy": (0.6, 0.7, 0.05),
    "metallic": (0.9, 0.85, 0.15),
}
PATTERNS = ("stripes", "dots", "noise", "checker", "grain", "band")


@dataclass
class Material:
    rgba: tuple[float, float, float, float]
    specular: float = 0.3
    shininess: float = 0.4
    reflectance: float = 0.0
    texture: np.ndarray | None = None     # H x W x 3 uint8, applied through the part's (u, v)
    repeat: tuple[float, float] = (1.0, 1.0)

    @property
    def key(self) -> str:
        return f"{self.rgba}-{self.specular}-{self.shininess}-{id(self.texture) if self.texture is not None else 0}"


def colour(rng: np.random.Generator, family: str) -> np.ndarray:
    lo, hi = (np.asarray(c) for c in COLOURS[family])
    return lo + rng.random(3) * (hi - lo)


def material(rng: np.random.Generator, families, finish: str | None = None, pattern_share: float = 0.0,
             alpha: float = 1.0, textures: list[np.ndarray] | None = None) -> Material:
    """A material of a random family out of `families`, optionally with a pattern or a texture image."""
    family = families[rng.integers(len(families))] if not isinstance(families, str) else families
    rgb = colour(rng, family)
    finish = finish or ("matte", "satin", "glossy")[rng.integers(3)]
    spec, shine, refl = FINISHES[finish]
    texture, repeat = None, (1.0, 1.0)
    if rng.random() < pattern_share:
        if textures and rng.random() < 0.35:
            texture = textures[rng.integers(len(textures))]
            repeat = (float(rng.uniform(1, 4)), float(rng.uniform(1, 4)))
        else:
            texture = pattern(rng, rgb, PATTERNS[rng.integers(len(PATTERNS))])
            rgb = np.ones(3)   # the texture carries the colour
    return Material((*map(float, rgb), float(alpha)), spec, shine, refl, texture, repeat)


def pattern(rng: np.random.Generator, base: np.ndarray, kind: str, size: int = 128) -> np.ndarray:
    """A tileable procedural texture in two colours around `base`."""
    other = np.clip(base + rng.uniform(-0.5, 0.5, 3), 0, 1) if rng.random() < 0.6 else rng.random(3)
    u, v = np.meshgrid(np.arange(size) / size, np.arange(size) / size)
    if kind == "stripes":
        n = rng.integers(2, 9)
        t = (np.sin(2 * np.pi * n * (v if rng.random() < 0.5 else u)) > rng.uniform(-0.5, 0.5)).astype(float)
    elif kind == "dots":
        n = rng.integers(3, 9)
        t = ((((u * n) % 1 - 0.5) ** 2 + ((v * n) % 1 - 0.5) ** 2) < rng.uniform(0.02, 0.1)).astype(float)
    elif kind == "checker":
        n = rng.integers(2, 8)
        t = ((np.floor(u * n) + np.floor(v * n)) % 2).astype(float)
    elif kind == "grain":
        t = 0.5 + 0.5 * np.sin(2 * np.pi * (rng.integers(4, 12) * v + 0.6 * tileable_noise(rng, size)))
    elif kind == "band":
        lo = rng.uniform(0.2, 0.6)
        t = ((v > lo) & (v < lo + rng.uniform(0.1, 0.3))).astype(float)
    else:
        t = tileable_noise(rng, size)
    rgb = base * (1 - t[..., None]) + other * t[..., None]
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def tileable_noise(rng: np.random.Generator, size: int, octaves: int = 4) -> np.ndarray:
    """Smooth noise in [0, 1] that tiles (sums of random periodic sinusoids)."""
    u, v = np.meshgrid(np.arange(size) / size, np.arange(size) / size)
    out = np.zeros((size, size))
    for octave in range(octaves):
        f = 2 ** octave
        for _ in range(3):
            a, b = rng.integers(-f, f + 1, 2)
            out += np.sin(2 * np.pi * (a * u + b * v) + rng.uniform(0, 2 * np.pi)) / (octave + 1)
    out -= out.min()
    return out / max(out.max(), 1e-9)
