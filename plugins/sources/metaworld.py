"""``metaworld``: Meta-World's object models (MIT), part-split primitives and meshes (hammer
head/handle, drawer handle, faucet handle, thermos cap/handle, coffee machine button ...)."""

from __future__ import annotations

from ._base import PackageSource

SCENE_BODIES = ("tablelink", "RetainingWall")
# file stem -> (category, renames of derived part names)
OBJECTS = {
    "assembly_peg": ("nut with handle", {}),
    "basketball": ("basketball", {}),
    "basketballhoop": ("basketball hoop", {}),
    "binA": ("bin", {}),
    "block": ("block", {}),
    "block_cyl": ("cylinder", {}),
    "box": ("box", {}),
    "buttonbox": ("button box", {"rim": "body", "top": "body"}),
    "club": ("golf club", {}),
    "coffeemachine": ("coffee machine", {}),
    "dial": ("dial", {"head": "knob"}),
    "doorlockA": ("door with lock", {}),
    "doorlockB": ("door with latch", {}),
    "drawer": ("drawer", {}),
    "faucet": ("faucet", {"head": "spout"}),
    "hammer": ("hammer", {}),
    "hammerblock": ("nail box", {}),
    "handle_press": ("handle press", {"grip": "handle", "lever": "handle"}),
    "laptop": ("laptop", {"top": "screen", "hinge": "base"}),
    "lever": ("lever", {"handle": "lever"}),
    "mug": ("mug", {}),
    "plug": ("plug", {}),
    "puck": ("puck", {}),
    "shelf": ("shelf", {}),
    "soccer_ball": ("soccer ball", {}),
    "soccer_goal": ("soccer goal", {}),
    "stick": ("stick", {}),
    "thermos": ("thermos", {}),
    "window": ("window", {}),
    "window_horiz": ("sliding window", {}),
}


class MetaWorldSource(PackageSource):
    name = "metaworld"
    package = "metaworld"
    distribution = "metaworld"
    licence = "MIT"
    description = "Meta-World object models (MJCF, part-split)"

    def assets(self):
        return [self.asset(stem, category, f"assets/objects/{stem}.xml", exclude=SCENE_BODIES,
                           rename=tuple(rename.items()))
                for stem, (category, rename) in OBJECTS.items()]
