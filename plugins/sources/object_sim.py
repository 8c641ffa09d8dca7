"""``object_sim``: the 57 daily objects of vikashplus/object_sim (Apache-2.0; Dasari, Gupta, Kumar,
ICRA 2023), untextured MJCF + STL; knife, hammer, scissors and lightbulb are split into parts.

Not a registry package: clone the repository and pass ``path=`` (or set ``$UAD_LITE_OBJECT_SIM``)."""

from __future__ import annotations

import os
from pathlib import Path

from uad_lite.annotate.assets import Asset, humanize
from uad_lite.errors import ConfigError

CATEGORIES = {
    "alarmclock": "alarm clock", "coffeemug": "coffee mug", "cubelarge": "cube", "cubemedium": "cube",
    "cubemiddle": "cube", "cubesmall": "cube", "cylinderlarge": "cylinder", "cylindermedium": "cylinder",
    "cylindersmall": "cylinder", "doorknob": "doorknob", "eyeglasses": "eyeglasses", "fryingpan": "frying pan",
    "gamecontroller": "game controller", "piggybank": "piggy bank", "pyramidlarge": "pyramid",
    "pyramidmedium": "pyramid", "pyramidsmall": "pyramid", "rubberduck": "rubber duck", "duck": "toy duck",
    "spherelarge": "ball", "spheremedium": "ball", "spheresmall": "ball", "stanfordbunny": "toy bunny",
    "toruslarge": "torus", "torusmedium": "torus", "torussmall": "torus", "waterbottle": "water bottle",
    "wineglass": "wine glass", "wristwatch": "wristwatch", "airplane": "toy airplane", "train": "toy train",
    "elephant": "toy elephant", "phone": "phone",
}
SKIP = {"human", "hand"}     # figures, not objects to manipulate
RENAMES = {"hammer": {"neck": "handle"}, "scissors": {"head": "handle", "stem": "blade"},
           "lightbulb": {"head": "bulb"}}


class ObjectSimSource:
    name = "object_sim"
    licence = "Apache-2.0"
    description = "vikashplus/object_sim daily objects (MJCF + STL; a local clone)"

    def __init__(self, path: str | None = None):
        self.path = Path(path or os.environ.get("UAD_LITE_OBJECT_SIM", "")).expanduser() if (path or os.environ.get("UAD_LITE_OBJECT_SIM")) else None

    def unavailable(self) -> str | None:
        if self.path is None:
            return "no object_sim folder: clone vikashplus/object_sim and pass --source-option path=DIR"
        if not self.path.is_dir():
            return f"object_sim folder {self.path} does not exist"
        return None

    def assets(self) -> list[Asset]:
        reason = self.unavailable()
        if reason:
            raise ConfigError(reason)
        out = []
        for folder in sorted(p for p in self.path.iterdir() if (p / "object.xml").is_file()):
            if folder.name in SKIP:
                continue
            out.append(Asset(id=f"object_sim/{folder.name}", category=CATEGORIES.get(folder.name, humanize(folder.name)),
                             source=self.name, licence=self.licence,
                             origin=f"vikashplus/object_sim: {folder.name}/object.xml",
                             model=str(folder / "object.xml"), rename=tuple(RENAMES.get(folder.name, {}).items())))
        return out
