"""The categories of the procedural factory: one seeded builder per category, sizes in metres.

A builder draws its proportions, handle style, colours and textures from `rng` and returns the
object's components (a :class:`Shape` with per-face part labels, and its :class:`Material`). Objects
stand on z = 0, centred on the z axis; a handle or spout points along +x. :data:`CATEGORIES` is the
registry: category name -> (builder, the parts it labels).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .materials import Material, material
from .shapes import Shape, arc, box, cylinder, lathe, merge, rotation, slab, sphere, tube

Components = list[tuple[Shape, Material]]
CERAMIC = ("white", "white", "cream", "black", "red", "blue", "green", "yellow", "pastel", "grey")
PLASTIC = ("red", "blue", "green", "yellow", "orange", "black", "white", "grey", "pastel")
WOOD = ("wood", "brown")
METAL = ("metal", "dark metal")


@dataclass
class Category:
    build: Callable[[np.random.Generator, list], Components]
    parts: tuple[str, ...]          # every part name the builder may label, those with a task first


def u(rng, lo, hi):
    return float(rng.uniform(lo, hi))


# -- handles ---------------------------------------------------------------------------------------

def side_handle(rng, radius_at: Callable[[float], float], z_low: float, z_high: float, thickness: float,
                style: str | None = None) -> Shape:
    """A mug-style handle on the +x side between two heights: a loop (C), a D or a square."""
    style = style or ("loop", "d", "square")[rng.integers(3)]
    x_low, x_high = radius_at(z_low) - thickness, radius_at(z_high) - thickness
    reach = (z_high - z_low) * u(rng, 0.35, 0.6)
    if style == "loop":
        centre = ((x_low + x_high) / 2, 0.0, (z_low + z_high) / 2)
        path = arc(centre, (z_high - z_low) / 2, -np.pi / 2, np.pi / 2, points=18)
        path[:, 0] = centre[0] + (path[:, 0] - centre[0]) * reach / ((z_high - z_low) / 2) + thickness
        path[0, 0], path[-1, 0] = x_low, x_high
    else:
        corner = 0.45 if style == "d" else 0.12
        out = max(x_low, x_high) + reach
        r = corner * reach
        path = np.array([(x_low, 0, z_low), (out - r, 0, z_low), (out, 0, z_low + r), (out, 0, z_high - r),
                         (out - r, 0, z_high), (x_high, 0, z_high)])
        path = _densify(path, 4)
    return tube(path, thickness, "handle", sides=12, aspect=u(rng, 0.6, 1.0))


def _densify(path: np.ndarray, k: int) -> np.ndarray:
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        for t in np.linspace(0, 1, k + 1)[1:]:
            out.append(a + (b - a) * t)
    return np.asarray(out)


def bar_handle(rng, length: float, standoff: float, radius: float, vertical: bool) -> Shape:
    """A bar pull on two posts standing out along +x from x = 0, the bar vertical or horizontal."""
    half = length / 2
    bar = tube([(standoff, 0, -half), (standoff, 0, half)], radius, "handle", sides=10)
    posts = [tube([(0, 0, z), (standoff, 0, z)], radius * 0.8, "handle", sides=8) for z in (-half * 0.85, half * 0.85)]
    shape = merge(bar, *posts)
    return shape if vertical else shape.moved(rotation("x", np.pi / 2))


def knob(rng, radius: float) -> Shape:
    """A round knob sticking out along +x from x = 0."""
    stem = cylinder(radius * 0.45, radius * 0.9, "knob", sections=12)
    head = sphere(radius, "knob", rings=8, sections=16, scale=(1, 1, 0.7)).moved(offset=(0, 0, radius * 1.3))
    return merge(stem, head).moved(rotation("y", np.pi / 2))


def pull(rng, length: float) -> Shape:
    """A bar handle or a knob, at random, facing +x."""
    if rng.random() < 0.65:
        return bar_handle(rng, length, u(rng, 0.015, 0.03), u(rng, 0.004, 0.008), vertical=rng.random() < 0.5)
    return knob(rng, u(rng, 0.008, 0.016)).relabelled("handle")   # a door's knob is its handle


# -- containers ------------------------------------------------------------------------------------

def vessel(radius: float, height: float, wall: float, taper: float = 1.0, bulge: float = 0.0, base: float | None = None,
           rim: str = "rim", rows: int = 8) -> Shape:
    """An open container: outer wall (body), a thin lip (rim), inner wall and floor (inside).

    `taper` is the bottom radius over the top one; `bulge` widens the middle.
    """
    base = wall * 1.5 if base is None else base
    zs = np.linspace(0, height, rows)
    def r(z):
        t = z / height
        return radius * (taper + (1 - taper) * t) * (1 + bulge * np.sin(np.pi * t))
    outer = [(r(z), z) for z in zs]
    inner = [(max(r(z) - wall, wall), z) for z in zs[::-1] if z >= base]
    profile = [(0.0, 0.0)] + outer + inner + [(max(r(base) - wall, wall), base), (0.0, base)]
    labels = ["body"] * len(outer) + [rim] + ["inside"] * (len(inner) + 1)
    return lathe(profile, labels[:len(profile) - 1])


def mug(rng, textures) -> Components:
    radius, height = u(rng, 0.035, 0.05), u(rng, 0.08, 0.115)
    wall = u(rng, 0.003, 0.006)
    taper = u(rng, 0.8, 1.05)
    body = vessel(radius, height, wall, taper=taper, bulge=u(rng, -0.05, 0.08) if rng.random() < 0.3 else 0.0)
    mat = material(rng, CERAMIC, pattern_share=0.35, textures=textures)
    handle = side_handle(rng, lambda z: radius * (taper + (1 - taper) * z / height), height * u(rng, 0.15, 0.3),
                         height * u(rng, 0.7, 0.85), u(rng, 0.005, 0.009))
    hmat = mat if rng.random() < 0.8 else material(rng, CERAMIC)
    return [(body, mat), (handle, hmat)]


def cup(rng, textures) -> Components:
    """A tea or coffee cup: wide and short, a small handle, often on a saucer."""
    radius, height = u(rng, 0.035, 0.055), u(rng, 0.045, 0.075)
    taper = u(rng, 0.55, 0.8)
    body = vessel(radius, height, u(rng, 0.003, 0.005), taper=taper)
    mat = material(rng, CERAMIC, finish="glossy", pattern_share=0.2, textures=textures)
    parts = [(body, mat)]
    if rng.random() < 0.8:
        handle = side_handle(rng, lambda z: radius * (taper + (1 - taper) * z / height), height * 0.3,
                             height * 0.8, u(rng, 0.004, 0.007), style="loop" if rng.random() < 0.6 else "d")
        parts.append((handle, mat))
    if rng.random() < 0.5:
        lift = 0.012
        saucer = plate_shape(u(rng, 0.065, 0.09), lift, surface="saucer", rim="saucer")
        parts = [(s.moved(offset=(0, 0, lift * 0.6)), m) for s, m in parts]
        parts.append((saucer, mat if rng.random() < 0.7 else material(rng, CERAMIC)))
    return parts


def glass(rng, textures) -> Components:
    radius, height = u(rng, 0.03, 0.045), u(rng, 0.08, 0.15)
    body = vessel(radius, height, u(rng, 0.002, 0.004), taper=u(rng, 0.75, 1.0))
    return [(body, material(rng, "glass", finish="glossy", alpha=u(rng, 0.35, 0.7)))]


def wine_glass(rng, textures) -> Components:
    radius, depth, stem = u(rng, 0.03, 0.045), u(rng, 0.06, 0.1), u(rng, 0.06, 0.1)
    bowl = vessel(radius, depth, 0.002, taper=u(rng, 0.3, 0.6), bulge=0.15, base=0.004).moved(offset=(0, 0, stem))
    stalk = cylinder(0.004, stem, "stem", sections=10)
    foot = cylinder(radius * u(rng, 0.7, 0.95), 0.004, "base", sections=24)
    mat = material(rng, "glass", finish="glossy", alpha=u(rng, 0.35, 0.6))
    return [(bowl, mat), (stalk.relabelled("stem"), mat), (foot, mat)]


def bowl(rng, textures) -> Components:
    radius, height = u(rng, 0.06, 0.12), u(rng, 0.04, 0.08)
    body = vessel(radius, height, u(rng, 0.003, 0.007), taper=u(rng, 0.4, 0.65), bulge=u(rng, 0.0, 0.12))
    return [(body, material(rng, CERAMIC + ("wood", "metal"), pattern_share=0.3, textures=textures))]


def plate_shape(radius: float, height: float, surface: str = "surface", rim: str = "rim") -> Shape:
    profile = [(0, 0), (radius * 0.6, 0), (radius, height), (radius * 0.97, height), (radius * 0.65, height * 0.35),
               (0, height * 0.35)]
    return lathe(profile, ["body", "body", rim, rim, surface], sections=40)


def plate(rng, textures) -> Components:
    return [(plate_shape(u(rng, 0.09, 0.14), u(rng, 0.012, 0.025)),
             material(rng, CERAMIC, finish="glossy", pattern_share=0.3, textures=textures))]


def bottle(rng, textures) -> Components:
    radius, height = u(rng, 0.025, 0.045), u(rng, 0.16, 0.3)
    shoulder, neck_r = height * u(rng, 0.55, 0.75), radius * u(rng, 0.3, 0.45)
    neck_top = height * u(rng, 0.88, 0.95)
    profile = [(0, 0), (radius, 0), (radius, shoulder), (neck_r * 1.1, shoulder + (neck_top - shoulder) * 0.6),
               (neck_r, neck_top), (0, neck_top)]
    body = lathe(profile, ["body", "body", "neck", "neck", "neck"])
    cap_h = u(rng, 0.015, 0.03)
    cap = cylinder(neck_r * u(rng, 1.05, 1.3), cap_h, "cap", z0=neck_top - 0.004, sections=20)
    glassy = rng.random() < 0.4
    mat = (material(rng, ("glass", "green", "brown"), finish="glossy", alpha=u(rng, 0.5, 0.85)) if glassy
           else material(rng, PLASTIC, pattern_share=0.5, textures=textures))
    return [(body, mat), (cap, material(rng, PLASTIC + METAL))]


def can(rng, textures) -> Components:
    radius, height = u(rng, 0.026, 0.045), u(rng, 0.08, 0.14)
    profile = [(0, 0), (radius * 0.9, 0), (radius, 0.006), (radius, height - 0.008), (radius * 0.88, height),
               (0, height)]
    shape = lathe(profile, ["body", "body", "body", "body", "lid"])
    mat = material(rng, PLASTIC, pattern_share=0.8, textures=textures)
    return [(shape, mat)]


def jar(rng, textures) -> Components:
    radius, height = u(rng, 0.035, 0.06), u(rng, 0.08, 0.16)
    body = lathe([(0, 0), (radius, 0), (radius, height * 0.85), (radius * 0.85, height * 0.92), (0, height * 0.92)],
                 ["body"] * 4)
    lid = cylinder(radius * 0.9, height * 0.1, "lid", z0=height * 0.9, sections=28)
    return [(body, material(rng, ("glass", "white", "cream"), alpha=1.0, pattern_share=0.4, textures=textures)),
            (lid, material(rng, PLASTIC + METAL + ("brass",)))]


def pan(rng, textures) -> Components:
    radius, depth = u(rng, 0.1, 0.15), u(rng, 0.03, 0.05)
    body = vessel(radius, depth, 0.004, taper=u(rng, 0.75, 0.9))
    length = u(rng, 0.15, 0.22)
    lift = depth * u(rng, 0.6, 0.9)
    path = np.array([(radius - 0.01, 0, lift), (radius + length * 0.5, 0, lift + length * 0.12),
                     (radius + length, 0, lift + length * 0.2)])
    handle = tube(_densify(path, 4), u(rng, 0.008, 0.013), "handle", sides=10, aspect=u(rng, 0.5, 0.9))
    return [(body, material(rng, METAL + ("black",), finish="metallic")),
            (handle, material(rng, ("black", "wood", "dark metal", "red")))]


def pot(rng, textures) -> Components:
    radius, height = u(rng, 0.08, 0.13), u(rng, 0.08, 0.16)
    body = vessel(radius, height, 0.004)
    mat = material(rng, METAL + ("red", "black", "blue"), finish="metallic")
    parts = [(body, mat)]
    hmat = material(rng, ("black", "dark metal", "metal"))
    if rng.random() < 0.5:   # two side loops
        for side in (0, np.pi):
            loop = tube(arc((radius - 0.003, 0, height * 0.8), 0.02, -np.pi / 2, np.pi / 2, points=10), 0.005, "handle",
                        sides=8).moved(rotation("z", side))
            parts.append((loop, hmat))
    else:                     # a saucepan's long handle
        path = np.array([(radius - 0.01, 0, height * 0.85), (radius + 0.09, 0, height * 0.95), (radius + 0.18, 0, height)])
        parts.append((tube(_densify(path, 3), 0.01, "handle", sides=10, aspect=0.6), hmat))
    if rng.random() < 0.5:
        lid = lathe([(0, 0), (radius * 1.02, 0), (radius * 0.5, 0.02), (0, 0.025)], ["lid"] * 3).moved(offset=(0, 0, height))
        knob_ = sphere(0.012, "knob", scale=(1, 1, 0.7)).moved(offset=(0, 0, height + 0.032))
        parts += [(lid, mat), (knob_, hmat)]
    return parts


def kettle(rng, textures) -> Components:
    radius, height = u(rng, 0.07, 0.1), u(rng, 0.14, 0.22)
    top = radius * u(rng, 0.55, 0.8)
    body = lathe([(0, 0), (radius, 0), (radius * 1.02, height * 0.4), (top, height), (0, height)], ["body"] * 3 + ["lid"])
    mat = material(rng, METAL + PLASTIC, finish="glossy")
    spout_path = np.array([(radius * 0.95, 0, height * 0.25), (radius * 1.3, 0, height * 0.55),
                           (radius * 1.55, 0, height * 0.85)])
    spout = tube(_densify(spout_path, 4), (0.013, 0.007), "spout", sides=10)
    spout = spout.moved(rotation("z", np.pi))   # the spout opposite the handle
    if rng.random() < 0.5:   # handle over the top
        handle = tube(arc((0, 0, height), top * 0.9, 0.15, np.pi - 0.15, points=16), 0.011, "handle", sides=10)
        handle = handle.moved(rotation("z", np.pi / 2))
    else:
        handle = side_handle(rng, lambda z: radius * 0.98, height * 0.25, height * 0.9, 0.011, style="d")
    knob_ = sphere(0.012, "lid", scale=(1, 1, 0.8)).moved(offset=(0, 0, height + 0.008))
    return [(body, mat), (spout, mat), (handle, material(rng, ("black", "grey", "wood"))), (knob_, mat)]


def teapot(rng, textures) -> Components:
    radius, height = u(rng, 0.06, 0.09), u(rng, 0.09, 0.13)
    t = np.linspace(-np.pi / 2, np.pi / 2, 10)
    pts = [(max(radius * np.cos(a), 0.0), height / 2 * (1 + np.sin(a))) for a in t]
    pts[-1] = (radius * 0.45, height)
    profile = pts + [(0, height)]
    body = lathe(profile, ["body"] * (len(profile) - 2) + ["lid"])
    mat = material(rng, CERAMIC, finish="glossy", pattern_share=0.3, textures=textures)
    spout_path = np.array([(radius * 0.9, 0, height * 0.35), (radius * 1.3, 0, height * 0.6), (radius * 1.55, 0, height * 0.9)])
    spout = tube(_densify(spout_path, 4), (0.012, 0.006), "spout", sides=10).moved(rotation("z", np.pi))
    handle = side_handle(rng, lambda z: radius * 0.9, height * 0.3, height * 0.85, 0.007, style="loop")
    knob_ = sphere(0.01, "lid").moved(offset=(0, 0, height + 0.006))
    return [(body, mat), (spout, mat), (handle, mat), (knob_, mat)]


def pitcher(rng, textures) -> Components:
    radius, height = u(rng, 0.05, 0.08), u(rng, 0.15, 0.24)
    body = vessel(radius, height, 0.004, taper=u(rng, 0.8, 1.0), bulge=u(rng, 0.0, 0.15))
    lip = tube(arc((-radius * 0.95, 0, height), 0.02, np.pi / 2, 3 * np.pi / 2, plane="xy", points=8), 0.004,
               "spout", sides=8)   # a pouring lip opposite the handle
    handle = side_handle(rng, lambda z: radius, height * 0.2, height * 0.85, 0.009)
    mat = material(rng, CERAMIC + ("glass",), pattern_share=0.2, textures=textures)
    return [(body, mat), (lip, mat), (handle, mat)]


def bucket(rng, textures) -> Components:
    radius, height = u(rng, 0.1, 0.15), u(rng, 0.15, 0.25)
    body = vessel(radius, height, 0.004, taper=u(rng, 0.7, 0.85))
    bail = tube(arc((0, 0, height), radius * 1.0, 0.05, np.pi - 0.05, points=18), 0.004, "handle", sides=8)
    return [(body, material(rng, PLASTIC + METAL)), (bail.moved(rotation("z", np.pi / 2)), material(rng, METAL + ("black",)))]


# -- tools and utensils (lying flat: long axis along x) ----------------------------------------------

def flat_tool(handle_len, handle_r, head: Shape, head_mat: Material, handle_mat: Material, lift: float) -> Components:
    handle = tube([(-handle_len, 0, 0), (0, 0, 0)], handle_r, "handle", sides=10, aspect=0.7)
    return [(handle.moved(offset=(0, 0, lift)), handle_mat), (head.moved(offset=(0, 0, lift)), head_mat)]


def knife(rng, textures) -> Components:
    length, width = u(rng, 0.1, 0.2), u(rng, 0.02, 0.04)
    outline = [(0, -width * 0.3), (length * 0.8, -width * 0.25), (length, width * 0.1), (length * 0.9, width * 0.5),
               (0, width * 0.6)]
    blade = slab(outline, 0.002, "blade").moved(rotation("x", np.pi / 2))
    return flat_tool(u(rng, 0.08, 0.12), u(rng, 0.009, 0.013), blade, material(rng, "metal", finish="metallic"),
                     material(rng, ("black", "wood", "brown", "red", "white")), 0.012)


def spatula(rng, textures) -> Components:
    w, l = u(rng, 0.05, 0.08), u(rng, 0.07, 0.11)
    head = slab([(0, -w / 2), (l, -w / 2), (l, w / 2), (0, w / 2)], 0.003, "head").moved(rotation("x", np.pi / 2))
    return flat_tool(u(rng, 0.15, 0.22), 0.008, head, material(rng, PLASTIC + METAL + ("black",)),
                     material(rng, ("black", "wood", "red", "grey")), 0.01)


def spoon_like(rng, bowl_r: float, depth: float, handle_len: float) -> Components:
    head = sphere(bowl_r, "head", rings=8, sections=16, scale=(1.4, 1.0, depth / bowl_r)).moved(offset=(bowl_r * 1.3, 0, 0))
    mat = material(rng, ("metal", "metal", "wood", "black"), finish="metallic")
    return flat_tool(handle_len, 0.004 + bowl_r * 0.05, head, mat, mat, 0.008)


def spoon(rng, textures) -> Components:
    return spoon_like(rng, u(rng, 0.012, 0.022), u(rng, 0.005, 0.008), u(rng, 0.1, 0.15))


def ladle(rng, textures) -> Components:
    return spoon_like(rng, u(rng, 0.035, 0.05), u(rng, 0.025, 0.035), u(rng, 0.22, 0.3))


def fork(rng, textures) -> Components:
    n = int(rng.integers(3, 5))
    width = u(rng, 0.02, 0.03)
    tines = [box((0.04, 0.002, 0.002), "tines", centre=(0.035, y, 0)) for y in np.linspace(-width / 2, width / 2, n)]
    neck = box((0.018, width, 0.002), "tines", centre=(0.009, 0, 0))
    mat = material(rng, "metal", finish="metallic")
    return flat_tool(u(rng, 0.1, 0.13), 0.005, merge(neck, *tines), mat, mat, 0.006)


def hammer(rng, textures) -> Components:
    length = u(rng, 0.25, 0.35)
    head = box((u(rng, 0.025, 0.035), u(rng, 0.1, 0.13), u(rng, 0.025, 0.035)), "head", centre=(0.01, 0, 0))
    return flat_tool(length, u(rng, 0.011, 0.015), head.moved(rotation("z", np.pi / 2)),
                     material(rng, METAL, finish="metallic"), material(rng, WOOD + ("black", "red", "orange")), 0.018)


def screwdriver(rng, textures) -> Components:
    shaft_len = u(rng, 0.07, 0.14)
    handle_len, handle_r = u(rng, 0.08, 0.11), u(rng, 0.012, 0.017)
    shaft = tube([(0, 0, 0), (shaft_len, 0, 0)], 0.003, "tip", sides=8)
    return flat_tool(handle_len, handle_r, shaft, material(rng, "metal", finish="metallic"),
                     material(rng, PLASTIC, finish="glossy"), handle_r)


def scissors(rng, textures) -> Components:
    blade_len = u(rng, 0.07, 0.11)
    blades = [slab([(0, -0.004), (blade_len, -0.001), (blade_len, 0.002), (0, 0.009)], 0.002, "blade")
              .moved(rotation("x", np.pi / 2)).moved(rotation("z", side * u(rng, 0.08, 0.2)))
              for side in (-1, 1)]
    loop_r = u(rng, 0.012, 0.018)
    loops = [tube(arc((-loop_r * 1.4, side * loop_r * 1.1, 0), loop_r, 0, 2 * np.pi, plane="xy", points=20)[:-1],
                  0.004, "handle", sides=8, closed=True) for side in (-1, 1)]
    lift = 0.006
    return ([(b.moved(offset=(0, 0, lift)), material(rng, "metal", finish="metallic")) for b in blades]
            + [(l.moved(offset=(0, 0, lift)), material(rng, PLASTIC)) for l in loops])


def toothbrush(rng, textures) -> Components:
    length = u(rng, 0.15, 0.19)
    head = box((0.025, 0.011, 0.012), "head", centre=(0.012, 0, 0.006))
    return flat_tool(length, 0.005, head, material(rng, ("white", "pastel", "blue")), material(rng, PLASTIC), 0.006)


# -- furniture with doors and drawers (front face at +x) -------------------------------------------------

def cabinet(rng, textures) -> Components:
    width, height, depth = u(rng, 0.4, 0.8), u(rng, 0.45, 0.9), u(rng, 0.3, 0.5)
    wood = material(rng, WOOD + ("white", "grey", "cream", "blue", "green"), pattern_share=0.5, textures=textures)
    carcass = box((depth, width, height), "body", centre=(0, 0, height / 2))
    parts = [(carcass, wood)]
    doors = 1 if width < 0.5 or rng.random() < 0.3 else 2
    door_w = (width - 0.02) / doors
    hmat = material(rng, METAL + ("black", "brass"), finish="metallic")
    for i in range(doors):
        y = -width / 2 + 0.01 + door_w * (i + 0.5)
        door = box((0.018, door_w - 0.006, height - 0.03), "door", centre=(depth / 2 + 0.009, y, height / 2))
        parts.append((door, wood if rng.random() < 0.7 else material(rng, WOOD + ("white",))))
        edge = y + (door_w / 2 - 0.04) * (1 if (doors == 1 or i == 0) != (rng.random() < 0.5) else -1)
        handle = pull(rng, u(rng, 0.08, 0.18)).moved(offset=(depth / 2 + 0.018, edge, height * u(rng, 0.55, 0.8)))
        parts.append((handle, hmat))
    return parts


def drawer(rng, textures) -> Components:
    """A chest of drawers: its fronts are the drawers, each with a bar or a knob."""
    width, depth = u(rng, 0.35, 0.8), u(rng, 0.3, 0.45)
    rows = int(rng.integers(2, 5))
    row_h = u(rng, 0.12, 0.22)
    height = rows * row_h + 0.04
    wood = material(rng, WOOD + ("white", "grey", "cream"), pattern_share=0.5, textures=textures)
    parts = [(box((depth, width, height), "body", centre=(0, 0, height / 2)), wood)]
    hmat = material(rng, METAL + ("black", "brass"), finish="metallic")
    style_bar = rng.random() < 0.6
    for i in range(rows):
        z = 0.02 + row_h * (i + 0.5)
        parts.append((box((0.018, width - 0.02, row_h - 0.008), "drawer", centre=(depth / 2 + 0.009, 0, z)), wood))
        spots = [0.0] if width < 0.6 or rng.random() < 0.5 else [-width / 4, width / 4]
        for y in spots:
            shape = (bar_handle(rng, u(rng, 0.08, 0.16), 0.022, 0.005, vertical=False) if style_bar
                     else knob(rng, u(rng, 0.01, 0.015)).relabelled("handle"))
            parts.append((shape.moved(offset=(depth / 2 + 0.018, y, z)), hmat))
    return parts


def microwave(rng, textures) -> Components:
    width, height, depth = u(rng, 0.4, 0.55), u(rng, 0.25, 0.33), u(rng, 0.3, 0.4)
    shell = material(rng, ("white", "black", "grey", "metal"))
    door_w = width * 0.72
    parts = [(box((depth, width, height), "body", centre=(0, 0, height / 2)), shell),
             (box((0.012, door_w, height - 0.03), "door", centre=(depth / 2 + 0.006, -width / 2 + door_w / 2 + 0.01,
                                                                   height / 2)), material(rng, ("black", "dark metal")))]
    handle = bar_handle(rng, height * 0.6, 0.02, 0.006, vertical=True)
    parts.append((handle.moved(offset=(depth / 2 + 0.012, -width / 2 + door_w - 0.01, height / 2)), shell))
    for k in range(int(rng.integers(2, 6))):
        button = box((0.008, 0.03, 0.015), "button", centre=(depth / 2 + 0.004, width / 2 - 0.07,
                                                             height * 0.8 - k * 0.03))
        parts.append((button, material(rng, ("grey", "black", "white"))))
    return parts


def fridge(rng, textures) -> Components:
    width, height, depth = u(rng, 0.5, 0.7), u(rng, 0.8, 1.6), u(rng, 0.5, 0.65)
    shell = material(rng, ("white", "metal", "grey", "black", "cream"))
    parts = [(box((depth, width, height), "body", centre=(0, 0, height / 2)), shell)]
    split = height * u(rng, 0.55, 0.7) if height > 1.1 else None
    spans = [(0.02, split - 0.01), (split + 0.01, height - 0.02)] if split else [(0.02, height - 0.02)]
    hmat = material(rng, METAL + ("black", "grey"), finish="metallic")
    for lo, hi in spans:
        parts.append((box((0.02, width - 0.01, hi - lo), "door", centre=(depth / 2 + 0.01, 0, (lo + hi) / 2)), shell))
        bar = bar_handle(rng, min(0.3, (hi - lo) * 0.5), 0.03, 0.009, vertical=True)
        zc = lo + (hi - lo) * (0.7 if lo < 0.1 and split else 0.5)
        parts.append((bar.moved(offset=(depth / 2 + 0.02, width / 2 - 0.06, zc)), hmat))
    return parts


def faucet(rng, textures) -> Components:
    """A mixer tap on a slab of counter: base, arched spout, one lever or two cross handles."""
    height = u(rng, 0.12, 0.3)
    reach = u(rng, 0.1, 0.2)
    mat = material(rng, ("metal", "metal", "black", "brass"), finish="metallic")
    base = cylinder(u(rng, 0.022, 0.032), 0.03, "base", sections=20)
    riser = tube([(0, 0, 0.02), (0, 0, height)], 0.014, "base", sides=14)
    spout = tube(arc((reach / 2, 0, height), reach / 2, np.pi, 0.25, points=14), 0.011, "spout", sides=12)
    parts = [(base, mat), (riser, mat), (spout, mat)]
    if rng.random() < 0.6:   # a single lever on top or on the side
        lever = tube([(0, 0, height * 0.55), (-0.02, 0, height * 0.6), (-0.07, 0, height * 0.62)], 0.006, "handle",
                     sides=10, aspect=0.5)
        parts.append((lever.moved(rotation("z", u(rng, 0.5, 2.6))), mat))
    else:                     # two cross or knob handles left and right
        for side in (-1, 1):
            stem = tube([(0, side * 0.02, 0.03), (0, side * 0.07, 0.03)], 0.008, "handle", sides=10)
            cross = tube([(-0.025, side * 0.07, 0.05), (0.025, side * 0.07, 0.05)], 0.006, "handle", sides=8)
            post = tube([(0, side * 0.07, 0.03), (0, side * 0.07, 0.055)], 0.009, "handle", sides=10)
            parts += [(stem, mat), (cross, mat), (post, mat)]
    return parts


def sink(rng, textures) -> Components:
    width, length, depth = u(rng, 0.35, 0.5), u(rng, 0.4, 0.7), u(rng, 0.12, 0.2)
    slab_mat = material(rng, ("white", "grey", "black", "cream", "wood"), pattern_share=0.5, textures=textures)
    basin_mat = material(rng, ("metal", "white"), finish="metallic")
    top = 0.03
    rim = 0.05
    parts = [(box((width + 2 * rim, rim, top), "counter", centre=(0, (length + rim) / 2, depth - top / 2)), slab_mat),
             (box((width + 2 * rim, rim, top), "counter", centre=(0, -(length + rim) / 2, depth - top / 2)), slab_mat),
             (box((rim, length, top), "counter", centre=((width + rim) / 2, 0, depth - top / 2)), slab_mat),
             (box((rim, length, top), "counter", centre=(-(width + rim) / 2, 0, depth - top / 2)), slab_mat),
             (box((width, length, 0.01), "inside", centre=(0, 0, 0.005)), basin_mat)]
    for size, centre in (((0.004, length, depth), (width / 2, 0, depth / 2)), ((0.004, length, depth), (-width / 2, 0, depth / 2)),
                         ((width, 0.004, depth), (0, length / 2, depth / 2)), ((width, 0.004, depth), (0, -length / 2, depth / 2))):
        parts.append((box(size, "inside", centre=centre), basin_mat))
    return parts


def laptop(rng, textures) -> Components:
    width, depth = u(rng, 0.28, 0.38), u(rng, 0.19, 0.26)
    shell = material(rng, ("grey", "metal", "black", "dark metal"), finish="satin")
    base = box((depth, width, 0.015), "body", centre=(0, 0, 0.0075))
    keys = box((depth * 0.5, width * 0.85, 0.002), "keyboard", centre=(-depth * 0.1, 0, 0.016))
    pad = box((depth * 0.22, width * 0.3, 0.001), "body", centre=(depth * 0.33, 0, 0.0155))
    angle = u(rng, 1.7, 2.1)
    lid = box((0.008, width, depth), "lid", centre=(0, 0, depth / 2))
    screen = box((0.002, width * 0.92, depth * 0.88), "screen", centre=(0.005, 0, depth / 2))
    tilt = rotation("y", -(angle - np.pi / 2))
    hinge = (-depth / 2, 0, 0.015)
    keymat = material(rng, ("black", "dark metal", "grey"))
    keymat.texture = _keyboard_texture(rng)
    keymat.rgba = (1.0, 1.0, 1.0, 1.0)
    return [(base, shell), (keys, keymat), (pad, shell), (lid.moved(tilt, hinge), shell),
            (screen.moved(tilt, hinge), material(rng, ("black", "blue", "dark metal"), finish="glossy",
                                                  pattern_share=0.6, textures=textures))]


def _keyboard_texture(rng) -> np.ndarray:
    size = 128
    img = np.full((size, size, 3), rng.uniform(10, 40), np.float32)
    key = rng.uniform(40, 220)
    for r in range(5):
        for c in range(12):
            y, x = 4 + r * 24, 2 + c * 10
            img[y:y + 18, x:x + 8] = key
    return img.astype(np.uint8)


# -- plants, vegetables and fruit ------------------------------------------------------------------

def potted_plant(rng, textures) -> Components:
    radius, height = u(rng, 0.06, 0.12), u(rng, 0.08, 0.16)
    pot_shape = vessel(radius, height, 0.006, taper=u(rng, 0.65, 0.85), rim="pot")
    pot_shape.labels[pot_shape.labels != "pot"] = "pot"
    soil_z = height * u(rng, 0.75, 0.9)
    soil_r = (radius * (u(rng, 0.65, 0.85) + 0.15)) - 0.008
    soil = cylinder(soil_r, 0.01, "soil", z0=soil_z - 0.01, sections=28)
    parts = [(pot_shape, material(rng, ("terracotta", "terracotta", "white", "grey", "black", "blue"))),
             (soil, material(rng, "soil", finish="matte", pattern_share=1.0))]
    leaf_mat = material(rng, "leaf")
    for _ in range(int(rng.integers(3, 8))):   # a few upright stems with leaves: the soil stays visible
        a = rng.uniform(0, 2 * np.pi)
        rr = rng.uniform(0, soil_r * 0.4)
        base = np.array([rr * np.cos(a), rr * np.sin(a), soil_z])
        top = base + np.array([np.cos(a) * u(rng, 0.02, 0.06), np.sin(a) * u(rng, 0.02, 0.06), u(rng, 0.08, 0.25)])
        stem = tube([base, top], 0.003, "leaves", sides=6)
        leaf = sphere(u(rng, 0.02, 0.04), "leaves", rings=6, sections=10, scale=(1.0, 0.45, 0.15))
        leaf = leaf.moved(rotation("z", a)).moved(rotation("x", rng.uniform(-0.5, 0.5)), top)
        parts += [(stem, leaf_mat), (leaf, leaf_mat)]
    return parts


def carrot(rng, textures) -> Components:
    length, radius = u(rng, 0.12, 0.2), u(rng, 0.012, 0.02)
    t = np.linspace(0, 1, 10)[1:]   # a tapered root: thin tip at z = 0, widest at the top
    profile = [(0.0, 0.0)] + [(radius * np.sqrt(x) + 0.002, length * x) for x in t] + [(0.0, length)]
    body = lathe(profile, ["root"] * (len(profile) - 1), sections=16)
    body = body.moved(rotation("y", -np.pi / 2)).moved(offset=(length / 2, 0, radius))
    leaves = [tube([(-length / 2, 0, radius), (-length / 2 - u(rng, 0.05, 0.1), rng.uniform(-0.02, 0.02),
                                               radius + rng.uniform(-0.005, 0.02))], 0.002, "leaves", sides=5)
              for _ in range(int(rng.integers(3, 7)))]
    return [(body, material(rng, "orange", finish="satin"))] + [(l, material(rng, "leaf")) for l in leaves]


def fruit_shape(rng, radius, scale, colour_family) -> Components:
    body = sphere(radius, "body", scale=scale).moved(offset=(0, 0, radius * scale[2]))
    stem = tube([(0, 0, 2 * radius * scale[2] - 0.003), (0.003, 0, 2 * radius * scale[2] + 0.012)], 0.0022, "stem", sides=6)
    return [(body, material(rng, colour_family, finish="satin", pattern_share=0.3)), (stem, material(rng, "brown"))]


def apple(rng, textures) -> Components:
    return fruit_shape(rng, u(rng, 0.035, 0.045), (1, 1, 0.9), ("red", "green", "yellow"))


def orange(rng, textures) -> Components:
    return fruit_shape(rng, u(rng, 0.035, 0.045), (1, 1, 0.95), "orange")


def banana(rng, textures) -> Components:
    path = arc((0, 0, 0.11), 0.1, -np.pi / 2 - 0.7, -np.pi / 2 + 0.7, points=14)
    path[:, 2] -= path[:, 2].min() - 0.018
    radius = 0.017 * np.sin(np.linspace(0.25, np.pi - 0.25, 14))
    body = tube(path, radius + 0.003, "body", sides=7)
    stem = tube([path[-1], path[-1] + (0.02, 0, 0.01)], 0.004, "stem", sides=6)
    return [(body, material(rng, "yellow", finish="satin")), (stem, material(rng, "brown"))]


# -- clutter: objects no instruction asks about, so that the head learns to stay dark on them ----------

def box_item(rng, textures) -> Components:
    """A carton or box (cereal, tissues)."""
    size = (u(rng, 0.05, 0.2), u(rng, 0.1, 0.3), u(rng, 0.04, 0.3))
    return [(box(size, "body", centre=(0, 0, size[2] / 2)), material(rng, PLASTIC, pattern_share=0.9, textures=textures))]


def book(rng, textures) -> Components:
    """A book or a sheaf of printed paper, lying flat."""
    size = (u(rng, 0.15, 0.3), u(rng, 0.1, 0.22), u(rng, 0.002, 0.05))
    cover = material(rng, PLASTIC + ("white", "cream"), pattern_share=0.95, textures=textures)
    return [(box(size, "body", centre=(0, 0, size[2] / 2)), cover)]


def tablet(rng, textures) -> Components:
    """A tablet or phone lying flat: a dark glass face in a frame."""
    width, length = u(rng, 0.07, 0.2), u(rng, 0.14, 0.28)
    frame = box((length, width, 0.008), "body", centre=(0, 0, 0.004))
    glass = box((length * 0.92, width * 0.88, 0.001), "body", centre=(0, 0, 0.0085))
    return [(frame, material(rng, ("black", "grey", "white", "metal"))),
            (glass, material(rng, ("black", "dark metal", "blue"), finish="glossy", pattern_share=0.4, textures=textures))]


def toy(rng, textures) -> Components:
    """A lump of bright primitives (a toy, a gadget, a dumbbell)."""
    pieces = []
    for _ in range(int(rng.integers(2, 5))):
        offset = (u(rng, -0.05, 0.05), u(rng, -0.05, 0.05), u(rng, 0.02, 0.08))
        kind = rng.integers(3)
        shape = (sphere(u(rng, 0.015, 0.05), "body").moved(offset=offset) if kind == 0 else
                 box((u(rng, 0.02, 0.1), u(rng, 0.02, 0.1), u(rng, 0.02, 0.1)), "body", centre=offset) if kind == 1 else
                 cylinder(u(rng, 0.01, 0.04), u(rng, 0.03, 0.12), "body", z0=offset[2] - 0.02).moved(offset=offset[:2] + (0,)))
        pieces.append((shape, material(rng, PLASTIC + ("pastel",), finish="glossy")))
    lo = min(float(s.vertices[:, 2].min()) for s, _ in pieces)
    return [(s.moved(offset=(0, 0, -lo)), m) for s, m in pieces]


def towel(rng, textures) -> Components:
    """A folded cloth or a place mat."""
    size = (u(rng, 0.15, 0.4), u(rng, 0.15, 0.4), u(rng, 0.003, 0.03))
    return [(box(size, "body", centre=(0, 0, size[2] / 2)),
             material(rng, PLASTIC + ("cream", "white", "grey"), finish="matte", pattern_share=0.9, textures=textures))]


CATEGORIES: dict[str, Category] = {
    "mug": Category(mug, ("handle", "inside", "rim", "body")),
    "cup": Category(cup, ("handle", "inside", "rim", "body", "saucer")),
    "glass": Category(glass, ("inside", "rim", "body")),
    "wine glass": Category(wine_glass, ("inside", "rim", "body", "stem", "base")),
    "bowl": Category(bowl, ("inside", "rim", "body")),
    "plate": Category(plate, ("surface", "rim", "body")),
    "bottle": Category(bottle, ("cap", "neck", "body")),
    "can": Category(can, ("lid", "body")),
    "jar": Category(jar, ("lid", "body")),
    "pan": Category(pan, ("handle", "inside", "rim", "body")),
    "pot": Category(pot, ("handle", "inside", "rim", "body", "lid", "knob")),
    "kettle": Category(kettle, ("handle", "spout", "lid", "body")),
    "teapot": Category(teapot, ("handle", "spout", "lid", "body")),
    "pitcher": Category(pitcher, ("handle", "spout", "inside", "rim", "body")),
    "bucket": Category(bucket, ("handle", "inside", "rim", "body")),
    "knife": Category(knife, ("handle", "blade")),
    "spatula": Category(spatula, ("handle", "head")),
    "spoon": Category(spoon, ("handle", "head")),
    "ladle": Category(ladle, ("handle", "head")),
    "fork": Category(fork, ("handle", "tines")),
    "hammer": Category(hammer, ("handle", "head")),
    "screwdriver": Category(screwdriver, ("handle", "tip")),
    "scissors": Category(scissors, ("handle", "blade")),
    "toothbrush": Category(toothbrush, ("handle", "head")),
    "cabinet": Category(cabinet, ("handle", "door", "body")),
    "drawer": Category(drawer, ("handle", "drawer", "body")),
    "microwave": Category(microwave, ("handle", "door", "button", "body")),
    "fridge": Category(fridge, ("handle", "door", "body")),
    "faucet": Category(faucet, ("handle", "spout", "base")),
    "sink": Category(sink, ("inside", "counter")),
    "laptop": Category(laptop, ("keyboard", "screen", "lid", "body")),
    "potted plant": Category(potted_plant, ("soil", "leaves", "pot")),
    "carrot": Category(carrot, ("root", "leaves")),
    "apple": Category(apple, ("body", "stem")),
    "orange": Category(orange, ("body", "stem")),
    "banana": Category(banana, ("body", "stem")),
    "box": Category(box_item, ("body",)),
    "book": Category(book, ("body",)),
    "tablet": Category(tablet, ("body",)),
    "toy": Category(toy, ("body",)),
    "towel": Category(towel, ("body",)),
}
