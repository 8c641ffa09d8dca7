"""``parts``: an offline provider that reads the asset's part labels instead of asking a VLM.

The part labels are the package's (assets split into named parts: a kettle's handle, a knife's blade,
a microwave's door) or, for unsplit assets of common categories, those of a geometric part labeller
(:mod:`uad_lite.plugins.part_labellers`: a bowl's inside and rim, a bottle's cap). Each part with a
template in `TASKS` / `CATEGORY_TASKS` becomes one instruction, mapped to the region (cluster) whose
points overlap that part's points best (intersection over union). Nothing here looks at the images:
the instructions are as good as the part labels.
"""

from __future__ import annotations

import numpy as np

from uad_lite.annotate.hookspecs import hookimpl
from uad_lite.errors import ConfigError, ProviderError

# part -> task template; "{category}" is the object's category name.
TASKS = {
    "handle": "handle of the {category} -- region to grasp and lift",
    "grip": "grip of the {category} -- region to hold",
    "knob": "knob of the {category} -- region to grip and turn",
    "button": "button of the {category} -- region to press",
    "switch": "switch of the {category} -- region to flip on or off",
    "lever": "lever of the {category} -- region to push or pull",
    "trigger": "trigger of the {category} -- region to squeeze",
    "lid": "lid of the {category} -- region to grasp and lift off",
    "cap": "cap of the {category} -- region to twist open",
    "cork": "cork of the {category} -- region to pull out",
    "spout": "spout of the {category} -- region to pour from",
    "nozzle": "nozzle of the {category} -- region to aim",
    "door": "door of the {category} -- region to push closed",
    "drawer": "front of the drawer of the {category} -- region to push closed",
    "blade": "blade of the {category} -- region to cut with",
    "head": "head of the {category} -- region to strike with",
    "rim": "rim of the {category} -- region to drink from",
    "burner": "burner of the {category} -- region to place a pot on",
    "bulb": "glass bulb of the {category} -- region to hold while screwing it in",
    "socket": "screw base of the {category} -- region to insert into the lamp socket",
    "screen": "screen of the {category} -- region to lift open",
    "window": "pane of the {category} -- region to push to slide it open",
    # parts that the geometric labellers name
    "inside": "inside of the {category} -- region to put things in",
    "neck": "neck of the {category} -- region to grasp and pour",
    "edge": "edge of the {category} -- region to grasp and lift",
    "surface": "top surface of the {category} -- region to place things on",
    "side": "side of the {category} -- region to grasp and hold",
    "tip": "tip of the {category} -- region to press against the work",
    "tube": "tube of the {category} -- region to squeeze",
}
FOOD = ("bowl", "pot", "pan", "saucepan", "wok", "ramekin", "casserole")
DRINK = ("cup", "mug", "glass", "tumbler", "goblet", "beaker", "jug", "pitcher")
BOXES = ("bin", "basket", "crate", "tray", "caddy", "drainer")
# (words in the category, part) -> a template that fits that kind of object better.
CATEGORY_TASKS = {
    (("door",), "door"): "panel of the {category} -- region to push open",
    (("drawer",), "drawer"): "front of the {category} -- region to push closed",
    (("lever",), "lever"): "arm of the {category} -- region to push or pull",
    (("doorknob",), "knob"): "round grip of the {category} -- region to grip and turn",
    (("press",), "handle"): "handle of the {category} -- region to push down",
    (("cabinet", "microwave", "fridge", "refrigerator", "oven", "stove", "door", "drawer", "window", "box", "safe"),
     "handle"):
        "handle of the {category} -- region to grasp and pull open",
    (("faucet", "tap"), "handle"): "handle of the {category} -- region to turn the water on",
    (("faucet", "tap"), "head"): "spout of the {category} -- region where the water comes out",
    (("faucet", "tap"), "spout"): "spout of the {category} -- region where the water comes out",
    (("scissors", "shears"), "handle"): "finger loops of the {category} -- region to hold and squeeze",
    (("laptop",), "top"): "screen of the {category} -- region to lift open",
    (FOOD, "inside"): "inside of the {category} -- region to fill with food",
    (DRINK, "inside"): "inside of the {category} -- region to pour liquid into",
    (("vase",), "inside"): "inside of the {category} -- region to put flowers in",
    (FOOD + ("jug", "pitcher"), "rim"): "rim of the {category} -- region to pour from",
    (BOXES, "rim"): "rim of the {category} -- region to grasp and carry",
    (("cup", "glass", "tumbler", "goblet", "beaker", "vase", "jar"), "outside"):
        "outside of the {category} -- region to grasp and hold",
    (("bottle", "flask"), "body"): "body of the {category} -- region to grasp and hold",
    (("can", "tin"), "lid"): "lid of the {category} -- region to pull open",
    (("plate", "saucer", "platter"), "surface"): "surface of the {category} -- region to put food on",
    (("toothbrush",), "head"): "bristle head of the {category} -- region to brush the teeth with",
    (("flashlight", "torch"), "head"): "head of the {category} -- region to point at what needs light",
    (("spoon", "ladle"), "head"): "bowl of the {category} -- region to scoop with",
    (("screwdriver",), "tip"): "tip of the {category} -- region to fit into the screw",
}


def task_for(part: str, category: str) -> str | None:
    """The instruction template of `part` on an object of `category` (None if the part has none)."""
    words = set(category.lower().split())
    for (cats, p), template in CATEGORY_TASKS.items():
        if p == part and words & set(cats):
            return template.format(category=category)
    template = TASKS.get(part)
    return template.format(category=category) if template else None


class PartsProvider:
    """Instructions from part names, regions by overlap; see the module docstring.

    `min_points`: a part needs at least this many points in the cloud to get an instruction.
    """

    name = "parts"

    def __init__(self, min_points: int = 20):
        self.min_points = int(min_points)
        if self.min_points < 1:
            raise ConfigError("parts: min_points must be at least 1")

    def skip_reason(self, asset, parts: list[str]) -> str | None:
        if not parts:
            return "parts: the asset is not split into named parts (and no geometric part rule fits its category)"
        if not any(task_for(p, asset.category) for p in parts):
            return f"parts: no task template for its parts ({', '.join(parts)})"
        return None

    def propose(self, request) -> dict[str, str]:
        if request.point_parts is None or request.point_regions is None or not request.parts:
            raise ProviderError("parts: the request carries no part labels")
        answer = {}
        regions = request.point_regions
        for index, part in enumerate(request.parts):
            instruction = task_for(part, request.category)
            in_part = request.point_parts == index
            if instruction is None or in_part.sum() < self.min_points:
                continue
            best, best_iou = None, 0.0
            for region in np.unique(regions):
                in_region = regions == region
                iou = (in_part & in_region).sum() / (in_part | in_region).sum()
                if iou > best_iou:
                    best, best_iou = int(region), float(iou)
            if best is not None:
                answer[instruction] = request.colours[best]
        if not answer:
            raise ProviderError("parts: no part with a task template is visible in the point cloud")
        return answer

    def target_part(self, instruction: str, request) -> str | None:
        """The part an instruction of this provider names."""
        for part in request.parts:
            if task_for(part, request.category) == instruction:
                return part
        return None


@hookimpl
def uad_lite_vlm_providers():
    return [PartsProvider]
