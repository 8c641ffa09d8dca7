"""How well a bundle's affordance maps single out each step's part in a task's scenes, without any policy.

The affordance policy sees its scene only through these maps, so a map that misses the part caps it whatever the
policy learns. For each of `scenes` seeded scenes of a setting (the evaluation's episode seeds), at the first
frame, the map of every step's instruction is computed as the policy's observation computes it (per object crop,
see `observations`) and scored against the ground-truth mask of the step's part, over the object pixels (inside
the workspace box, off the robot):

- ``auc``: ROC AUC of the map as a classifier of the part's pixels (0.5: no information);
- ``top_precision``: the share of the map's top `TOP_FRACTION` of pixels that lie on the part;
- ``peak_hit``: whether the map's maximum lies on the part;
- ``chance``: the part's share of the object pixels, what a map without information scores on ``top_precision``.

Each is a mean over the scenes in which the part is visible. It takes seconds per scene, against hours for the
policy study, so a new bundle can be judged on the study's scenes before any policy is trained on it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ... import errors, metrics
from .observations import CAMERA_SIZE, BackboneViews, affordance_channel, bundle_summary, camera_arrays, object_mask

TOP_FRACTION = 0.05
SCORES = ("auc", "top_precision", "peak_hit", "chance")


def score_map(affordance: np.ndarray, part: np.ndarray, objects: np.ndarray) -> dict[str, float] | None:
    """Scores of one step's maps (V, H, W) against its part mask (V, H, W) over the `objects` pixels; None if
    the part is not among them or covers all of them."""
    objects = np.asarray(objects, bool)
    pred, mask = np.asarray(affordance, np.float64)[objects][None], np.asarray(part, bool)[objects][None]
    if not mask.any() or mask.all():
        return None
    return {"auc": metrics.auc(pred, mask), "top_precision": metrics.top_precision(pred, mask, TOP_FRACTION),
            "peak_hit": metrics.peak_hit(pred, mask), "chance": float(mask.mean())}


def map_quality(task: str, setting: str, scenes: int = 6, seed: int = 0, bundle=None, threads: int = 1,
                sheet: Path | None = None, progress: bool = False) -> dict:
    """Mean scores (see the module docstring) of the maps of each step's instruction over `scenes` scenes of
    `task` in `setting` (episode seeds `seed` ..). With `sheet`, a PNG of the first scene: per step a row of
    camera images with the part tinted red and a row of the maps as the policy sees them (robot and
    out-of-workspace pixels cleared, each step scaled to its maximum).

    Returns ``{"task", "setting", "scenes", "seed", "bundle", "steps": [{"instruction", "part", "scored",
    "auc", "top_precision", "peak_hit", "chance"}, ...]}``.
    """
    import uad_lite

    from .. import make
    from ..tasks import get_task

    task_def = get_task(task)
    task_def.check_setting(setting)
    if scenes < 1:
        raise errors.ConfigError(f"scenes must be at least 1, got {scenes}")
    if sheet is not None and Path(sheet).suffix.lower() != ".png":
        raise errors.ConfigError(f"the sheet is written as a PNG: give a .png path, got {sheet}")
    model = uad_lite.load(bundle, num_threads=threads)
    views = BackboneViews(model)
    env = make(task, setting, camera_size=CAMERA_SIZE, robot_masks=True)
    steps = list(dict.fromkeys(env.scene.steps))  # each distinct (instruction, part) once
    scores = {step: [] for step in steps}
    rows = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=scenes, desc=f"maps {task}/{setting}", unit="scene")
    try:
        for s in range(seed, seed + scenes):
            obs, _ = env.reset(seed=s)
            rgb, xyz, _, valid, robot = camera_arrays(obs, env.camera_names, task_def.workspace.low,
                                                      task_def.workspace.high)
            objects = object_mask(valid, robot)
            for step in steps:
                part = np.stack(list(env.part_masks(step.part).values()))
                affordance = views.affordance(rgb, objects, xyz, step.instruction)
                score = score_map(affordance, part, objects)
                if score is not None:
                    scores[step].append(score)
                if sheet is not None and s == seed:
                    shown = (affordance_channel(affordance, robot, valid)[:, 0] + 1.0) / 2.0
                    rows.append((rgb, part & objects, shown))
            if bar is not None:
                bar.update(1)
    finally:
        env.close()
        if bar is not None:
            bar.close()
    if sheet is not None:
        _save_sheet(rows, Path(sheet))
    out_steps = []
    for step in steps:
        got = scores[step]
        mean = {k: (round(float(np.mean([g[k] for g in got])), 3) if got else None) for k in SCORES}
        out_steps.append({"instruction": step.instruction, "part": step.part, "scored": len(got), **mean})
    return {"task": task, "setting": setting, "scenes": scenes, "seed": seed,
            "bundle": bundle_summary(model.bundle),
            "steps": out_steps}


def _save_sheet(rows: list, path: Path) -> None:
    from PIL import Image

    from ..demos import contact_sheet

    images, masks = [], []
    for rgb, part, shown in rows:
        images += [rgb, np.repeat((255 * shown[..., None]).astype(np.uint8), 3, axis=-1)]
        masks += [part, np.zeros_like(part)]
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(contact_sheet(np.stack(images), np.stack(masks))).save(path)


def format_table(result: dict) -> str:
    """A Markdown table of one `map_quality` result, a row per step."""
    lines = [f"{result['task']} / {result['setting']} ({result['scenes']} scenes, bundle {result['bundle']['name']})",
             "", "| instruction | scenes | AUC | top 5 % on part | peak on part | chance |",
             "|---|---|---|---|---|---|"]
    for s in result["steps"]:
        cells = ["-" if s[k] is None else f"{s[k]:.2f}" for k in SCORES]
        lines.append(f"| {s['instruction']} | {s['scored']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
