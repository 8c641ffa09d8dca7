"""Rooms: several objects staged together on tables, counters, shelves and floors, rendered in MuJoCo.

Single-object renders teach a head what parts look like, but users photograph objects small, among
clutter, under one light with shadows. A room is a floor and walls with textures, a support (a table,
a counter over a row of cabinets, a shelf, or the bare floor), and objects placed on it without
overlap, lit by a shadow-casting light. Cameras look at the objects from robot viewpoints (0.4-2 m,
oblique) and from close up. Every pixel gets the object and the part it shows, so each (category,
part) has an exact mask in every view.

Objects come from asset files (:func:`load_pieces`): GLB or other meshes whose nodes are named after
their parts, as the ``procedural`` and ``folder`` sources make them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..errors import AssetError
from ..headless import import_mujoco
from .assets import Asset, packaged_textures, part_of
from .scene import mesh_nodes

# Where each category stands: big furniture on the floor against the back wall, appliances and the
# faucet on counters, everything else on any support; of the furniture, cabinets and drawers also stand
# under a counter top.
PLACEMENT = {
    "cabinet": "wall", "drawer": "wall", "fridge": "wall", "chair": "wall", "stool": "wall", "table": "wall",
    "shelf": "wall", "door": "wall", "window": "wall",
    "microwave": "counter", "faucet": "counter", "sink": "counter",
}
UNDER_COUNTER = ("cabinet", "drawer")
SUPPORTS = ("table", "counter", "shelf", "floor")
FLOOR_ONLY = ("bucket", "potted plant", "box", "trash can", "laundry basket", "broom", "mop")


@dataclass
class Piece:
    """One drawable mesh of an object, with its part name and look."""

    part: str
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None
    rgba: tuple[float, float, float, float]
    texture: np.ndarray | None = None
    shininess: float = 0.5
    specular: float = 0.3


@dataclass
class RoomObject:
    """An object ready to stage: its pieces in its own frame (standing on z = 0)."""

    id: str
    category: str
    pieces: list[Piece]
    split: str = "train"

    @property
    def parts(self) -> list[str]:
        return list(dict.fromkeys(p.part for p in self.pieces))

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        points = np.concatenate([p.vertices for p in self.pieces])
        return points.min(0), points.max(0)

    @property
    def size(self) -> float:
        """The diagonal of its box, metres."""
        lo, hi = self.extent()
        return float(np.linalg.norm(hi - lo))


def load_pieces(asset: Asset, split: str = "train") -> RoomObject:
    """Read a mesh asset's pieces (trimesh): part from each node's name, colour, texture and finish."""
    pieces = []
    for file in asset.meshes or (asset.model,):
        for node, _, mesh in mesh_nodes(file):
            vertices = np.asarray(mesh.vertices, float) * np.asarray(asset.scale, float)
            pieces.append(_piece(part_of(node) or _first_word(node), vertices, mesh))
    if not pieces:
        raise AssetError(f"{asset.id}: no triangles in {asset.model}")
    lo = np.concatenate([p.vertices for p in pieces]).min(0)
    for p in pieces:               # stand the object on z = 0
        p.vertices = p.vertices - (0.0, 0.0, lo[2])
    return RoomObject(asset.id, asset.category, pieces, split)


def _first_word(name: str) -> str:
    return re.split(r"[\s_.\-0-9]+", name.strip())[0].lower() or "body"


def _piece(part: str, vertices: np.ndarray, mesh) -> Piece:
    visual = mesh.visual
    rgba, texture, uv, shininess, specular = (0.7, 0.7, 0.7, 1.0), None, None, 0.5, 0.3
    if getattr(visual, "kind", None) == "texture":
        material = visual.material
        factor = getattr(material, "baseColorFactor", None)
        if factor is not None:
            rgba = tuple(float(c) / 255.0 for c in np.asarray(factor, float)[:4])
        roughness = getattr(material, "roughnessFactor", None)
        if roughness is not None:
            shininess = float(1.0 - roughness)
        if getattr(material, "metallicFactor", None):
            specular = 0.8
        image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
        if image is not None and visual.uv is not None and len(visual.uv) == len(vertices):
            texture = np.asarray(image.convert("RGB"), np.uint8)
            uv = np.asarray(visual.uv, float)
    else:
        try:
            rgba = tuple(float(c) / 255.0 for c in visual.main_color)
        except Exception:
            pass
    return Piece(part, np.asarray(vertices, float), np.asarray(mesh.faces, np.int64), uv, rgba, texture,
                 shininess, specular)


@lru_cache(maxsize=1)
def surface_textures(limit: int = 48, size: int = 128) -> tuple[np.ndarray, ...]:
    """Up to `limit` texture images of the installed registry packages (wood, tiles, fabric, metal), small."""
    from PIL import Image

    files = packaged_textures()
    out = []
    for f in files[::max(1, len(files) // limit)][:limit]:
        try:
            with Image.open(f) as im:
                out.append(np.asarray(im.convert("RGB").resize((size, size), Image.BILINEAR)))
        except OSError:
            continue
    return tuple(out)


# -- staging ---------------------------------------------------------------------------------------

@dataclass
class Placed:
    obj: RoomObject
    position: np.ndarray       # world position of the object's origin
    yaw: float


@dataclass
class Room:
    """A staged room: the support, the placed objects, the textures of its surfaces."""

    support: str
    top: float                              # height of the support's surface
    area: tuple[float, float, float, float]  # x0, x1, y0, y1 of the surface the objects stand on
    placed: list[Placed] = field(default_factory=list)
    textures: dict[str, np.ndarray] = field(default_factory=dict)
    colours: dict[str, np.ndarray] = field(default_factory=dict)


def stage(objects: list[RoomObject], rng: np.random.Generator, surfaces: list[np.ndarray],
          support: str | None = None) -> Room:
    """Place `objects` in a new room on a random support; objects that do not fit are left out.

    The back wall is the plane x = 0 and the room opens toward +x; `surfaces` are texture images for
    the floor, walls and support (random colours where empty).
    """
    support = support or SUPPORTS[rng.integers(len(SUPPORTS))]
    depth = float(rng.uniform(0.5, 0.9))
    width = float(rng.uniform(1.0, 2.2))
    top = {"table": rng.uniform(0.7, 0.8), "counter": rng.uniform(0.86, 0.94), "shelf": rng.uniform(0.9, 1.4),
           "floor": 0.0}[support]
    x0 = 0.08 if support != "table" else float(rng.uniform(0.3, 0.8))
    room = Room(support, float(top), (x0, x0 + depth, -width / 2, width / 2))
    for name in ("floor", "wall", "support", "side"):
        if surfaces and rng.random() < 0.75:
            room.textures[name] = surfaces[rng.integers(len(surfaces))]
        room.colours[name] = rng.uniform(0.15, 0.95, 3) * (1.0 if rng.random() < 0.7 else rng.uniform(0.6, 1.0))
    occupied: list[tuple[float, float, float]] = []
    furniture = [o for o in objects if PLACEMENT.get(o.category) == "wall"]
    small = [o for o in objects if o not in furniture]
    if support == "counter":   # the counter stands on a row of cabinets / drawers
        room.placed += _row_under_counter(furniture, room, rng)
        furniture = []
    for obj in furniture:      # against the back wall on the floor, beside the support
        lo, hi = obj.extent()
        y = float(rng.uniform(-width, width))
        spot = (float(-lo[0] + 0.01), y, 0.0)
        radius = float(np.linalg.norm((hi - lo)[:2]) / 2)
        if all(abs(y - oy) > radius + orad for _, oy, orad in occupied if _ < 0.8):
            occupied.append((spot[0], y, radius))
            room.placed.append(Placed(obj, np.array(spot), 0.0))
    for obj in small:
        where = PLACEMENT.get(obj.category)
        if where == "counter" and support != "counter":
            continue
        if support != "floor" and obj.category in FLOOR_ONLY and rng.random() < 0.5:
            continue
        lo, hi = obj.extent()
        radius = float(np.linalg.norm((hi - lo)[:2]) / 2)
        a = room.area
        for _ in range(20):
            yaw = float(rng.uniform(-np.pi, np.pi)) if where != "counter" else float(rng.uniform(-0.3, 0.3))
            x = float(rng.uniform(a[0] + radius, max(a[0] + radius, a[1] - radius)))
            if where == "counter":
                x = a[0] + radius * 0.6
            y = float(rng.uniform(a[2] + radius, max(a[2] + radius, a[3] - radius)))
            if all((x - ox) ** 2 + (y - oy) ** 2 > (radius + orad) ** 2 for ox, oy, orad in occupied):
                offset = _rotate((lo[:2] + hi[:2]) / 2, yaw)
                room.placed.append(Placed(obj, np.array([x - offset[0], y - offset[1], room.top]), yaw))
                occupied.append((x, y, radius))
                break
    return room


def _row_under_counter(furniture: list[RoomObject], room: Room, rng) -> list[Placed]:
    """Cabinets and drawers side by side under the counter top, fronts facing the room."""
    placed, y = [], room.area[2]
    for obj in furniture:
        if obj.category not in UNDER_COUNTER:
            continue
        lo, hi = obj.extent()
        if hi[2] - lo[2] > room.top - 0.04 or y + (hi[1] - lo[1]) > room.area[3]:
            continue
        placed.append(Placed(obj, np.array([room.area[1] - hi[0] - 0.02, y - lo[1], 0.0]), 0.0))
        y += hi[1] - lo[1] + 0.005
    return placed


# -- rendering -------------------------------------------------------------------------------------

@dataclass
class RoomView:
    """One rendered view: the image, and per pixel which (object, part) it shows."""

    rgb: np.ndarray          # H x W x 3 uint8
    label: np.ndarray        # H x W int32: index into `pieces`, -1 for the room itself
    pieces: list[tuple[int, str]]   # (index into room.placed, part) of each label value
    camera: dict             # eye, target, fovy

    def mask(self, room: Room, category: str, part: str) -> np.ndarray:
        """Pixels showing `part` of any object of `category`."""
        hits = [i for i, (o, p) in enumerate(self.pieces) if p == part and room.placed[o].obj.category == category]
        return np.isin(self.label, hits)


class RoomRenderer:
    """Builds a room's MuJoCo model once and renders views of it."""

    def __init__(self, room: Room, size: tuple[int, int] = (336, 448), shadows: int = 1024):
        mujoco = import_mujoco()

        self.room, self.size = room, size
        spec = mujoco.MjSpec()
        spec.compiler.boundmass = 1e-4
        spec.compiler.boundinertia = 1e-8
        spec.visual.quality.shadowsize = shadows
        spec.visual.map.znear = 0.005
        spec.visual.map.zfar = 30.0
        spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
        spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]
        spec.visual.headlight.specular = [0.05, 0.05, 0.05]
        self._textures = 0
        self._room_geoms(spec)
        self.pieces: list[tuple[int, str]] = []
        geom_names = []
        for index, placed in enumerate(room.placed):
            body = spec.worldbody.add_body(name=f"o{index}", pos=placed.position.tolist(),
                                           quat=[np.cos(placed.yaw / 2), 0, 0, np.sin(placed.yaw / 2)])
            for k, piece in enumerate(placed.obj.pieces):
                name = f"o{index}p{k}"
                self._add_piece(spec, body, name, piece)
                self.pieces.append((index, piece.part))
                geom_names.append(name)
        self._lights(spec)
        try:
            self.model = spec.compile()
        except Exception as e:
            raise AssetError(f"cannot compile the room: {str(e).strip().splitlines()[0]}") from None
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.geom_label = np.full(self.model.ngeom, -1, np.int32)
        for k, name in enumerate(geom_names):
            self.geom_label[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, name)] = k
        self.renderer = mujoco.Renderer(self.model, size[0], size[1])

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _texture(self, spec, image: np.ndarray, repeat=(1.0, 1.0), name: str | None = None) -> str:
        mujoco = import_mujoco()

        self._textures += 1
        key = name or f"t{self._textures}"
        image = np.ascontiguousarray(image[::-1], np.uint8)
        tex = spec.add_texture(name=f"{key}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D, width=image.shape[1],
                               height=image.shape[0], nchannel=3)
        tex.data = image.tobytes()
        mat = spec.add_material(name=f"{key}_mat", texrepeat=list(repeat), texuniform=name is not None)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"{key}_tex"
        return f"{key}_mat"

    def _surface(self, spec, body, name: str, size, pos, key: str) -> None:
        mujoco = import_mujoco()

        room = self.room
        geom = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(size), pos=list(pos))
        geom.contype = geom.conaffinity = 0
        if key in room.textures:
            geom.material = self._texture(spec, room.textures[key], (2.0, 2.0), name=name)
            geom.rgba = [*np.clip(room.colours[key] * 0.5 + 0.6, 0, 1), 1.0]
        else:
            geom.rgba = [*room.colours[key], 1.0]

    def _room_geoms(self, spec) -> None:
        room, w = self.room, spec.worldbody
        x0, x1, y0, y1 = room.area
        self._surface(spec, w, "floor", (6, 6, 0.01), (3, 0, -0.01), "floor")
        self._surface(spec, w, "wall", (0.01, 6, 2.5), (-0.01, 0, 2.5), "wall")
        self._surface(spec, w, "side_wall", (6, 0.01, 2.5), (3, y0 - 1.2, 2.5), "side")
        self._surface(spec, w, "other_wall", (6, 0.01, 2.5), (3, y1 + 1.2, 2.5), "wall")
        if room.support == "table":
            t = room.top
            self._surface(spec, w, "table", ((x1 - x0) / 2, (y1 - y0) / 2, 0.02), ((x0 + x1) / 2, 0, t - 0.02), "support")
            for lx in (x0 + 0.05, x1 - 0.05):
                for ly in (y0 + 0.05, y1 - 0.05):
                    self._surface(spec, w, f"leg{lx:.2f}{ly:.2f}", (0.025, 0.025, t / 2), (lx, ly, t / 2), "support")
        elif room.support == "counter":
            t = room.top
            self._surface(spec, w, "counter", ((x1 - x0) / 2 + 0.02, (y1 - y0) / 2, 0.02), ((x0 + x1) / 2, 0, t - 0.02),
                          "support")
            self._surface(spec, w, "plinth", ((x1 - x0) / 2 - 0.03, (y1 - y0) / 2, (t - 0.04) / 2),
                          ((x0 + x1) / 2 - 0.05, 0, (t - 0.04) / 2), "side")
        elif room.support == "shelf":
            t = room.top
            for k, z in enumerate((t - 0.4, t)):     # the objects stand on the top board: nothing hides them
                self._surface(spec, w, f"board{k}", ((x1 - x0) / 2, (y1 - y0) / 2, 0.012), ((x0 + x1) / 2, 0, z - 0.012),
                              "support")
            for y in (y0, y1):
                self._surface(spec, w, f"upright{y:.2f}", ((x1 - x0) / 2, 0.012, t / 2), ((x0 + x1) / 2, y, t / 2),
                              "support")

    def _add_piece(self, spec, body, name: str, piece: Piece) -> None:
        mujoco = import_mujoco()

        mesh = spec.add_mesh(name=f"{name}_mesh")
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL   # open and thin pieces have no volume
        mesh.uservert = piece.vertices.ravel().tolist()
        mesh.userface = piece.faces.astype(np.int32).ravel().tolist()
        geom = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"{name}_mesh")
        geom.contype = geom.conaffinity = 0
        if piece.texture is not None and piece.uv is not None:
            mesh.usertexcoord = piece.uv.ravel().tolist()
            mesh.userfacetexcoord = piece.faces.astype(np.int32).ravel().tolist()
            geom.material = self._texture(spec, piece.texture)
            spec.materials[-1].shininess = piece.shininess
            spec.materials[-1].specular = piece.specular
            spec.materials[-1].rgba = list(piece.rgba)
        else:
            mat = spec.add_material(name=f"{name}_mat", rgba=list(piece.rgba), shininess=piece.shininess,
                                    specular=piece.specular)
            geom.material = mat.name

    def _lights(self, spec) -> None:
        mujoco = import_mujoco()

        rng = np.random.default_rng(len(self.room.placed) * 7919 + int(self.room.top * 1000))
        x0, x1, y0, y1 = self.room.area
        target = np.array([(x0 + x1) / 2, 0.0, self.room.top])
        eye = target + np.array([rng.uniform(0.5, 2.5), rng.uniform(-2, 2), rng.uniform(1.2, 2.5)])
        key = spec.worldbody.add_light(type=mujoco.mjtLightType.mjLIGHT_SPOT, pos=eye.tolist(),
                                       dir=(target - eye).tolist(), castshadow=True, cutoff=70, exponent=1)
        warm = rng.uniform(0.85, 1.0, 3)
        key.diffuse = (warm * rng.uniform(0.5, 0.85)).tolist()
        key.specular = [0.2, 0.2, 0.2]
        fill = spec.worldbody.add_light(type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, dir=[-0.3, 0.4, -1.0],
                                        castshadow=False)
        fill.diffuse = [rng.uniform(0.15, 0.35)] * 3

    def render(self, eye, target, fovy: float = 55.0) -> RoomView:
        """One view from `eye` looking at `target` (world frame)."""
        mujoco = import_mujoco()

        eye, target = np.asarray(eye, float), np.asarray(target, float)
        offset = eye - target
        distance = float(np.linalg.norm(offset))
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = target
        camera.distance = distance
        camera.azimuth = float(np.degrees(np.arctan2(-offset[1], -offset[0])))
        camera.elevation = float(np.degrees(np.arcsin(-offset[2] / distance)))
        self.model.vis.global_.fovy = fovy
        self.renderer.update_scene(self.data, camera)
        rgb = self.renderer.render().copy()
        self.renderer.enable_segmentation_rendering()
        self.renderer.update_scene(self.data, camera)
        seg = self.renderer.render()
        self.renderer.disable_segmentation_rendering()
        is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (seg[..., 0] >= 0)
        label = np.where(is_geom, self.geom_label[np.where(is_geom, seg[..., 0], 0)], -1).astype(np.int32)
        return RoomView(rgb, label, list(self.pieces), {"eye": eye.tolist(), "target": target.tolist(), "fovy": fovy})


