"""Contact sheet of one annotated object: its views, its regions, and each instruction's map."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..errors import ConfigError
from ..maps import heat_overlay
from . import dataset as ds
from .regions import overlay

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
    """A PNG-ready image: row 1 the views, row 2 their regions, then one row per instruction."""
    meta = json.loads((folder / "meta.json").read_text())
    views = meta["views"][:max_views] if max_views else meta["views"]
    font = ImageFont.load_default(size=14)

    def thumb(img: Image.Image) -> Image.Image:
        return img.resize((THUMB, THUMB), Image.BILINEAR)

    rgbs = [np.asarray(Image.open(folder / v["rgb"]).convert("RGB")) for v in views]
    rows = [("views", [thumb(Image.fromarray(r)) for r in rgbs])]
    regions = [np.asarray(Image.open(folder / v["regions"]), np.int64) - 1 for v in views]
    legend = ", ".join(meta["regions"]["colours"])
    rows.append((f"regions ({meta['regions']['count']}): {legend}", [thumb(overlay(r, g, 0.7)) for r, g in zip(rgbs, regions)]))
    for ins in meta["instructions"]:
        maps = [np.asarray(Image.open(folder / ins["maps"][v["index"]]), np.float32) / ds.MAP_SCALE for v in views]
        label = f'"{ins["text"]}" -> {ins["colour"]}' + (f' (part: {ins["part"]})' if ins.get("part") else "")
        rows.append((label, [thumb(heat_overlay(r, m)) for r, m in zip(rgbs, maps)]))
    width = THUMB * len(views)
    sheet = Image.new("RGB", (width, LABEL + len(rows) * (THUMB + LABEL)), "white")
    draw = ImageDraw.Draw(sheet)
    draw.text((4, 3), f"{meta['id']}  ({meta['category']}, {meta['source']}, {meta['licence']})", fill="black", font=font)
    y = LABEL
    for label, images in rows:
        draw.text((4, y + 3), label, fill="black", font=font)
        for i, img in enumerate(images):
            sheet.paste(img, (i * THUMB, y + LABEL))
        y += THUMB + LABEL
    return sheet
