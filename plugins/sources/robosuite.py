"""``robosuite``: robosuite's task objects (MIT): bottle, can, milk, cereal, bread, lemon, nuts, and
the door with its handle (and the one with a lock)."""

from __future__ import annotations

from ._base import PackageSource

OBJECTS = {
    "bottle": "bottle", "bread": "bread", "can": "can", "cereal": "cereal box", "lemon": "lemon",
    "milk": "milk carton", "door": "door", "door_lock": "door with lock", "round-nut": "round nut",
    "square-nut": "square nut", "plate-with-hole": "plate with hole",
}


class RobosuiteSource(PackageSource):
    name = "robosuite"
    package = "robosuite"
    distribution = "robosuite"
    licence = "MIT"
    description = "robosuite task objects (MJCF, textured)"

    def assets(self):
        return [self.asset(stem, category, f"models/assets/objects/{stem}.xml") for stem, category in OBJECTS.items()]
