"""``kitchen``: the Franka Kitchen of gymnasium-robotics (MIT; kitchen models Apache-2.0 from
Relay Policy Learning): kettle with its handle, microwave door and handle, hinge and sliding cabinets
with handles, stove knobs and burners, the light switch. All are bodies of one MJCF scene."""

from __future__ import annotations

from ._base import PackageSource

MODEL = "envs/assets/kitchen_franka/kitchen_assets/kitchen_env_model.xml"
# asset name -> (category, root bodies in the kitchen scene, renames, part rules). The handles of
# these models are anonymous primitives: the rules name them by body, material and shape.
OBJECTS = {
    "kettle": ("kettle", ("kettleroot",), {}, (("type=sphere", "lid"), ("type=capsule", "handle"))),
    "microwave": ("microwave", ("microroot",), {"window": "door"},
                  (("body=microdoorroot .*type=capsule", "handle"), ("body=microdoorroot", "door"))),
    "hinge_cabinet": ("cabinet", ("hingecab",), {},
                      (("material=M_hinge_metal", "handle"), ("body=hinge(left|right)door", "door"),
                       ("body=hingecab ", "body"))),
    "slide_cabinet": ("sliding cabinet", ("slide",), {},
                      (("material=M_slide_metal", "handle"), ("body=slidelink", "door"))),
    "stove": ("stove", ("ovenroot",), {"window": "body", "top": "body", "rim": "burner"},
              (("body=ovenroot .*type=cylinder", "handle"),)),
    "light_switch": ("light switch", ("lightswitchbaseroot",), {},
                     (("body=lightswitchroot", "switch"), ("body=lightswitchbaseroot", "base"))),
}


class KitchenSource(PackageSource):
    name = "kitchen"
    package = "gymnasium_robotics"
    distribution = "gymnasium-robotics"
    licence = "Apache-2.0 (kitchen models); MIT (gymnasium-robotics)"
    description = "Franka Kitchen appliances (MJCF bodies with handles, knobs, switch)"

    def assets(self):
        return [self.asset(name, category, MODEL, bodies=bodies, rename=tuple(rename.items()), part_rules=rules)
                for name, (category, bodies, rename, rules) in OBJECTS.items()]