ANCHOR_SPAN = (0.08, 1.2)   # share of the image height an anchored object spans (log-uniform)
CLOSE_UP_SPAN = (0.6, 1.5)  # the same in close-ups of small objects, where a tool's head covers many patches
SMALL_OBJECT = 0.4          # metres: an object whose box diagonal is shorter gets close-ups


def sample_camera(room: Room, rng: np.random.Generator, anchor: int | None = None,
                  span: tuple[float, float] = ANCHOR_SPAN) -> tuple[np.ndarray, np.ndarray, float]:
    """A viewpoint on the room: (eye, target, fovy). With `anchor`, aimed at that placed object from a
    distance at which it spans a log-uniform `span` of the image height (from across the room to
    close-ups where a spoon fills the frame, as in photos of one object; 0.1-2.5 m), looking down more
    steeply the closer it is; else at the middle of the objects from 0.8-2.2 m. The eye stays in the room
    and out of the furniture and the support."""
    fovy = float(rng.uniform(45, 65))
    if anchor is not None:
        placed = room.placed[anchor]
        lo, hi = placed.obj.extent()
        target = placed.position + np.array([0.0, 0.0, (hi[2] - lo[2]) * rng.uniform(0.2, 0.7)])
        size = float(np.linalg.norm(hi - lo))
    else:
        target = np.mean([p.position for p in room.placed], 0) if room.placed else np.array([0.5, 0, room.top])
    x0, x1, y0, y1 = room.area
    for _ in range(30):
        steepest = 70.0
        if anchor is not None:
            fraction = np.exp(rng.uniform(*np.log(span)))
            distance = float(np.clip(size / (fraction * 2 * np.tan(np.radians(fovy) / 2)), 0.1, 2.5))
            steepest = 70.0 + 15.0 * min(1.0, fraction)     # close-ups look down on the object as photos do
        else:
            distance = float(rng.uniform(0.8, 2.2))
        elevation = np.radians(rng.uniform(15, steepest))
        azimuth = np.radians(rng.uniform(-65, 65))     # from the open side of the room (+x)
        direction = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                              np.sin(elevation)])
        eye = target + distance * direction
        eye[0] = max(eye[0], 0.15)                           # in front of the back wall
        eye[1] = float(np.clip(eye[1], y0 - 1.1, y1 + 1.1))  # inside the side walls
        eye[2] = max(eye[2], 0.1)
        if not _inside_anything(room, eye):
            break
    return eye, target, fovy


def small_objects(room: Room) -> list[int]:
    """Indices of the placed objects small enough for close-ups (box diagonal under `SMALL_OBJECT`)."""
    return [i for i, p in enumerate(room.placed) if p.obj.size < SMALL_OBJECT]


def _inside_anything(room: Room, point: np.ndarray, margin: float = 0.05) -> bool:
    """Whether `point` is within `margin` of an object's box or inside the support."""
    x0, x1, y0, y1 = room.area
    if room.support != "floor" and x0 - margin < point[0] < x1 + margin and y0 - margin < point[1] < y1 + margin \
            and point[2] < room.top + margin:
        return True
    for placed in room.placed:
        lo, hi = placed.obj.extent()
        radius = float(np.linalg.norm((hi - lo)[:2]) / 2) + margin
        centre = placed.position[:2] + _rotate((lo[:2] + hi[:2]) / 2, placed.yaw)
        if np.linalg.norm(point[:2] - centre) < radius and placed.position[2] - margin < point[2] < \
                placed.position[2] + hi[2] + margin:
            return True
    return False


def _rotate(xy: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([c * xy[0] - s * xy[1], s * xy[0] + c * xy[1]])
