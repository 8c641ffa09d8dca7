"""``adroit``: the task objects of gymnasium-robotics' Adroit hand environments (MIT, models from the
Adroit / DAPG tasks): a hammer with handle and head, and a door with its latch handle. Only the
object's bodies are kept (the hand, table and nail board are hidden)."""

from __future__ import annotations

from ._base import PackageSource

FOLDER = "envs/assets/adroit_hand"
# name -> (category, file, root bodies, renames, part rules)
OBJECTS = {
    "hammer": ("hammer", "adroit_hammer.xml", ("Object",), {"neck": "handle"}, ()),
    "door": ("door", "adroit_door.xml", ("frame",), {}, (("body=latch ", "handle"), ("body=door ", "door"),
                                                         ("body=frame ", "frame"))),
}


class AdroitSource(PackageSource):
    name = "adroit"
    package = "gymnasium_robotics"
    distribution = "gymnasium-robotics"
    licence = "MIT"
    description = "Adroit hand task objects: hammer, door with latch (MJCF primitives)"

    def assets(self):
        return [self.asset(name, category, f"{FOLDER}/{rel}", bodies=bodies, rename=tuple(rename.items()),
                           part_rules=rules)
                for name, (category, rel, bodies, rename, rules) in OBJECTS.items()]
