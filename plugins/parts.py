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

# part -> task phrasings; "{category}" is the object's category name. The first of each is the
# paper-style "part -- region to act" template that the single-object pipeline asks by default; the rest
# say the same with other words or as a question, so that a head trained on them follows free wording.
TASKS = {
    "handle": ("handle of the {category} -- region to grasp and lift", "handle of the {category} -- region to hold",
               "the {category}'s handle -- where to grip it",
               "Where should a hand hold the {category} to pick it up?"),
    "grip": ("grip of the {category} -- region to hold", "Which part of the {category} is held in the hand?"),
    "knob": ("knob of the {category} -- region to grip and turn", "knob of the {category} -- region to twist",
             "Which part of the {category} do you turn?"),
    "button": ("button of the {category} -- region to press", "buttons of the {category} -- region to push",
               "Where do you press to operate the {category}?"),
    "switch": ("switch of the {category} -- region to flip on or off",),
    "lever": ("lever of the {category} -- region to push or pull",),
    "trigger": ("trigger of the {category} -- region to squeeze",),
    "lid": ("lid of the {category} -- region to grasp and lift off", "lid of the {category} -- region to open",
            "the top cover of the {category} -- region to take off", "What part of the {category} comes off to open it?"),
    "cap": ("cap of the {category} -- region to twist open", "cap of the {category} -- region to screw off",
            "the {category}'s cap -- region to turn to open it", "Which part of the {category} is twisted to open it?"),
    "cork": ("cork of the {category} -- region to pull out",),
    "spout": ("spout of the {category} -- region to pour from", "spout of the {category} -- where the liquid comes out",
              "Which part of the {category} does the liquid flow out of?"),
    "nozzle": ("nozzle of the {category} -- region to aim",),
    "door": ("door of the {category} -- region to push closed", "door of the {category} -- region to swing open",
             "Which part of the {category} opens to reach inside?"),
    "drawer": ("front of the drawer of the {category} -- region to push closed",),
    "blade": ("blade of the {category} -- region to cut with", "the sharp blade of the {category} -- region that cuts",
              "Which part of the {category} does the cutting?", "cutting edge of the {category}",
              "What part of the {category} slices things?"),
    "head": ("head of the {category} -- region to strike with", "head of the {category} -- region that hits the nail",
             "Which part of the {category} strikes?", "the heavy end of the {category} -- region to pound with",
             "face of the {category} -- where it hits", "What part of the {category} do you hit things with?"),
    "neck": ("neck of the {category} -- region to grasp and pour", "neck of the {category} -- narrow region to hold",
             "Where is the narrow top of the {category} held when pouring?"),
    "rim": ("rim of the {category} -- region to drink from", "rim of the {category} -- the top edge",
            "Where do your lips touch the {category}?"),
    "burner": ("burner of the {category} -- region to place a pot on",),
    "bulb": ("glass bulb of the {category} -- region to hold while screwing it in",),
    "socket": ("screw base of the {category} -- region to insert into the lamp socket",),
    "screen": ("screen of the {category} -- region to lift open", "screen of the {category} -- region that shows the picture",
               "Which part of the {category} do you look at?"),
    "window": ("pane of the {category} -- region to push to slide it open",),
    "keyboard": ("keyboard of the {category} -- region to type on", "keys of the {category} -- region to press",
                 "Where do you type on the {category}?"),
    "tines": ("tines of the {category} -- region to pierce food with", "prongs of the {category} -- region to spear food",
              "Which part of the {category} goes into the food?"),
    "soil": ("soil of the {category} -- region to water", "soil in the {category} -- region to pour water onto",
             "Where should the water go when watering the {category}?"),
    "leaves": ("leaves of the {category} -- region to trim", "green leaves of the {category}",
               "Which part of the {category} is green and leafy?"),
    "root": ("body of the {category} -- region to grasp and lift", "the orange root of the {category} -- region to hold",
             "Where do you hold the {category} to pick it up?"),
    "stem": ("stem of the {category} -- region to hold", "stem of the {category} -- thin region to pinch",
             "Which thin part of the {category} do you hold?"),
    "saucer": ("saucer of the {category} -- region to set down", "the small plate under the {category}",
               "Which part sits under the {category}?"),
    # parts that the geometric labellers name
    "inside": ("inside of the {category} -- region to put things in", "inside of the {category} -- region to fill",
               "the hollow inside of the {category}", "What part of the {category} holds its contents?"),
    "edge": ("edge of the {category} -- region to grasp and lift",),
    "surface": ("top surface of the {category} -- region to place things on",
                "top surface of the {category} -- region to set food on", "Where do you put things on the {category}?"),
    "side": ("side of the {category} -- region to grasp and hold",),
    "tip": ("tip of the {category} -- region to press against the work", "tip of the {category} -- region to fit into the screw",
            "Which end of the {category} touches the work?"),
    "tube": ("tube of the {category} -- region to squeeze",),
}
FOOD = ("bowl", "pot", "pan", "saucepan", "wok", "ramekin", "casserole")
DRINK = ("cup", "mug", "glass", "tumbler", "goblet", "beaker", "jug", "pitcher")
BOXES = ("bin", "basket", "crate", "tray", "caddy", "drainer")
OPENS = ("cabinet", "microwave", "fridge", "refrigerator", "oven", "stove", "door", "drawer", "window", "box", "safe")
# (words in the category, part) -> phrasings that fit that kind of object better.
CATEGORY_TASKS = {
    (("door",), "door"): ("panel of the {category} -- region to push open",),
    (("drawer",), "drawer"): ("front of the {category} -- region to push closed", "front panel of the {category} -- region to push shut"),
    (("lever",), "lever"): ("arm of the {category} -- region to push or pull",),
    (("doorknob",), "knob"): ("round grip of the {category} -- region to grip and turn",),
    (("press",), "handle"): ("handle of the {category} -- region to push down",),
    (OPENS, "handle"): ("handle of the {category} -- region to grasp and pull open",
                        "handle of the {category} -- region to pull", "the {category}'s pull -- where to grab to open it",
                        "Where do you grab the {category} to open it?"),
    (OPENS, "door"): ("door of the {category} -- region to swing open", "door of the {category} -- region to push closed",
                      "Which part of the {category} swings open?"),
    (("faucet", "tap"), "handle"): ("handle of the {category} -- region to turn the water on",
                                    "lever of the {category} -- region to move to change the water",
                                    "Which part of the {category} do you turn for water?"),
    (("faucet", "tap"), "head"): ("spout of the {category} -- region where the water comes out",),
    (("faucet", "tap"), "spout"): ("spout of the {category} -- region where the water comes out",
                                   "spout of the {category} -- region to hold a glass under",
                                   "Where does the water leave the {category}?"),
    (("scissors", "shears"), "handle"): ("finger loops of the {category} -- region to hold and squeeze",
                                         "loops of the {category} -- region to put fingers through",
                                         "Where do the fingers go on the {category}?"),
    (("laptop",), "top"): ("screen of the {category} -- region to lift open",),
    (FOOD, "inside"): ("inside of the {category} -- region to fill with food", "inside of the {category} -- region to cook in",
                       "the inside of the {category} -- where the food goes", "Which part of the {category} holds the food?"),
    (DRINK, "inside"): ("inside of the {category} -- region to pour liquid into",
                        "inside of the {category} -- region that holds the drink",
                        "the inside of the {category} -- where the liquid goes", "Which part of the {category} holds the drink?"),
    (("sink", "basin"), "inside"): ("basin of the {category} -- region to wash dishes in",
                                    "inside of the {category} -- region that catches the water",
                                    "Where does the water collect in the {category}?"),
    (("vase",), "inside"): ("inside of the {category} -- region to put flowers in",),
    (FOOD + ("jug", "pitcher"), "rim"): ("rim of the {category} -- region to pour from",
                                         "edge of the {category} -- region to pour over"),
    (BOXES, "rim"): ("rim of the {category} -- region to grasp and carry",),
    (("cup", "glass", "tumbler", "goblet", "beaker", "vase", "jar"), "outside"):
        ("outside of the {category} -- region to grasp and hold",),
    (("bottle", "flask", "can", "jar"), "body"): ("body of the {category} -- region to grasp and hold",
                                                   "body of the {category} -- region to wrap a hand around",
                                                   "Where do you hold the {category} to carry it?"),
    (("apple", "orange", "banana", "lemon", "pear", "fruit"), "body"): ("the {category} -- region to grasp and pick up",
                                                                         "body of the {category} -- region to hold",
                                                                         "Where do you take hold of the {category}?"),
    (("can", "tin"), "lid"): ("lid of the {category} -- region to pull open", "top of the {category} -- region to open"),
    (("plate", "saucer", "platter"), "surface"): ("surface of the {category} -- region to put food on",
                                                  "top of the {category} -- region to serve food on",
                                                  "Where does the food go on the {category}?"),
    (("toothbrush",), "head"): ("bristle head of the {category} -- region to brush the teeth with",
                                "bristles of the {category} -- region to put toothpaste on"),
    (("flashlight", "torch"), "head"): ("head of the {category} -- region to point at what needs light",),
    (("spoon", "ladle"), "head"): ("bowl of the {category} -- region to scoop with", "bowl of the {category} -- region to hold soup",
                                   "Which part of the {category} scoops?", "head of the {category} -- the end that scoops",
                                   "scoop of the {category} -- region to take up food with",
                                   "What part of the {category} holds the food you scoop?"),
    (("spatula",), "head"): ("blade of the {category} -- region to flip food with", "flat end of the {category} -- region to slide under food",
                             "Which part of the {category} goes under the food?", "head of the {category} -- region that lifts food",
                             "the flat blade of the {category} -- region that carries the food",
                             "What part of the {category} do you turn pancakes with?"),
    (("screwdriver",), "tip"): ("tip of the {category} -- region to fit into the screw",
                                "shaft of the {category} -- region that turns the screw"),
    (("potted", "plant"), "pot"): ("pot of the {category} -- region to grasp and carry", "flower pot of the {category} -- region to lift"),
}


