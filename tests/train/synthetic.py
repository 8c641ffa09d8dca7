"""A small annotation folder of synthetic objects, written with the annotation pipeline's own writer.

Each object is a coloured box with a darker "handle" bar; its instructions target the handle (map 1 on
the handle, 0.3 on the body) and the body (the reverse).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uad_lite.annotate import dataset as ds

SIZE = 64


def _views(seed: int, n_views: int):
    rng = np.random.default_rng(seed)
    colour = rng.integers(60, 220, 3)
    for v in range(n_views):
        rgb = np.full((SIZE, SIZE, 3), 255, np.uint8)
        parts = np.zeros((SIZE, SIZE), np.uint8)
        y0, x0 = 12 + v, 10 + 2 * v
        parts[y0:y0 + 30, x0:x0 + 30] = 1                # body
        parts[y0 + 8:y0 + 22, x0 + 30:x0 + 36] = 2       # handle
        rgb[parts == 1] = colour
        rgb[parts == 2] = colour // 3
        yield rgb, parts


def write_object(root: Path, index: int, category: str, n_views: int = 3) -> None:
    slug = f"synthetic__{category}{index}"
    writer = ds.ObjectWriter(root, slug)
    views, handle_maps, body_maps = [], [], []
    for v, (rgb, parts) in enumerate(_views(index, n_views)):
        depth = np.where(parts > 0, 5000, 0).astype(np.uint16)
        files = {key: writer.png(f"views/{v:02d}_{key}.png", arr) for key, arr in (
            ("rgb", rgb), ("depth", depth), ("mask", (parts > 0).astype(np.uint8) * 255), ("parts", parts),
            ("regions", parts))}
        views.append({"index": v, "cam_to_world": np.eye(4).tolist(), **files})
        handle = np.where(parts == 2, 1.0, np.where(parts == 1, 0.3, 0.0))
        body = np.where(parts == 1, 1.0, np.where(parts == 2, 0.3, 0.0))
        handle_maps.append(writer.png(f"maps/i00_v{v:02d}.png", ds.encode_map(handle)))
        body_maps.append(writer.png(f"maps/i01_v{v:02d}.png", ds.encode_map(body)))
    meta = {
        "format": ds.FORMAT, "format_version": ds.FORMAT_VERSION, "id": f"synthetic/{category}{index}",
        "slug": slug, "category": category, "source": "synthetic", "licence": "CC0", "parts": ["body", "handle"],
        "camera": {"intrinsics": np.eye(3).tolist(), "width": SIZE, "height": SIZE, "depth_scale": 1e-4},
        "views": views,
        "instructions": [
            {"index": 0, "text": f"handle of the {category} -- region to grasp", "part": "handle", "maps": handle_maps},
            {"index": 1, "text": f"body of the {category} -- region to hold", "part": "body", "maps": body_maps}],
    }
    writer.commit(meta)
    ds.append_manifest(root, meta)


def synthetic_annotations(root: Path, categories=("mug", "pan", "kettle", "jug"), per_category: int = 3) -> Path:
    for c, category in enumerate(categories):
        for k in range(per_category):
            write_object(root, c * 10 + k, category)
    return root
