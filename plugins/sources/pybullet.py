"""``pybullet``: the objects of pybullet_data (shipped in the pybullet wheel; zlib licence for
pybullet, Apache-2.0 or CC0 for most models): mug, duck, teddy bear, toys, blocks, tray, table."""

from __future__ import annotations

from ._base import PackageSource

# name -> (category, file, kind, scale); meshes keep their textures, URDFs load through MuJoCo.
OBJECTS = {
    "mug": ("mug", "objects/mug.obj", "meshes", (1, 1, 1)),
    "duck": ("rubber duck", "duck.obj", "meshes", (0.05, 0.05, 0.05)),
    "teddy": ("teddy bear", "teddy2_VHACD_CHs.obj", "meshes", (0.1, 0.1, 0.1)),
    "soccerball": ("soccer ball", "soccerball.obj", "meshes", (1, 1, 1)),
    "jenga": ("wooden block", "jenga/jenga.obj", "meshes", (0.15, 0.05, 0.03)),
    "domino": ("domino", "domino/domino.obj", "meshes", (1, 1, 1)),
    "lego": ("toy brick", "lego/lego.obj", "meshes", (0.1, 0.1, 0.1)),
    "torus": ("torus", "torus/torus_textured.obj", "meshes", (1, 1, 1)),
    "shape_sorter": ("shape sorter", "toys/shape_sorter.obj", "meshes", (1, 1, 1)),
    "concave_box": ("box", "toys/concave_box.obj", "meshes", (1, 1, 1)),
    "prism": ("toy prism", "toys/prism.obj", "meshes", (1, 1, 1)),
    "tray": ("tray", "tray/traybox.urdf", "urdf", (1, 1, 1)),
    "table": ("table", "table/table.urdf", "urdf", (1, 1, 1)),
}


class PybulletSource(PackageSource):
    name = "pybullet"
    package = "pybullet_data"
    distribution = "pybullet"
    licence = "zlib (pybullet); models as licensed in pybullet_data"
    description = "pybullet_data objects (OBJ with textures, URDF)"

    def assets(self):
        out = []
        for name, (category, rel, kind, scale) in OBJECTS.items():
            fields = {"kind": kind}
            if kind == "meshes":
                fields.update(meshes=(str(self.root / rel),), scale=tuple(float(s) for s in scale))
            out.append(self.asset(name, category, rel, **fields))
        return out
