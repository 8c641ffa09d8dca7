"""Builders of tiny evaluation datasets: a mask dataset with splits and an AGD20K-shaped folder."""

import json
from pathlib import Path

import numpy as np
from PIL import Image

DEV_SET = Path(__file__).resolve().parents[3] / "shared" / "eval" / "roboafford-dev"


def scene(width: int, height: int, box: tuple[int, int, int, int], seed: int) -> np.ndarray:
    """A textured background with a bright box (x0, y0, x1, y1): an object to find."""
    rng = np.random.default_rng(seed)
    rgb = (rng.random((height, width, 3)) * 60 + np.linspace(40, 120, width)[None, :, None]).astype(np.uint8)
    x0, y0, x1, y1 = box
    rgb[y0:y1, x0:x1] = (230, 190, 40)
    return rgb


def box_mask(width: int, height: int, box: tuple[int, int, int, int]) -> np.ndarray:
    mask = np.zeros((height, width), np.uint8)
    x0, y0, x1, y1 = box
    mask[y0:y1, x0:x1] = 255
    return mask


def make_mask_dataset(root: Path, rows: list[dict] | None = None) -> Path:
    """Three images, four rows in two splits (two rows share an image), the RoboAfford layout."""
    (root / "images").mkdir(parents=True)
    (root / "masks").mkdir()
    boxes = {"a": (8, 6, 24, 18), "b": (30, 20, 50, 40), "c": (4, 30, 20, 44)}
    for seed, (name, box) in enumerate(boxes.items()):
        Image.fromarray(scene(56, 48, box, seed)).save(root / "images" / f"{name}.png")
        Image.fromarray(box_mask(56, 48, box)).save(root / "masks" / f"{name}.png")
    Image.fromarray(box_mask(56, 48, (40, 4, 52, 12))).save(root / "masks" / "a2.png")
    if rows is None:
        rows = [
            {"image": "images/a.png", "mask": "masks/a.png", "question": "Where is the box?",
             "instruction": "yellow box -- region to grasp", "split": "novel_instance"},
            {"image": "images/a.png", "mask": "masks/a2.png", "question": "Where is the corner?",
             "instruction": "top right corner -- region to touch", "split": "novel_instance"},
            {"image": "images/b.png", "mask": "masks/b.png", "question": "Which part can be lifted?",
             "instruction": "yellow box -- region to lift", "split": "novel_category"},
            {"image": "images/c.png", "mask": "masks/c.png", "question": "Which part is yellow?",
             "instruction": "yellow box -- region to push", "split": "novel_category"},
        ]
    (root / "annotations.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return root


def make_agd20k(root: Path) -> Path:
    """AGD20K as distributed, in miniature: Seen and Unseen test splits, one image without GT."""
    layout = {"Seen": [("hold", "cup", "cup_001"), ("hold", "cup", "cup_002"), ("sit_on", "bench", "bench_001")],
              "Unseen": [("hit", "axe", "axe_001"), ("take_photo", "camera", "camera_001")]}
    for split, entries in layout.items():
        for seed, (action, obj, stem) in enumerate(entries):
            box = (6 + 4 * seed, 8, 30 + 4 * seed, 30)
            ego = root / split / "testset" / "egocentric" / action / obj
            gt = root / split / "testset" / "GT" / action / obj
            ego.mkdir(parents=True, exist_ok=True)
            gt.mkdir(parents=True, exist_ok=True)
            Image.fromarray(scene(60, 44, box, seed)).save(ego / f"{stem}.jpg", quality=95)
            yy, xx = np.mgrid[0:44, 0:60]
            cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
            heat = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 6.0 ** 2))
            Image.fromarray((heat * 255).astype(np.uint8)).save(gt / f"{stem}.png")
    Image.fromarray(scene(60, 44, (1, 1, 9, 9), 9)).save(
        root / "Unseen" / "testset" / "egocentric" / "hit" / "axe" / "axe_no_gt.jpg")
    return root

