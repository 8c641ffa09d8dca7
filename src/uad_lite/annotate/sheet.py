"""Contact sheet of one annotated object: its views, its regions, and each instruction's map."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..errors import ConfigError
from ..maps import heat_overlay
from . import dataset as ds
from .regions import COLOUR_NAMES, overlay

THUMB = 160
LABEL = 22


def find_object(root: Path, name: str) -> Path:
    """The folder of object `name` (its id or slug) in an annotation folder."""
    root = Path(root)
    for meta in ds.finished_metas(root):
        if name in (meta["id"], meta["slug"]):
            return root / ds.OBJECTS / meta["slug"]
    failed = root / ds.FAILED / f"{name.replace('/', '__')}.json"
    if failed.is_file():
        raise ConfigError(f"{name} failed: {json.loads(failed.read_text())['reason']}")
    raise ConfigError(f"no finished object {name!r} in {root}")


def contact_sheet(folder: Path, max_views: int | None = None) -> Image.Image:
    """A PNG-ready image: the views, their regions, their parts (when known), then one row per
    instruction with its map."""
    meta = json.loads((folder / "meta.json").read_text())
    views = meta["views"][:max_views] if max_views else meta["views"]
    rgbs = [np.asarray(Image.open(folder / v["rgb"]).convert("RGB")) for v in views]
    rows = [("views", [thumb(Image.fromarray(r)) for r in rgbs])]
    regions = [np.asarray(Image.open(folder / v["regions"]), np.int64) - 1 for v in views]
    legend = ", ".join(meta["regions"]["colours"])
    rows.append((f"regions ({meta['regions']['count']}): {legend}", [thumb(overlay(r, g, 0.7)) for r, g in zip(rgbs, regions)]))
    if meta.get("named_parts"):
        parts = [np.asarray(Image.open(folder / v["parts"]), np.int64) - 1 for v in views]
        source = meta.get("part_source") or "asset"
        rows.append((f"parts ({source}): {part_legend(meta['parts'])}",
                     [thumb(overlay(r, p, 0.7)) for r, p in zip(rgbs, parts)]))
    for ins in meta["instructions"]:
        maps = [np.asarray(Image.open(folder / ins["maps"][v["index"]]), np.float32) / ds.MAP_SCALE for v in views]
        label = f'"{ins["text"]}" -> {ins["colour"]}' + (f' (part: {ins["part"]})' if ins.get("part") else "")
        rows.append((label, [thumb(heat_overlay(r, m)) for r, m in zip(rgbs, maps)]))
    return _grid(f"{meta['id']}  ({meta['category']}, {meta['source']}, {meta['licence']})", rows)


def part_legend(parts: list[str]) -> str:
    """"outside = Red, inside = Green, ...": the colour each part has in part overlays."""
    return ", ".join(f"{p} = {c}" for p, c in zip(parts, COLOUR_NAMES))


def parts_sheet(title: str, rgbs: np.ndarray, parts: np.ndarray, names: list[str]) -> Image.Image:
    """Views and their part labels (-1 background, i = names[i]) coloured with the palette."""
    return _grid(title, [("views", [thumb(Image.fromarray(r)) for r in rgbs]),
                         (f"parts: {part_legend(names)}", [thumb(overlay(r, p, 0.7)) for r, p in zip(rgbs, parts)])])


def thumb(img: Image.Image) -> Image.Image:
    return img.resize((THUMB, THUMB), Image.BILINEAR)


def _grid(title: str, rows: list[tuple[str, list[Image.Image]]]) -> Image.Image:
    font = ImageFont.load_default(size=14)
    width = THUMB * max(len(images) for _, images in rows)
    sheet = Image.new("RGB", (width, LABEL + len(rows) * (THUMB + LABEL)), "white")
    draw = ImageDraw.Draw(sheet)
    draw.text((4, 3), title, fill="black", font=font)
    y = LABEL
    for label, images in rows:
        draw.text((4, y + 3), label, fill="black", font=font)
        for i, img in enumerate(images):
            sheet.paste(img, (i * THUMB, y + LABEL))
        y += THUMB + LABEL
    return sheet