def phrasings(part: str, category: str) -> tuple[str, ...]:
    """Every phrasing of the task of `part` on an object of `category` (empty if the part has none)."""
    words = set(category.lower().split())
    for (cats, p), options in CATEGORY_TASKS.items():
        if p == part and words & set(cats):
            return tuple(o.format(category=category) for o in options)
    return tuple(o.format(category=category) for o in TASKS.get(part, ()))


def task_for(part: str, category: str) -> str | None:
    """The instruction template of `part` on an object of `category` (None if the part has none)."""
    options = phrasings(part, category)
    return options[0] if options else None


class PartsProvider:
    """Instructions from part names, regions by overlap; see the module docstring.

    `min_points`: a part needs at least this many points in the cloud to get an instruction.
    `phrasings`: how many phrasings of each part's task to propose (default 1, the template).
    """

    name = "parts"

    def __init__(self, min_points: int = 20, phrasings: int = 1):
        self.min_points, self.phrasings = int(min_points), int(phrasings)
        if self.min_points < 1:
            raise ConfigError("parts: min_points must be at least 1")
        if self.phrasings < 1:
            raise ConfigError("parts: phrasings must be at least 1")

    def instructions(self, category: str, part: str) -> list[str]:
        """Every phrasing of the task of `part` on a `category` (empty when the part has no task)."""
        return list(phrasings(part, category))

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
            options = phrasings(part, request.category)[:self.phrasings]
            in_part = request.point_parts == index
            if not options or in_part.sum() < self.min_points:
                continue
            best, best_iou = None, 0.0
            for region in np.unique(regions):
                in_region = regions == region
                iou = (in_part & in_region).sum() / (in_part | in_region).sum()
                if iou > best_iou:
                    best, best_iou = int(region), float(iou)
            if best is not None:
                answer.update({instruction: request.colours[best] for instruction in options})
        if not answer:
            raise ProviderError("parts: no part with a task template is visible in the point cloud")
        return answer

    def target_part(self, instruction: str, request) -> str | None:
        """The part an instruction of this provider names."""
        for part in request.parts:
            if instruction in phrasings(part, request.category):
                return part
        return None


@hookimpl
def uad_lite_vlm_providers():
    return [PartsProvider]
