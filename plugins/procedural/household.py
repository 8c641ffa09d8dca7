"""More categories of the procedural factory: everyday objects of homes and offices.

The same conventions as :mod:`.categories`: sizes in metres, objects stand on z = 0 centred on the
z axis, tools lie flat with their working end along +x, furniture faces +x. :data:`CATEGORIES` here
is merged into the factory's registry.
"""

from __future__ import annotations

import numpy as np

from .categories import (CERAMIC, METAL, PLASTIC, WOOD, Category, Components, _densify, can, flat_tool, fruit_shape,
                         side_handle, u, vessel)
from .materials import material
from .shapes import Shape, arc, box, cylinder, lathe, merge, rotation, slab, sphere, tube

FABRIC = ("red", "blue", "green", "grey", "black", "brown", "cream", "pastel", "orange", "yellow")
ALONG_Y = rotation("x", np.pi / 2)    # a z-axis solid turned to lie along y
ALONG_X = rotation("y", np.pi / 2)    # ... along x


# -- small shape helpers -----------------------------------------------------------------------------

def grounded(parts: Components) -> Components:
    """The components shifted up or down so that their lowest point is on z = 0."""
    lo = min(float(s.vertices[:, 2].min()) for s, _ in parts)
    return [(s.moved(offset=(0, 0, -lo)), m) for s, m in parts]


def dome(half_x: float, half_y: float, height: float, label: str, rings: int = 6, sections: int = 24) -> Shape:
    """A solid half-ellipsoid on z = 0 (a mouse's shell, a shoe's toe, a soap bar's top)."""
    t = np.linspace(0, np.pi / 2, rings + 1)
    profile = [(0.0, 0.0)] + [(float(np.cos(a)), height * float(np.sin(a))) for a in t]
    profile[-1] = (0.0, height)
    return lathe(profile, [label] * (len(profile) - 1), sections, squash=(half_x, half_y))


def grid(rows: int, cols: int, size, pitch: tuple[float, float], label: str, centre=(0.0, 0.0, 0.0)) -> Shape:
    """`rows` x `cols` boxes of `size` in the xy plane, `pitch` apart (keys, buttons, outlets, bristles)."""
    cx, cy, cz = centre
    return merge(*[box(size, label, centre=(cx + (r - (rows - 1) / 2) * pitch[0], cy + (c - (cols - 1) / 2) * pitch[1], cz))
                   for r in range(rows) for c in range(cols)])


def rod(a, b, radius, label: str, sides: int = 8) -> Shape:
    return tube([a, b], radius, label, sides=sides)


def disc_along_x(radius: float, thickness: float, label: str, centre, sections: int = 24) -> Shape:
    """A cylinder whose flat faces look along +x, centred on `centre` (a clock face, a lens, a wheel's side)."""
    return cylinder(radius, thickness, label, z0=-thickness / 2, sections=sections).moved(ALONG_X, centre)


def disc_along_y(radius: float, thickness: float, label: str, centre, sections: int = 20) -> Shape:
    return cylinder(radius, thickness, label, z0=-thickness / 2, sections=sections).moved(ALONG_Y, centre)


def lying_lathe(profile, labels, sections: int = 16, squash=(1.0, 1.0)) -> Shape:
    """A solid of revolution along z, turned to lie along +x (its profile's z becomes x)."""
    return lathe(profile, labels, sections, squash=squash).moved(ALONG_X)


# -- office and electronics --------------------------------------------------------------------------

def computer_mouse(rng, textures) -> Components:
    half_l, half_w, h = u(rng, 0.045, 0.06), u(rng, 0.027, 0.035), u(rng, 0.028, 0.04)
    shell = material(rng, ("black", "grey", "white", "dark metal", "blue", "red"), finish="satin")
    top = lambda x, y: h * np.sqrt(max(0.0, 1 - (x / half_l) ** 2 - (y / half_w) ** 2))
    bx = half_l * 0.45
    buttons = merge(*[box((half_l * 0.5, half_w * 0.45, 0.004), "button", centre=(bx, s * half_w * 0.27, top(bx, half_w * 0.5)))
                      for s in (-1, 1)])
    wheel = disc_along_y(0.0075, 0.005, "wheel", (bx * 0.9, 0, top(bx * 0.9, 0) + 0.001), sections=14)
    return [(dome(half_l, half_w, h, "body"), shell), (buttons, shell if rng.random() < 0.6 else material(rng, ("black", "grey"))),
            (wheel, material(rng, ("black", "grey", "dark metal")))]


def keyboard(rng, textures) -> Components:
    rows, cols, pitch = int(rng.integers(4, 6)), int(rng.integers(10, 15)), u(rng, 0.017, 0.02)
    depth, width = rows * pitch + u(rng, 0.02, 0.05), cols * pitch + u(rng, 0.015, 0.04)
    base_h = u(rng, 0.012, 0.02)
    keys = grid(rows, cols, (pitch * 0.8, pitch * 0.8, 0.008), (pitch, pitch), "keys", centre=(pitch * 0.5, 0, base_h + 0.002))
    space = box((pitch * 0.8, pitch * cols * 0.45, 0.008), "keys", centre=(pitch * (0.5 - (rows + 1) / 2), 0, base_h + 0.002))
    base = box((depth + pitch, width, base_h), "body", centre=(0, 0, base_h / 2))
    return [(base, material(rng, ("black", "grey", "white", "dark metal"))), (merge(keys, space), material(rng, ("black", "white", "grey")))]


def remote_control(rng, textures) -> Components:
    length, width, h = u(rng, 0.14, 0.21), u(rng, 0.04, 0.055), u(rng, 0.015, 0.025)
    body = box((length, width, h), "body", centre=(0, 0, h / 2))
    rows, cols = int(rng.integers(4, 7)), 3
    keys = grid(rows, cols, (0.008, 0.009, 0.004), (0.013, 0.013), "button", centre=(-length * 0.1, 0, h + 0.001))
    power = cylinder(0.005, 0.004, "button", z0=h - 0.001, sections=12).moved(offset=(length * 0.38, width * 0.25, 0))
    return [(body, material(rng, ("black", "grey", "dark metal", "white"))), (keys, material(rng, ("grey", "white", "black", "blue"))),
            (power, material(rng, "red"))]


def game_controller(rng, textures) -> Components:
    w, d, h = u(rng, 0.1, 0.13), u(rng, 0.045, 0.06), u(rng, 0.022, 0.03)
    shell = material(rng, ("black", "white", "grey", "blue", "red"), finish="satin")
    centre = box((d, w * 0.7, h), "body", centre=(0, 0, h / 2))
    grips = merge(*[sphere(d * 0.5, "grip", rings=8, sections=12, scale=(1.0, 0.8, h / d)).moved(offset=(-d * 0.3, s * w * 0.42, h / 2))
                    for s in (-1, 1)])
    face = merge(*[cylinder(0.0045, 0.004, "button", z0=h - 0.001, sections=10).moved(offset=(dx, w * 0.25 + dy, 0))
                   for dx, dy in ((0.009, 0), (-0.009, 0), (0, 0.009), (0, -0.009))])
    dpad = merge(box((0.018, 0.006, 0.004), "button", centre=(0, -w * 0.25, h + 0.001)),
                 box((0.006, 0.018, 0.004), "button", centre=(0, -w * 0.25, h + 0.001)))
    sticks = merge(*[merge(cylinder(0.004, 0.008, "joystick", z0=h - 0.001, sections=10),
                           cylinder(0.008, 0.004, "joystick", z0=h + 0.007, sections=14)).moved(offset=(-d * 0.25, s * w * 0.1, 0))
                     for s in (-1, 1)])
    return grounded([(centre, shell), (grips, shell), (merge(face, dpad), material(rng, PLASTIC)),
                     (sticks, material(rng, ("black", "grey", "dark metal")))])


def headphones(rng, textures) -> Components:
    span, cup_r = u(rng, 0.07, 0.09), u(rng, 0.03, 0.045)
    cups = merge(*[disc_along_y(cup_r, u(rng, 0.025, 0.035), "ear cup", (0, s * span, cup_r), sections=20) for s in (-1, 1)])
    band = tube(arc((0, 0, cup_r), span, 0.0, np.pi, points=16), u(rng, 0.006, 0.01), "headband", sides=8,
                aspect=u(rng, 0.4, 0.8)).moved(rotation("z", np.pi / 2))
    mat = material(rng, ("black", "white", "grey", "blue", "red", "pastel"), finish="satin")
    return [(cups, mat), (band, mat if rng.random() < 0.6 else material(rng, ("black", "grey", "metal")))]


def phone(rng, textures) -> Components:
    length, width, h = u(rng, 0.13, 0.165), u(rng, 0.063, 0.078), u(rng, 0.007, 0.01)
    frame = box((length, width, h), "body", centre=(0, 0, h / 2))
    screen = box((length * 0.94, width * 0.9, 0.001), "screen", centre=(0, 0, h + 0.0004))
    button = box((0.02, 0.002, h * 0.4), "button", centre=(length * 0.2, width / 2 + 0.001, h / 2))
    shell = material(rng, ("black", "grey", "white", "metal", "blue", "pastel"))
    return [(frame, shell), (screen, material(rng, ("black", "dark metal", "blue"), finish="glossy", pattern_share=0.5, textures=textures)),
            (button, shell)]


def calculator(rng, textures) -> Components:
    length, width, h = u(rng, 0.13, 0.18), u(rng, 0.075, 0.095), u(rng, 0.01, 0.02)
    body = box((length, width, h), "body", centre=(0, 0, h / 2))
    screen = box((length * 0.18, width * 0.8, 0.002), "screen", centre=(length * 0.33, 0, h + 0.0005))
    keys = grid(5, 4, (length * 0.09, width * 0.17, 0.004), (length * 0.12, width * 0.22), "button", centre=(-length * 0.1, 0, h + 0.001))
    return [(body, material(rng, ("black", "grey", "dark metal", "white"))), (screen, material(rng, ("grey", "green"), finish="glossy")),
            (keys, material(rng, ("black", "grey", "white", "orange")))]


def stapler(rng, textures) -> Components:
    length, width = u(rng, 0.12, 0.17), u(rng, 0.03, 0.04)
    base = box((length, width, 0.01), "base", centre=(0, 0, 0.005))
    hinge = box((0.02, width * 0.8, 0.02), "base", centre=(-length / 2 + 0.01, 0, 0.02))
    top = box((length * 0.95, width * 0.85, 0.016), "top", centre=(0, 0, 0.008)).moved(rotation("y", u(rng, 0.02, 0.08)))
    top = top.moved(offset=(0.0, 0, 0.03))
    mat = material(rng, ("black", "red", "blue", "grey", "metal"), finish="glossy")
    return [(merge(base, hinge), material(rng, ("black", "grey", "dark metal"))), (top, mat)]


def tape_dispenser(rng, textures) -> Components:
    length, width, h = u(rng, 0.1, 0.15), u(rng, 0.04, 0.055), u(rng, 0.05, 0.07)
    body = slab([(-length / 2, 0), (length / 2, 0), (length / 2, h * 0.55), (length * 0.1, h), (-length / 2, h * 0.7)],
                width, "body").moved(ALONG_Y.T)
    roll_r = h * 0.38
    roll = disc_along_y(roll_r, width * 0.55, "tape", (-length * 0.08, 0, h * 0.62), sections=20)
    blade = box((0.004, width * 0.7, 0.012), "blade", centre=(length / 2 + 0.002, 0, h * 0.6))
    return [(body, material(rng, ("black", "grey", "red", "blue", "dark metal"))), (roll, material(rng, "glass", alpha=0.7)),
            (blade, material(rng, "metal", finish="metallic"))]


def notebook(rng, textures) -> Components:
    length, width, h = u(rng, 0.18, 0.3), u(rng, 0.13, 0.22), u(rng, 0.006, 0.02)
    cover = box((length, width, h), "body", centre=(0, 0, h / 2 + 0.002))
    parts = [(cover, material(rng, PLASTIC + ("cream", "brown"), pattern_share=0.6, textures=textures))]
    if rng.random() < 0.6:   # a wire spiral along one long edge
        spiral = tube([(-length / 2, -width / 2, h / 2 + 0.002), (length / 2, -width / 2, h / 2 + 0.002)], h / 2 + 0.002, "spine", sides=8)
        parts.append((spiral, material(rng, METAL + ("black",), finish="metallic")))
    return parts


def writing_tool(rng, length, radius, sides, cap_share, body_families) -> Components:
    """A pen, pencil, marker or glue stick lying along x: barrel, a conical tip at +x or a cap over it."""
    tip_len = radius * u(rng, 2.0, 3.5)
    body = tube([(-length / 2, 0, 0), (length / 2 - tip_len, 0, 0)], radius, "body", sides=sides)
    tip = tube([(length / 2 - tip_len, 0, 0), (length / 2, 0, 0)], (radius, radius * 0.15), "tip", sides=sides)
    mat = material(rng, body_families, finish="glossy")
    parts = [(body, mat)]
    if rng.random() < cap_share:
        cap = tube([(length / 2 - tip_len * 2.2, 0, 0), (length / 2 + 0.004, 0, 0)], radius * 1.12, "cap", sides=12)
        parts.append((cap, material(rng, PLASTIC)))
    else:
        parts.append((tip, material(rng, ("black", "metal", "dark metal"))))
    return [(s.moved(offset=(0, 0, radius * 1.12)), m) for s, m in parts]


def pen(rng, textures) -> Components:
    return writing_tool(rng, u(rng, 0.13, 0.15), u(rng, 0.004, 0.006), 12, 0.4, PLASTIC + METAL)


def marker(rng, textures) -> Components:
    return writing_tool(rng, u(rng, 0.11, 0.14), u(rng, 0.007, 0.01), 14, 0.7, PLASTIC)


def pencil(rng, textures) -> Components:
    length, radius = u(rng, 0.1, 0.19), 0.0038
    parts = writing_tool(rng, length, radius, 6, 0.0, ("yellow", "red", "blue", "green", "wood"))
    eraser = tube([(-length / 2 - 0.012, 0, radius * 1.12), (-length / 2, 0, radius * 1.12)], radius * 1.02, "eraser", sides=10)
    return parts + [(eraser, material(rng, ("pastel", "red"), finish="matte"))]


def glue_stick(rng, textures) -> Components:
    radius, height = u(rng, 0.01, 0.015), u(rng, 0.07, 0.1)
    body = cylinder(radius, height * 0.7, "body", sections=20)
    cap = cylinder(radius * 1.06, height * 0.32, "cap", z0=height * 0.69, sections=20)
    return [(body, material(rng, ("white", "blue", "yellow", "red", "green"), pattern_share=0.5)), (cap, material(rng, PLASTIC))]


def ruler(rng, textures) -> Components:
    length, width = u(rng, 0.15, 0.32), u(rng, 0.025, 0.04)
    thickness = u(rng, 0.0055, 0.008)
    return [(box((length, width, thickness), "body", centre=(0, 0, thickness / 2)),
             material(rng, ("wood", "metal", "glass", "white", "yellow"), pattern_share=0.6))]


def eraser(rng, textures) -> Components:
    size = (u(rng, 0.035, 0.06), u(rng, 0.016, 0.025), u(rng, 0.008, 0.014))
    return [(box(size, "body", centre=(0, 0, size[2] / 2)), material(rng, ("pastel", "white", "red", "blue"), finish="matte", pattern_share=0.4))]


def desk_lamp(rng, textures) -> Components:
    base_r, lower, upper = u(rng, 0.06, 0.09), u(rng, 0.2, 0.3), u(rng, 0.18, 0.28)
    base = cylinder(base_r, 0.02, "base", sections=24)
    elbow = np.array([u(rng, -0.06, 0.02), 0, 0.02 + lower])
    head = elbow + np.array([upper * 0.9, 0, -upper * 0.2])
    arm = merge(rod((0, 0, 0.02), elbow, 0.007, "arm"), rod(elbow, head, 0.006, "arm"))
    shade_r = u(rng, 0.05, 0.075)
    shade = lathe([(0, 0), (shade_r, 0), (shade_r * 0.35, shade_r * 1.1), (0, shade_r * 1.1)], ["shade"] * 3, sections=20)
    shade = shade.moved(offset=head - (0, 0, shade_r * 0.9))
    switch = box((0.02, 0.015, 0.01), "switch", centre=(base_r * 0.55, 0, 0.025))
    mat = material(rng, ("black", "white", "grey", "metal", "red", "green"), finish="satin")
    return [(base, mat), (arm, material(rng, METAL + ("black",), finish="metallic")), (shade, mat), (switch, material(rng, ("black", "grey")))]


def lamp(rng, textures) -> Components:
    base_r, base_h = u(rng, 0.05, 0.09), u(rng, 0.15, 0.35)
    base = lathe([(0, 0), (base_r, 0), (base_r * u(rng, 0.9, 1.3), base_h * 0.5), (base_r * 0.35, base_h * 0.95),
                  (0.012, base_h), (0, base_h)], ["base"] * 5, sections=24)
    shade_r, shade_h = u(rng, 0.1, 0.17), u(rng, 0.12, 0.22)
    shade = lathe([(0, 0), (shade_r, 0), (shade_r * u(rng, 0.55, 0.85), shade_h), (0, shade_h)], ["shade"] * 3, sections=28)
    shade = shade.moved(offset=(0, 0, base_h))
    switch = box((0.012, 0.02, 0.01), "switch", centre=(base_r * 0.9, 0, 0.02))
    return [(base, material(rng, CERAMIC + WOOD + METAL, pattern_share=0.3, textures=textures)),
            (shade, material(rng, ("cream", "white", "pastel", "grey", "green", "blue"), finish="matte", pattern_share=0.3)),
            (switch, material(rng, ("black", "brass", "white")))]


def clock_face(rng, radius, centre) -> tuple[Shape, np.ndarray]:
    """A round face looking along +x with two hands (one shape, labelled "face")."""
    face = disc_along_x(radius, 0.004, "face", centre, sections=28)
    x = centre[0] + 0.003
    hands = [box((0.002, 0.003, radius * 0.7), "face", centre=(0, 0, radius * 0.3)).moved(rotation("x", rng.uniform(0, 2 * np.pi))),
             box((0.002, 0.004, radius * 0.5), "face", centre=(0, 0, radius * 0.2)).moved(rotation("x", rng.uniform(0, 2 * np.pi)))]
    return face, merge(*[h.moved(offset=(x, centre[1], centre[2])) for h in hands])


def clock(rng, textures) -> Components:
    radius, depth = u(rng, 0.08, 0.16), u(rng, 0.025, 0.045)
    body = disc_along_x(radius, depth, "body", (0, 0, radius + 0.012), sections=28)
    foot = box((depth * 1.6, radius * 0.8, 0.012), "body", centre=(0, 0, 0.006))
    face, hands = clock_face(rng, radius * 0.88, (depth / 2, 0, radius + 0.012))
    return [(merge(body, foot), material(rng, WOOD + METAL + ("black", "white", "red"))), (face, material(rng, ("white", "cream"))),
            (hands, material(rng, "black"))]


def alarm_clock(rng, textures) -> Components:
    radius, depth = u(rng, 0.04, 0.06), u(rng, 0.03, 0.05)
    mat = material(rng, ("red", "black", "white", "blue", "green", "metal", "pastel"), finish="glossy")
    body = disc_along_x(radius, depth, "body", (0, 0, radius + 0.008), sections=24)
    legs = merge(*[rod((0, s * radius * 0.5, 0.01), (0, s * radius * 0.75, 0), 0.004, "body") for s in (-1, 1)])
    bells = merge(*[sphere(radius * 0.35, "body", rings=6, sections=12, scale=(1, 1, 0.6)).moved(offset=(0, s * radius * 0.6, radius * 1.95 + 0.008))
                    for s in (-1, 1)])
    button = cylinder(0.008, 0.01, "button", z0=radius * 2 + 0.005, sections=12)
    face, hands = clock_face(rng, radius * 0.85, (depth / 2, 0, radius + 0.008))
    return [(merge(body, legs, bells), mat), (button, material(rng, METAL + ("black",))), (face, material(rng, ("white", "cream"))),
            (hands, material(rng, "black"))]


def picture_frame(rng, textures) -> Components:
    width, height, border = u(rng, 0.12, 0.3), u(rng, 0.1, 0.25), u(rng, 0.01, 0.03)
    depth = 0.015
    z0 = height / 2
    frame = merge(box((depth, width, border), "frame", centre=(0, 0, border / 2)),
                  box((depth, width, border), "frame", centre=(0, 0, height - border / 2)),
                  *[box((depth * 0.96, border, height - 2 * border), "frame", centre=(0, s * (width / 2 - border / 2), z0)) for s in (-1, 1)])
    picture = box((0.004, width - 2 * border, height - 2 * border), "picture", centre=(0.002, 0, z0))
    stand = box((0.005, width * 0.15, height * 0.8), "frame", centre=(0, 0, height * 0.4)).moved(rotation("y", -0.35))
    stand = stand.moved(offset=(-height * 0.15, 0, 0))
    pic = material(rng, PLASTIC + ("cream", "pastel"), pattern_share=1.0, textures=textures)
    return grounded([(merge(frame, stand), material(rng, WOOD + METAL + ("black", "white"), pattern_share=0.3)), (picture, pic)])


def power_strip(rng, textures) -> Components:
    n = int(rng.integers(3, 7))
    length, width, h = n * 0.04 + 0.05, u(rng, 0.045, 0.06), u(rng, 0.03, 0.04)
    body = box((length, width, h), "body", centre=(0, 0, h / 2))
    outlets = grid(n, 1, (0.025, 0.025, 0.002), (0.04, 0.0), "outlet", centre=(-0.015, 0, h + 0.0005))
    switch = box((0.02, 0.015, 0.008), "switch", centre=(length / 2 - 0.02, 0, h + 0.003))
    cord = rod((-length / 2, 0, 0.006), (-length / 2 - 0.12, u(rng, -0.05, 0.05), 0.004), 0.004, "cord")
    return [(body, material(rng, ("white", "black", "grey"))), (outlets, material(rng, ("grey", "black", "white"))),
            (switch, material(rng, ("red", "orange", "black"))), (cord, material(rng, ("black", "white", "grey")))]


def flashlight(rng, textures) -> Components:
    length, radius = u(rng, 0.12, 0.25), u(rng, 0.012, 0.02)
    head_r = radius * u(rng, 1.2, 1.7)
    body = tube([(-length / 2, 0, 0), (length / 2 - 0.03, 0, 0)], radius, "body", sides=14)
    head = lying_lathe([(0, 0), (radius, 0), (head_r, 0.03), (head_r, 0.045), (0, 0.045)], ["head"] * 4)
    head = head.moved(offset=(length / 2 - 0.035, 0, 0))
    lens = disc_along_x(head_r * 0.85, 0.003, "head", (length / 2 + 0.011, 0, 0), sections=16)
    button = box((0.012, 0.01, 0.006), "button", centre=(0, 0, radius + 0.001))
    mat = material(rng, ("black", "metal", "dark metal", "red", "yellow", "blue"), finish="satin")
    return grounded([(body, mat), (head, mat), (lens, material(rng, "glass", finish="glossy")), (button, material(rng, ("black", "red", "grey")))])


# -- bags, clothes and things people carry -------------------------------------------------------------

def backpack(rng, textures) -> Components:
    width, depth, height = u(rng, 0.25, 0.35), u(rng, 0.12, 0.2), u(rng, 0.35, 0.48)
    fabric = material(rng, FABRIC, finish="matte", pattern_share=0.3, textures=textures)
    body = merge(box((depth, width, height * 0.85), "body", centre=(0, 0, height * 0.425)),
                 disc_along_x(width / 2, depth, "body", (0, 0, height * 0.85 - width * 0.2), sections=20))
    pocket = box((depth * 0.35, width * 0.75, height * 0.35), "pocket", centre=(depth * 0.6, 0, height * 0.25))
    handle = tube(arc((-depth * 0.2, 0, height * 0.95), 0.03, 0.1, np.pi - 0.1, points=8), 0.006, "handle", sides=8).moved(rotation("z", np.pi / 2))
    straps = merge(*[tube(_densify(np.array([(-depth / 2, s * width * 0.25, height * 0.8), (-depth / 2 - 0.04, s * width * 0.25, height * 0.5),
                                              (-depth / 2, s * width * 0.25, height * 0.12)]), 3), 0.01, "strap", sides=8, aspect=0.3)
                     for s in (-1, 1)])
    return [(body, fabric), (pocket, fabric if rng.random() < 0.6 else material(rng, FABRIC)), (handle, material(rng, ("black", "grey"))),
            (straps, material(rng, ("black", "grey") + FABRIC))]


def handbag(rng, textures) -> Components:
    width, depth, height = u(rng, 0.22, 0.35), u(rng, 0.08, 0.14), u(rng, 0.15, 0.25)
    body = slab([(-width / 2, 0), (width / 2, 0), (width / 2 * u(rng, 0.75, 0.95), height), (-width / 2 * u(rng, 0.75, 0.95), height)],
                depth, "body")
    handle = tube(arc((0, 0, height), width * 0.3, 0.0, np.pi, points=14), 0.007, "handle", sides=8)
    mat = material(rng, ("brown", "black", "red", "cream", "pastel", "blue"), finish="satin", pattern_share=0.2, textures=textures)
    return [(body, mat), (handle, mat if rng.random() < 0.6 else material(rng, ("brown", "black", "brass")))]


def shoe(rng, textures) -> Components:
    length, width = u(rng, 0.24, 0.3), u(rng, 0.08, 0.1)
    sole = box((length, width, 0.02), "sole", centre=(0, 0, 0.01))
    upper = dome(length * 0.5, width * 0.48, u(rng, 0.06, 0.09), "body", sections=20).moved(offset=(0, 0, 0.018))
    heel = box((length * 0.3, width * 0.9, u(rng, 0.06, 0.09)), "body", centre=(-length * 0.33, 0, 0.05))
    opening = sphere(width * 0.4, "opening", rings=6, sections=14, scale=(1.3, 1.0, 0.1)).moved(offset=(-length * 0.22, 0, 0.085))
    mat = material(rng, FABRIC + ("white",), finish="satin", pattern_share=0.3, textures=textures)
    return [(sole, material(rng, ("white", "black", "brown", "grey"))), (merge(upper, heel), mat), (opening, material(rng, ("black", "dark metal")))]


def hat(rng, textures) -> Components:
    radius, height = u(rng, 0.08, 0.1), u(rng, 0.06, 0.12)
    brim_r = radius * u(rng, 1.3, 1.9)
    brim = cylinder(brim_r, 0.006, "brim", sections=28)
    crown = lathe([(0, 0), (radius, 0), (radius * u(rng, 0.85, 1.0), height * 0.85), (radius * 0.5, height), (0, height)], ["body"] * 4,
                  sections=28)
    mat = material(rng, FABRIC + ("black",), finish="matte", pattern_share=0.3, textures=textures)
    return [(brim, mat), (crown.moved(offset=(0, 0, 0.004)), mat if rng.random() < 0.7 else material(rng, FABRIC))]


def glasses(rng, textures) -> Components:
    lens_r, gap, arm = u(rng, 0.02, 0.027), u(rng, 0.008, 0.014), u(rng, 0.12, 0.14)
    zc = lens_r + 0.002
    ys = [s * (lens_r + gap / 2) for s in (-1, 1)]
    lenses = merge(*[disc_along_x(lens_r, 0.002, "lens", (0, y, zc), sections=18) for y in ys])
    rims = [tube(arc((0, 0, 0), lens_r, 0, 2 * np.pi, plane="xy", points=17)[:-1], 0.0018, "frame", sides=6, closed=True)
            .moved(rotation("y", np.pi / 2), (0, y, zc)) for y in ys]
    bridge = rod((0, ys[0] + lens_r, zc + lens_r * 0.3), (0, ys[1] - lens_r, zc + lens_r * 0.3), 0.0015, "frame", sides=6)
    temples = [rod((0, y + np.sign(y) * lens_r, zc + lens_r * 0.3), (-arm, y + np.sign(y) * lens_r * 1.05, zc), 0.0015, "frame", sides=6)
               for y in ys]
    return [(lenses, material(rng, "glass", finish="glossy", alpha=u(rng, 0.3, 0.6))),
            (merge(*rims, bridge, *temples), material(rng, ("black", "brown", "metal", "red", "blue", "brass")))]


def umbrella(rng, textures) -> Components:
    length, radius = u(rng, 0.55, 0.85), u(rng, 0.025, 0.04)
    canopy = lying_lathe([(0, 0), (radius * 0.6, 0.0), (radius, length * 0.25), (0.004, length * 0.8), (0, length * 0.8)],
                         ["canopy"] * 4, sections=12)
    shaft = rod((length * 0.8, 0, 0), (length * 0.88, 0, 0), 0.003, "canopy")
    hook = merge(rod((-0.12, 0, 0), (0, 0, 0), 0.008, "handle"),
                 tube(arc((-0.12, 0, 0.03), 0.03, -np.pi / 2, -1.5 * np.pi, points=9), 0.01, "handle", sides=8))
    fabric = material(rng, FABRIC + ("black",), finish="satin", pattern_share=0.4)
    return grounded([(merge(canopy, shaft), fabric), (hook, material(rng, ("black", "wood", "brown", "red")))])


def wallet(rng, textures) -> Components:
    size = (u(rng, 0.09, 0.12), u(rng, 0.075, 0.1), u(rng, 0.01, 0.025))
    return [(box(size, "body", centre=(0, 0, size[2] / 2)), material(rng, ("brown", "black", "red", "blue", "cream"), finish="satin"))]


# -- kitchen -----------------------------------------------------------------------------------------

def cutting_board(rng, textures) -> Components:
    length, width, h = u(rng, 0.28, 0.45), u(rng, 0.18, 0.3), u(rng, 0.012, 0.03)
    board = box((length, width, h * 0.9), "body", centre=(0, 0, h * 0.45))
    top = box((length * 0.98, width * 0.98, h * 0.1), "surface", centre=(0, 0, h * 0.95))
    handle = box((u(rng, 0.05, 0.09), width * 0.3, h), "handle", centre=(length / 2 + 0.03, 0, h / 2))
    wood = material(rng, WOOD + ("white", "green", "black"), pattern_share=0.7, textures=textures)
    parts = [(board, wood), (top, wood)]
    return parts + [(handle, wood)] if rng.random() < 0.6 else parts


def rolling_pin(rng, textures) -> Components:
    length, radius = u(rng, 0.22, 0.35), u(rng, 0.022, 0.032)
    body = tube([(-length / 2, 0, 0), (length / 2, 0, 0)], radius, "body", sides=16)
    handles = merge(*[rod((s * length / 2, 0, 0), (s * (length / 2 + u(rng, 0.07, 0.1)), 0, 0), radius * 0.45, "handle", sides=10)
                      for s in (-1, 1)])
    wood = material(rng, WOOD + ("white", "metal"), pattern_share=0.5)
    return grounded([(body, wood), (handles, wood if rng.random() < 0.6 else material(rng, WOOD + ("red", "black")))])


def whisk(rng, textures) -> Components:
    head_len, head_r, n = u(rng, 0.12, 0.18), u(rng, 0.025, 0.035), int(rng.integers(3, 6))
    t = np.linspace(0, 2 * np.pi, 19)[:-1]
    shape = np.stack([head_len / 2 * (1 - np.cos(t)), np.zeros_like(t), head_r * np.sin(t) * np.sin(t / 2)], 1)
    loops = [tube(shape, 0.0012, "head", sides=5, closed=True).moved(rotation("x", np.pi * k / n)) for k in range(n)]
    mat = material(rng, "metal", finish="metallic")
    return grounded(flat_tool(u(rng, 0.1, 0.14), 0.011, merge(*loops), mat, material(rng, ("black", "wood", "metal", "red", "white")),
                              head_r))


def tongs(rng, textures) -> Components:
    length, spread = u(rng, 0.2, 0.3), u(rng, 0.02, 0.04)
    arms = merge(*[tube([(-length / 2, s * 0.006, 0), (length / 2, s * spread, 0)], 0.004, "handle", sides=8, aspect=0.5)
                   for s in (-1, 1)])
    hinge = disc_along_y(0.01, 0.018, "handle", (-length / 2, 0, 0), sections=12)
    tips = merge(*[box((0.04, 0.006, 0.015), "tip", centre=(length / 2 + 0.015, s * spread, 0)) for s in (-1, 1)])
    mat = material(rng, METAL + ("black", "red"), finish="metallic")
    return grounded([(merge(arms, hinge), mat), (tips, material(rng, ("black", "red", "grey", "metal")))])


def peeler(rng, textures) -> Components:
    w = u(rng, 0.035, 0.05)
    frame = tube(arc((0.0, 0, 0), w / 2, -np.pi / 2, np.pi / 2, plane="xy", points=10), 0.003, "blade", sides=6)
    blade = box((0.006, w * 0.9, 0.002), "blade", centre=(w / 2, 0, 0))
    return grounded(flat_tool(u(rng, 0.09, 0.12), 0.01, merge(frame, blade), material(rng, "metal", finish="metallic"),
                              material(rng, PLASTIC + ("wood",)), 0.01))


def grater(rng, textures) -> Components:
    base, top, height = u(rng, 0.09, 0.12), u(rng, 0.06, 0.08), u(rng, 0.18, 0.25)
    body = lathe([(0, 0), (base * 0.7, 0), (top * 0.7, height), (0, height)], ["surface"] * 3, sections=4).moved(rotation("z", np.pi / 4))
    handle = tube(arc((0, 0, height), top * 0.4, 0.0, np.pi, points=10), 0.006, "handle", sides=8)
    return [(body, material(rng, "metal", finish="metallic", pattern_share=0.6)), (handle, material(rng, ("black", "metal", "red", "grey")))]


def colander(rng, textures) -> Components:
    radius, height = u(rng, 0.1, 0.14), u(rng, 0.07, 0.11)
    body = vessel(radius, height, 0.003, taper=u(rng, 0.5, 0.7), base=0.02)
    foot = cylinder(radius * 0.45, 0.02, "body", sections=24)
    mat = material(rng, METAL + ("red", "white", "green", "blue"), finish="metallic", pattern_share=0.5)
    loops = [tube(arc((radius - 0.003, 0, height * 0.8), 0.018, -np.pi / 2, np.pi / 2, points=8), 0.004, "handle", sides=6)
             .moved(rotation("z", side)) for side in (0, np.pi)]
    return [(merge(body, foot), mat), (merge(*loops), mat)]


def salt_shaker(rng, textures) -> Components:
    radius, height = u(rng, 0.016, 0.025), u(rng, 0.06, 0.1)
    body = lathe([(0, 0), (radius, 0), (radius * u(rng, 0.8, 1.1), height * 0.5), (radius * 0.9, height * 0.8), (0, height * 0.8)],
                 ["body"] * 4, sections=20)
    cap = lathe([(0, 0), (radius * 0.95, 0), (radius * 0.85, height * 0.15), (0, height * 0.22)], ["cap"] * 3, sections=20)
    return [(body, material(rng, ("glass", "white", "cream"), alpha=u(rng, 0.6, 1.0), finish="glossy")),
            (cap.moved(offset=(0, 0, height * 0.79)), material(rng, METAL + ("black", "red", "white"), finish="metallic"))]


def pepper_grinder(rng, textures) -> Components:
    radius, height = u(rng, 0.022, 0.032), u(rng, 0.13, 0.22)
    body = lathe([(0, 0), (radius, 0), (radius * 0.8, height * 0.4), (radius * 1.05, height * 0.75), (radius * 0.9, height * 0.8),
                  (0, height * 0.8)], ["body"] * 5, sections=20)
    top = lathe([(0, 0), (radius * 0.95, 0), (radius * 0.9, height * 0.14), (0.004, height * 0.2), (0, height * 0.2)], ["knob"] * 4,
                sections=20)
    wood = material(rng, WOOD + ("black", "white", "metal"), pattern_share=0.4)
    return [(body, wood), (top.moved(offset=(0, 0, height * 0.8)), wood if rng.random() < 0.5 else material(rng, METAL + WOOD))]


def tray(rng, textures) -> Components:
    length, width, wall = u(rng, 0.3, 0.5), u(rng, 0.2, 0.35), u(rng, 0.02, 0.05)
    floor = box((length, width, 0.008), "surface", centre=(0, 0, 0.004))
    rims = merge(box((length, 0.008, wall), "rim", centre=(0, width / 2, wall / 2)), box((length, 0.008, wall), "rim", centre=(0, -width / 2, wall / 2)),
                 box((0.008, width, wall), "rim", centre=(length / 2, 0, wall / 2)), box((0.008, width, wall), "rim", centre=(-length / 2, 0, wall / 2)))
    handles = merge(*[bar_on_end(s * (length / 2 + 0.004), width * 0.35, wall) for s in (-1, 1)])
    mat = material(rng, WOOD + PLASTIC + METAL, pattern_share=0.4, textures=textures)
    return [(floor, mat), (rims, mat), (handles, mat if rng.random() < 0.6 else material(rng, METAL + WOOD + ("black",)))]


def bar_on_end(x: float, length: float, height: float) -> Shape:
    """A tray's or a box's carrying bar along y at the end x, standing out by a finger's width."""
    out = np.sign(x) * 0.025
    return merge(rod((x + out, -length / 2, height), (x + out, length / 2, height), 0.006, "handle"),
                 *[rod((x, y, height), (x + out, y, height), 0.005, "handle") for y in (-length / 2, length / 2)])


def toaster(rng, textures) -> Components:
    length, width, height = u(rng, 0.25, 0.32), u(rng, 0.15, 0.2), u(rng, 0.17, 0.22)
    body = box((width, length, height), "body", centre=(0, 0, height / 2))
    slots = merge(*[box((0.02, length * 0.7, 0.004), "slot", centre=(x, 0, height + 0.0015)) for x in (-width * 0.2, width * 0.2)])
    lever = box((0.03, 0.015, 0.012), "lever", centre=(width / 2 + 0.015, length * 0.38, height * u(rng, 0.45, 0.8)))
    shell = material(rng, ("metal", "white", "black", "red", "cream", "pastel"), finish="glossy")
    return [(body, shell), (slots, material(rng, ("black",))), (lever, material(rng, ("black", "grey", "metal")))]


def blender(rng, textures) -> Components:
    base_w, base_h = u(rng, 0.14, 0.18), u(rng, 0.09, 0.14)
    base = box((base_w, base_w, base_h), "base", centre=(0, 0, base_h / 2))
    buttons = grid(1, 3, (0.01, 0.018, 0.012), (0, 0.025), "button", centre=(base_w / 2 + 0.004, 0, base_h * 0.45))
    radius, height = base_w * 0.42, u(rng, 0.18, 0.25)
    jar = lathe([(0, 0), (radius * 0.7, 0), (radius, height), (0, height)], ["body"] * 3, sections=20).moved(offset=(0, 0, base_h))
    lid = cylinder(radius * 1.02, 0.02, "lid", z0=base_h + height, sections=20)
    handle = side_handle(rng, lambda z: radius * (0.7 + 0.3 * (z - base_h) / height), base_h + height * 0.25, base_h + height * 0.85, 0.009,
                         style="d")
    return [(base, material(rng, ("black", "white", "metal", "red", "grey"))), (buttons, material(rng, ("grey", "black", "metal"))),
            (jar, material(rng, "glass", finish="glossy", alpha=u(rng, 0.4, 0.7))), (lid, material(rng, ("black", "grey"))),
            (handle, material(rng, ("black", "grey", "glass")))]


def coffee_maker(rng, textures) -> Components:
    width, depth, height = u(rng, 0.16, 0.22), u(rng, 0.18, 0.25), u(rng, 0.28, 0.36)
    shell = material(rng, ("black", "white", "metal", "red", "grey"))
    back = box((depth * 0.45, width, height), "body", centre=(-depth * 0.275, 0, height / 2))
    foot = box((depth, width * 0.98, 0.03), "body", centre=(0, 0, 0.015))
    top = box((depth * 0.55, width, 0.06), "lid", centre=(depth * 0.225, 0, height - 0.03))
    button = box((0.008, 0.02, 0.012), "button", centre=(depth / 2 + 0.004, width * 0.3, height - 0.03))
    radius, pot_h = width * 0.36, height * 0.4
    carafe = lathe([(0, 0), (radius, 0), (radius * 1.05, pot_h * 0.6), (radius * 0.7, pot_h), (0, pot_h)], ["carafe"] * 4, sections=20)
    carafe = carafe.moved(offset=(depth * 0.2, 0, 0.03))
    handle = side_handle(rng, lambda z: radius * 0.95, 0.03 + pot_h * 0.25, 0.03 + pot_h * 0.85, 0.008, style="d")
    handle = handle.moved(offset=(depth * 0.2, 0, 0))
    return [(merge(back, foot), shell), (top, shell), (button, material(rng, ("red", "black", "grey"))),
            (carafe, material(rng, "glass", finish="glossy", alpha=0.6)), (handle, material(rng, ("black", "grey")))]


def wok(rng, textures) -> Components:
    radius, depth = u(rng, 0.14, 0.19), u(rng, 0.06, 0.09)
    body = vessel(radius, depth, 0.004, taper=u(rng, 0.3, 0.45), bulge=0.15)
    length = u(rng, 0.15, 0.22)
    path = np.array([(radius - 0.01, 0, depth * 0.85), (radius + length * 0.5, 0, depth + length * 0.1), (radius + length, 0, depth + length * 0.18)])
    handle = tube(_densify(path, 4), 0.012, "handle", sides=10, aspect=0.7)
    loop = tube(arc((-radius + 0.003, 0, depth * 0.9), 0.02, np.pi / 2, 3 * np.pi / 2, points=8), 0.004, "handle", sides=6)
    return [(body, material(rng, METAL + ("black",), finish="metallic")), (merge(handle, loop), material(rng, ("black", "wood", "dark metal")))]


# -- cleaning, bathroom and laundry ----------------------------------------------------------------------

def sponge(rng, textures) -> Components:
    size = (u(rng, 0.08, 0.12), u(rng, 0.05, 0.075), u(rng, 0.02, 0.035))
    body = box(size, "body", centre=(0, 0, size[2] / 2))
    parts = [(body, material(rng, ("yellow", "pastel", "orange", "blue", "red"), finish="matte", pattern_share=0.5))]
    if rng.random() < 0.7:
        scrub = box((size[0], size[1], 0.006), "scrubber", centre=(0, 0, size[2] + 0.003))
        parts.append((scrub, material(rng, ("green", "blue", "black"), finish="matte", pattern_share=0.5)))
    return parts


def soap_dispenser(rng, textures) -> Components:
    radius, height = u(rng, 0.03, 0.045), u(rng, 0.1, 0.16)
    body = lathe([(0, 0), (radius, 0), (radius, height * 0.85), (radius * 0.4, height), (0, height)], ["body"] * 4, sections=20)
    stem = cylinder(0.006, 0.025, "pump", z0=height, sections=10)
    head = box((0.035, 0.018, 0.012), "pump", centre=(0.008, 0, height + 0.03))
    nozzle = rod((0.02, 0, height + 0.03), (0.04, 0, height + 0.026), 0.004, "pump")
    return [(body, material(rng, CERAMIC + ("glass",), pattern_share=0.2, alpha=u(rng, 0.7, 1.0))),
            (merge(stem, head, nozzle), material(rng, METAL + ("black", "white"), finish="metallic"))]


def spray_bottle(rng, textures) -> Components:
    radius, height = u(rng, 0.03, 0.045), u(rng, 0.14, 0.2)
    body = lathe([(0, 0), (radius, 0), (radius, height * 0.75), (radius * 0.4, height * 0.88), (0, height * 0.88)], ["body"] * 4,
                 sections=20)
    head = box((0.06, 0.025, 0.03), "nozzle", centre=(0.01, 0, height * 0.88 + 0.025))
    tip = rod((0.04, 0, height * 0.88 + 0.03), (0.05, 0, height * 0.88 + 0.03), 0.006, "nozzle")
    trigger = slab([(0.02, 0), (0.035, 0), (0.03, -0.04), (0.02, -0.035)], 0.012, "trigger").moved(offset=(0, 0, height * 0.88 + 0.012))
    return [(body, material(rng, PLASTIC + ("glass",), alpha=u(rng, 0.6, 1.0), pattern_share=0.3)),
            (merge(head, tip), material(rng, PLASTIC)), (trigger, material(rng, PLASTIC))]


def toothpaste(rng, textures) -> Components:
    length, radius = u(rng, 0.13, 0.19), u(rng, 0.015, 0.02)
    body = lying_lathe([(0, 0), (radius * 0.8, 0), (radius, length * 0.2), (radius * 0.6, length * 0.85), (0.001, length), (0, length)],
                       ["tube"] * 5, sections=14, squash=(1.0, 1.0)).moved(offset=(-length / 2, 0, 0))
    body.vertices[:, 2] *= 0.6
    crimp = box((0.012, radius * 2.2, 0.003), "tube", centre=(length / 2, 0, 0))
    cap = disc_along_x(radius * 0.7, 0.018, "cap", (-length / 2 - 0.009, 0, 0), sections=14)
    return grounded([(merge(body, crimp), material(rng, ("white", "red", "blue", "green"), pattern_share=0.6)),
                     (cap, material(rng, ("white", "red", "blue", "black")))])


def soap_bar(rng, textures) -> Components:
    half_l, half_w, h = u(rng, 0.035, 0.05), u(rng, 0.022, 0.032), u(rng, 0.012, 0.02)
    t = np.linspace(-np.pi / 2, np.pi / 2, 9)
    profile = [(float(np.cos(a)), float(np.sin(a)) * (h if a > 0 else h * 0.6)) for a in t]
    profile[0], profile[-1] = (0.0, profile[0][1]), (0.0, profile[-1][1])
    bar = lathe(profile, ["body"] * 8, sections=20, squash=(half_l, half_w))
    return grounded([(bar, material(rng, ("white", "pastel", "cream", "green", "yellow"), finish="satin"))])


def comb(rng, textures) -> Components:
    length, n = u(rng, 0.12, 0.2), int(rng.integers(16, 28))
    spine = box((length, 0.012, 0.006), "handle", centre=(0, 0.012, 0.003))
    teeth = merge(*[box((0.0018, 0.02, 0.003), "teeth", centre=(x, -0.004, 0.0015)) for x in np.linspace(-length / 2 + 0.004, length / 2 - 0.004, n)])
    mat = material(rng, ("black", "brown", "pastel", "red", "blue", "wood"))
    return [(spine, mat), (teeth, mat)]


def brush_tufts(rows, cols, area, length, label="bristles", centre=(0.0, 0.0, 0.0)) -> Shape:
    """A block of bristle tufts standing up from `centre` over an (x, y) `area`."""
    return grid(rows, cols, (area[0] / rows * 0.6, area[1] / cols * 0.6, length), (area[0] / rows, area[1] / cols), label,
                centre=(centre[0], centre[1], centre[2] + length / 2))


def hairbrush(rng, textures) -> Components:
    head_l, head_w = u(rng, 0.08, 0.11), u(rng, 0.05, 0.07)
    head = lathe([(0, 0), (1, 0), (1, 0.012), (0, 0.012)], ["head"] * 3, sections=20, squash=(head_l / 2, head_w / 2)).moved(offset=(head_l / 2, 0, -0.006))
    tufts = brush_tufts(5, 4, (head_l * 0.75, head_w * 0.7), 0.015, centre=(head_l / 2, 0, 0.006))
    mat = material(rng, ("black", "wood", "pastel", "red", "blue", "grey"))
    handle = tube([(-u(rng, 0.1, 0.13), 0, 0), (0.005, 0, 0)], 0.011, "handle", sides=10, aspect=0.6)
    return grounded([(handle, mat), (head, mat), (tufts, material(rng, ("black", "white", "grey", "brown")))])


def razor(rng, textures) -> Components:
    head = box((0.015, 0.04, 0.012), "head", centre=(0.005, 0, 0.003))
    blade = box((0.004, 0.036, 0.002), "blade", centre=(0.01, 0, 0.01))
    parts = flat_tool(u(rng, 0.09, 0.12), 0.006, head, material(rng, PLASTIC + METAL), material(rng, PLASTIC + METAL), 0.008)
    return grounded(parts + [(blade.moved(offset=(0, 0, 0.008)), material(rng, "metal", finish="metallic"))])


def hair_dryer(rng, textures) -> Components:
    length, radius, grip = u(rng, 0.17, 0.24), u(rng, 0.03, 0.04), u(rng, 0.1, 0.14)
    z = grip + radius * 0.8
    body = tube([(-length * 0.45, 0, z), (length * 0.3, 0, z)], radius, "body", sides=16)
    nozzle = tube([(length * 0.3, 0, z), (length * 0.55, 0, z)], (radius * 0.8, radius * 0.5), "nozzle", sides=14, aspect=0.6)
    handle = tube([(-length * 0.1, 0, z), (-length * 0.18, 0, 0.0)], 0.015, "handle", sides=10, aspect=0.8)
    switch = box((0.012, 0.012, 0.018), "switch", centre=(-length * 0.1 + 0.015, 0, grip * 0.65))
    shell = material(rng, ("black", "white", "pastel", "red", "grey", "blue"), finish="glossy")
    return grounded([(body, shell), (nozzle, material(rng, ("black", "grey")) if rng.random() < 0.5 else shell), (handle, shell),
                     (switch, material(rng, ("black", "grey", "white")))])


def broom(rng, textures) -> Components:
    length, width = u(rng, 0.9, 1.3), u(rng, 0.22, 0.35)
    head = box((0.05, width, 0.04), "head", centre=(0.0, 0, 0))
    tufts = brush_tufts(1, 10, (0.04, width * 0.95), u(rng, 0.06, 0.1), centre=(0.0, 0, 0.02)).moved(rotation("y", np.pi / 2), (0.02, 0, 0))
    stick = rod((-length, 0, 0), (0, 0, 0), 0.012, "handle", sides=10)
    return grounded([(stick, material(rng, WOOD + METAL + ("red", "blue", "green"))), (head, material(rng, PLASTIC + WOOD)),
                     (tufts, material(rng, ("yellow", "brown", "black", "red", "grey")))])


def dustpan(rng, textures) -> Components:
    width, depth, wall = u(rng, 0.22, 0.3), u(rng, 0.18, 0.25), u(rng, 0.05, 0.08)
    floor = box((depth, width, 0.004), "inside", centre=(0, 0, 0.002))
    back = box((0.004, width, wall), "inside", centre=(-depth / 2, 0, wall / 2))
    sides = merge(*[slab([(-depth / 2, 0), (depth / 2, 0), (-depth / 2, wall)], 0.004, "inside").moved(offset=(0, s * width / 2, 0))
                    for s in (-1, 1)])
    lip = box((0.02, width, 0.002), "edge", centre=(depth / 2 + 0.01, 0, 0.001))
    handle = rod((-depth / 2, 0, wall * 0.6), (-depth / 2 - u(rng, 0.1, 0.16), 0, wall * 0.9), 0.012, "handle", sides=10)
    mat = material(rng, PLASTIC + ("metal",))
    return [(merge(floor, back, sides), mat), (lip, mat), (handle, mat if rng.random() < 0.6 else material(rng, PLASTIC))]


def scrub_brush(rng, textures) -> Components:
    length, width = u(rng, 0.12, 0.18), u(rng, 0.05, 0.07)
    tuft_h = u(rng, 0.015, 0.025)
    tufts = brush_tufts(6, 3, (length * 0.9, width * 0.85), tuft_h)
    block = box((length, width, 0.025), "handle", centre=(0, 0, tuft_h + 0.0125))
    grip = tube(arc((0, 0, tuft_h + 0.025), length * 0.3, 0.2, np.pi - 0.2, points=10), 0.008, "handle", sides=8) if rng.random() < 0.5 else None
    parts = [(block if grip is None else merge(block, grip), material(rng, WOOD + PLASTIC)), (tufts, material(rng, ("black", "white", "yellow", "brown")))]
    return parts


def mop(rng, textures) -> Components:
    length, width = u(rng, 1.0, 1.3), u(rng, 0.25, 0.4)
    stick = rod((-length, 0, 0.02), (0, 0, 0.02), 0.012, "handle", sides=10)
    head = box((0.08, width, 0.04), "head", centre=(0.04, 0, 0.02))
    return [(stick, material(rng, METAL + PLASTIC)), (head, material(rng, ("white", "grey", "blue", "cream"), finish="matte", pattern_share=0.6))]


def trash_can(rng, textures) -> Components:
    radius, height = u(rng, 0.12, 0.18), u(rng, 0.3, 0.5)
    body = vessel(radius, height, 0.004, taper=u(rng, 0.8, 0.95))
    mat = material(rng, METAL + PLASTIC, finish="satin")
    parts = [(body, mat)]
    if rng.random() < 0.6:
        lid = lathe([(0, 0), (radius * 1.02, 0), (radius, 0.015), (radius * 0.6, 0.03), (0, 0.035)], ["lid"] * 4, sections=28)
        pedal = box((0.06, 0.07, 0.012), "pedal", centre=(radius * 0.9 + 0.03, 0, 0.03))
        parts += [(lid.moved(offset=(0, 0, height)), mat), (pedal, material(rng, METAL + ("black",)))]
    return parts


def laundry_basket(rng, textures) -> Components:
    radius, height = u(rng, 0.2, 0.28), u(rng, 0.25, 0.4)
    body = vessel(radius, height, 0.006, taper=u(rng, 0.8, 0.95))
    oval = u(rng, 0.6, 0.8)
    body.vertices[:, 1] *= oval
    handles = merge(*[rod((s * radius * 0.9, -0.06, height - 0.025), (s * radius * 0.9, 0.06, height - 0.025), 0.008, "handle")
                      for s in (-1, 1)])
    mat = material(rng, PLASTIC + ("wood", "cream"), pattern_share=0.6, textures=textures)
    return [(body, mat), (handles, mat)]


def basket(rng, textures) -> Components:
    radius, height = u(rng, 0.1, 0.17), u(rng, 0.08, 0.15)
    body = vessel(radius, height, 0.005, taper=u(rng, 0.7, 0.9))
    parts = [(body, material(rng, ("wood", "brown", "cream"), pattern_share=0.9, textures=textures))]
    if rng.random() < 0.7:
        bail = tube(arc((0, 0, height), radius * 0.98, 0.05, np.pi - 0.05, points=16), 0.006, "handle", sides=8)
        parts.append((bail, material(rng, ("wood", "brown"))))
    return parts


def watering_can(rng, textures) -> Components:
    radius, height = u(rng, 0.07, 0.1), u(rng, 0.15, 0.22)
    body = lathe([(0, 0), (radius, 0), (radius, height * 0.9), (radius * 0.5, height), (0, height)], ["body"] * 4, sections=24)
    spout = tube([(-radius * 0.8, 0, height * 0.15), (-radius * 2.4, 0, height * 1.05)], (0.012, 0.007), "spout", sides=10)
    rose = rod((-radius * 2.4, 0, height * 1.05), (-radius * 2.5, 0, height * 1.1), 0.016, "spout", sides=12)
    handle = side_handle(rng, lambda z: radius, height * 0.3, height * 0.95, 0.009, style="d")
    mat = material(rng, PLASTIC + METAL, finish="glossy")
    return [(body, mat), (merge(spout, rose), mat), (handle, mat)]


# -- tools -------------------------------------------------------------------------------------------

def wrench(rng, textures) -> Components:
    length, jaw = u(rng, 0.15, 0.25), u(rng, 0.015, 0.025)
    head = merge(cylinder(jaw * 1.3, 0.007, "head", z0=-0.0035, sections=16).moved(offset=(jaw * 0.6, 0, 0)),
                 *[box((jaw * 1.4, jaw * 0.55, 0.007), "head", centre=(jaw * 1.7, s * jaw * 0.75, 0)) for s in (-1, 1)])
    handle = box((length, jaw * 0.8, 0.006), "handle", centre=(-length / 2, 0, 0))
    mat = material(rng, METAL, finish="metallic")
    return grounded([(handle, mat), (head, mat)])


def pliers(rng, textures) -> Components:
    length, spread = u(rng, 0.1, 0.14), u(rng, 0.02, 0.035)
    handles = merge(*[tube([(0, s * 0.004, 0), (-length, s * spread, 0)], 0.006, "handle", sides=8, aspect=0.6) for s in (-1, 1)])
    jaws = merge(slab([(0, -0.008), (0.05, -0.002), (0.05, 0.002), (0, 0.008)], 0.008, "jaws").moved(ALONG_Y),
                 disc_along_y(0.009, 0.01, "jaws", (0, 0, 0), sections=12).moved(rotation("x", np.pi / 2)))
    return grounded([(handles, material(rng, ("red", "blue", "black", "yellow", "orange"))), (jaws, material(rng, METAL, finish="metallic"))])


def saw(rng, textures) -> Components:
    length, width = u(rng, 0.3, 0.5), u(rng, 0.08, 0.12)
    blade = slab([(0, -width / 2), (length, -width * 0.15), (length, width * 0.1), (0, width / 2)], 0.0015, "blade").moved(ALONG_Y)
    grip = slab([(-0.12, -0.05), (0.0, -0.06), (0.0, 0.06), (-0.12, 0.04)], 0.025, "handle").moved(ALONG_Y)
    return grounded([(blade, material(rng, "metal", finish="metallic")), (grip, material(rng, WOOD + ("red", "black", "orange")))])


def drill(rng, textures) -> Components:
    length, radius, grip = u(rng, 0.17, 0.24), u(rng, 0.025, 0.035), u(rng, 0.11, 0.15)
    battery = box((0.08, 0.07, 0.05), "body", centre=(-0.01, 0, 0.025))
    handle = tube([(-0.015, 0, 0.05), (0.0, 0, 0.05 + grip)], 0.02, "handle", sides=10, aspect=0.7)
    z = 0.05 + grip + radius * 0.6
    body = tube([(-length * 0.4, 0, z), (length * 0.45, 0, z)], radius, "body", sides=14)
    chuck = tube([(length * 0.45, 0, z), (length * 0.55, 0, z)], (radius * 0.6, radius * 0.35), "body", sides=12)
    bit = rod((length * 0.55, 0, z), (length * 0.55 + u(rng, 0.04, 0.08), 0, z), 0.003, "tip")
    trigger = box((0.012, 0.012, 0.025), "trigger", centre=(0.02, 0, z - radius - 0.015))
    shell = material(rng, ("yellow", "orange", "red", "blue", "green", "black"), finish="satin")
    dark = material(rng, ("black", "dark metal"))
    return [(merge(battery, body), shell), (handle, dark), (chuck, dark), (bit, material(rng, "metal", finish="metallic")),
            (trigger, material(rng, ("black", "red", "grey")))]


def tape_measure(rng, textures) -> Components:
    radius, width = u(rng, 0.03, 0.045), u(rng, 0.025, 0.04)
    case = disc_along_y(radius, width, "body", (0, 0, radius), sections=20)
    foot = box((radius * 1.6, width, radius * 0.6), "body", centre=(0, 0, radius * 0.3))
    tape = box((0.03, width * 0.6, 0.002), "tip", centre=(radius + 0.01, 0, 0.004))
    hook = box((0.003, width * 0.7, 0.01), "tip", centre=(radius + 0.025, 0, 0.005))
    lock = box((0.015, width * 0.4, 0.008), "button", centre=(radius * 0.3, 0, radius * 2 + 0.002))
    shell = material(rng, ("yellow", "black", "red", "grey", "orange"))
    return [(merge(case, foot), shell), (merge(tape, hook), material(rng, ("yellow", "metal"))), (lock, material(rng, ("black", "red")))]


def paint_brush(rng, textures) -> Components:
    width = u(rng, 0.02, 0.07)
    ferrule = box((0.025, width, 0.012), "handle", centre=(0.0125, 0, 0))
    hair = slab([(0.025, -width / 2), (0.025 + u(rng, 0.04, 0.06), -width * 0.45), (0.025 + u(rng, 0.04, 0.06), width * 0.45),
                 (0.025, width / 2)], 0.01, "bristles").moved(ALONG_Y)
    parts = flat_tool(u(rng, 0.12, 0.2), 0.008, ferrule, material(rng, METAL, finish="metallic"), material(rng, WOOD + ("red", "black", "blue")),
                      0.008)
    return grounded(parts + [(hair.moved(offset=(0, 0, 0.008)), material(rng, ("brown", "black", "white", "cream")))])


# -- furniture and the house (front at +x) -----------------------------------------------------------

def chair(rng, textures) -> Components:
    width, depth, seat_h = u(rng, 0.38, 0.48), u(rng, 0.38, 0.48), u(rng, 0.42, 0.48)
    back_h = u(rng, 0.3, 0.5)
    wood = material(rng, WOOD + ("black", "white", "grey", "red"), pattern_share=0.4, textures=textures)
    seat = box((depth, width, 0.04), "seat", centre=(0, 0, seat_h))
    back = box((0.03, width, back_h), "backrest", centre=(-depth / 2 + 0.015, 0, seat_h + back_h / 2 + 0.02))
    legs = merge(*[box((0.035, 0.035, seat_h - 0.02), "legs", centre=(sx * (depth / 2 - 0.03), sy * (width / 2 - 0.03), (seat_h - 0.02) / 2))
                   for sx in (-1, 1) for sy in (-1, 1)])
    cushion = material(rng, FABRIC, finish="matte", pattern_share=0.4, textures=textures) if rng.random() < 0.4 else wood
    return [(seat, cushion), (back, wood), (legs, wood)]


def stool(rng, textures) -> Components:
    radius, height = u(rng, 0.15, 0.2), u(rng, 0.4, 0.7)
    seat = cylinder(radius, 0.04, "seat", z0=height - 0.04, sections=24)
    n = int(rng.integers(3, 5))
    legs = merge(*[rod((radius * 0.6 * np.cos(a), radius * 0.6 * np.sin(a), height - 0.04), (radius * 1.0 * np.cos(a), radius * 1.0 * np.sin(a), 0.0),
                       0.015, "legs") for a in np.linspace(0, 2 * np.pi, n, endpoint=False)])
    mat = material(rng, WOOD + METAL + ("black", "red"), pattern_share=0.3, textures=textures)
    return [(seat, mat if rng.random() < 0.6 else material(rng, FABRIC)), (legs, mat)]


def table(rng, textures) -> Components:
    length, width, height = u(rng, 0.5, 0.9), u(rng, 0.4, 0.6), u(rng, 0.4, 0.75)
    top = box((width, length, 0.03), "surface", centre=(0, 0, height - 0.015))
    legs = merge(*[box((0.04, 0.04, height - 0.03), "legs", centre=(sx * (width / 2 - 0.04), sy * (length / 2 - 0.04), (height - 0.03) / 2))
                   for sx in (-1, 1) for sy in (-1, 1)])
    wood = material(rng, WOOD + ("white", "black", "grey"), pattern_share=0.5, textures=textures)
    return [(top, wood), (legs, wood if rng.random() < 0.7 else material(rng, METAL + ("black",)))]


def shelf(rng, textures) -> Components:
    width, depth, height = u(rng, 0.5, 0.9), u(rng, 0.25, 0.35), u(rng, 0.6, 1.5)
    n = max(2, int(height / u(rng, 0.25, 0.4)))
    sides = merge(*[box((depth, 0.02, height), "body", centre=(0, s * (width / 2 - 0.01), height / 2)) for s in (-1, 1)],
                  box((0.01, width - 0.004, height - 0.002), "body", centre=(-depth / 2 + 0.005, 0, height / 2)))
    boards = merge(*[box((depth - 0.01, width - 0.04, 0.02), "shelf", centre=(0.005, 0, z)) for z in np.linspace(0.01, height - 0.01, n + 1)])
    wood = material(rng, WOOD + ("white", "black", "grey"), pattern_share=0.5, textures=textures)
    return [(sides, wood), (boards, wood)]


def pillow(rng, textures) -> Components:
    size = (u(rng, 0.35, 0.6), u(rng, 0.3, 0.45), u(rng, 0.08, 0.14))
    body = sphere(1.0, "body", rings=8, sections=16, scale=(size[0] / 2, size[1] / 2, size[2] / 2))
    body.vertices[:, :2] *= 1 + 0.25 * (1 - np.abs(body.vertices[:, 2:3] / (size[2] / 2)))   # squarer corners
    return grounded([(body, material(rng, FABRIC + ("white",), finish="matte", pattern_share=0.6, textures=textures))])


def door(rng, textures) -> Components:
    width, height, frame_w = u(rng, 0.7, 0.9), u(rng, 1.75, 1.95), u(rng, 0.04, 0.07)
    frame = merge(*[box((0.06, frame_w, height), "frame", centre=(0, s * (width / 2 + frame_w / 2), height / 2)) for s in (-1, 1)],
                  box((0.056, width + 2 * frame_w - 0.004, frame_w), "frame", centre=(0, 0, height + frame_w / 2)))
    panel = box((0.04, width - 0.006, height - 0.01), "door", centre=(0, 0, height / 2 + 0.005))
    side = 1 if rng.random() < 0.5 else -1
    handle = (knob_or_lever(rng)).moved(offset=(0.02, side * (width / 2 - 0.07), height * 0.5))
    wood = material(rng, WOOD + ("white", "grey", "cream", "blue", "green"), pattern_share=0.5, textures=textures)
    return [(frame, material(rng, WOOD + ("white", "grey"))), (panel, wood), (handle, material(rng, METAL + ("brass", "black"), finish="metallic"))]


def knob_or_lever(rng) -> Shape:
    """A door's round knob or lever handle, sticking out along +x from x = 0."""
    stem = rod((0, 0, 0), (0.055, 0, 0), 0.01, "handle")
    if rng.random() < 0.5:
        return merge(stem, sphere(0.028, "handle", rings=8, sections=14, scale=(0.8, 1, 1)).moved(offset=(0.06, 0, 0)))
    return merge(stem, rod((0.05, 0.005, 0), (0.05, -0.12, 0), 0.01, "handle"))


def window(rng, textures) -> Components:
    width, height, sill = u(rng, 0.6, 1.1), u(rng, 0.7, 1.2), u(rng, 0.4, 0.7)
    bar = u(rng, 0.04, 0.07)
    top = sill + height
    frame = merge(box((0.08, width, bar), "frame", centre=(0, 0, sill + bar / 2)), box((0.08, width, bar), "frame", centre=(0, 0, top - bar / 2)),
                  *[box((0.076, bar, height - 2 * bar), "frame", centre=(0, s * (width / 2 - bar / 2), sill + height / 2)) for s in (-1, 1)],
                  box((0.03, width * 0.99, sill), "frame", centre=(-0.025, 0, sill / 2)))
    panes = 2 if width > 0.8 or rng.random() < 0.4 else 1
    pane_w = (width - 2 * bar) / panes
    glass = merge(*[box((0.01, pane_w - 0.01, height - 2 * bar), "window", centre=(0, -width / 2 + bar + pane_w * (i + 0.5), sill + height / 2))
                    for i in range(panes)])
    handle = merge(rod((0.04, 0, 0), (0.066, 0, 0), 0.006, "handle"), rod((0.06, 0, -0.004), (0.06, 0, -0.07), 0.006, "handle"))
    handle = handle.moved(offset=(0, -width / 2 + bar + pane_w - 0.03, sill + height / 2))
    return [(frame, material(rng, ("white", "white", "wood", "grey", "black"))), (glass, material(rng, "glass", finish="glossy", alpha=0.35)),
            (handle, material(rng, METAL + ("white", "black", "brass"), finish="metallic"))]


def vase(rng, textures) -> Components:
    radius, height = u(rng, 0.04, 0.08), u(rng, 0.15, 0.35)
    body = vessel(radius, height, 0.004, taper=u(rng, 0.5, 0.9), bulge=u(rng, 0.1, 0.5))
    return [(body, material(rng, CERAMIC + ("glass", "terracotta"), finish="glossy", pattern_share=0.4, textures=textures))]


def pencil_holder(rng, textures) -> Components:
    """A desk cup for pens: a straight, narrow open cylinder (a tin, a ceramic or a wooden cup)."""
    radius, height = u(rng, 0.03, 0.045), u(rng, 0.085, 0.12)
    body = vessel(radius, height, u(rng, 0.002, 0.005), taper=u(rng, 0.9, 1.0))
    return [(body, material(rng, METAL + PLASTIC + CERAMIC + WOOD, pattern_share=0.4, textures=textures))]


def candle(rng, textures) -> Components:
    radius, height = u(rng, 0.015, 0.04), u(rng, 0.06, 0.2)
    parts = [(cylinder(radius, height, "body", sections=20), material(rng, ("white", "cream", "red", "pastel", "yellow"), finish="satin")),
             (rod((0, 0, height - 0.002), (0, 0, height + 0.012), 0.0012, "wick", sides=5), material(rng, "black"))]
    if rng.random() < 0.5:
        dish = cylinder(radius * 2.0, 0.01, "base", sections=24)
        parts = [(s.moved(offset=(0, 0, 0.01)), m) for s, m in parts] + [(dish, material(rng, METAL + CERAMIC + ("brass",)))]
    return parts


# -- toys ---------------------------------------------------------------------------------------------

def ball(rng, textures) -> Components:
    radius = u(rng, 0.03, 0.12)
    return [(sphere(radius, "body", rings=10, sections=18).moved(offset=(0, 0, radius)),
             material(rng, PLASTIC + ("white", "orange"), finish="glossy", pattern_share=0.6))]


def toy_block(rng, textures) -> Components:
    side = u(rng, 0.03, 0.06)
    count = int(rng.integers(1, 4))
    return [(box((side, side, side), "body", centre=(rng.uniform(-0.005, 0.005), rng.uniform(-0.005, 0.005), side * (i + 0.5))).moved(
             rotation("z", rng.uniform(-0.4, 0.4))), material(rng, PLASTIC + WOOD, pattern_share=0.5)) for i in range(count)]


def teddy_bear(rng, textures) -> Components:
    size = u(rng, 0.12, 0.25)
    fur = material(rng, ("brown", "cream", "pastel", "white", "grey", "blue"), finish="matte", pattern_share=0.3)
    body = sphere(size * 0.3, "body", rings=8, sections=14, scale=(0.85, 1, 1.15)).moved(offset=(0, 0, size * 0.38))
    legs = [sphere(size * 0.12, "body", rings=6, sections=10, scale=(1.5, 1, 0.9)).moved(offset=(size * 0.12, s * size * 0.16, size * 0.1)) for s in (-1, 1)]
    arms = [sphere(size * 0.1, "body", rings=6, sections=10, scale=(1, 0.8, 1.6)).moved(offset=(size * 0.05, s * size * 0.3, size * 0.45)) for s in (-1, 1)]
    head = sphere(size * 0.22, "head", rings=8, sections=14).moved(offset=(0, 0, size * 0.9))
    ears = [sphere(size * 0.08, "head", rings=5, sections=8).moved(offset=(0, s * size * 0.16, size * 1.07)) for s in (-1, 1)]
    return grounded([(merge(body, *legs, *arms), fur), (merge(head, *ears), fur)])


def toy_car(rng, textures) -> Components:
    length, width = u(rng, 0.08, 0.2), u(rng, 0.04, 0.09)
    wheel_r = length * 0.13
    chassis = box((length, width, length * 0.18), "body", centre=(0, 0, wheel_r + length * 0.06))
    cabin = box((length * 0.5, width * 0.85, length * 0.15), "body", centre=(-length * 0.05, 0, wheel_r + length * 0.22))
    wheels = merge(*[disc_along_y(wheel_r, width * 0.2, "wheel", (sx * length * 0.32, sy * width * 0.45, wheel_r), sections=12)
                     for sx in (-1, 1) for sy in (-1, 1)])
    return [(merge(chassis, cabin), material(rng, PLASTIC, finish="glossy")), (wheels, material(rng, ("black", "grey")))]


def dice(rng, textures) -> Components:
    side = u(rng, 0.014, 0.03)
    return [(box((side, side, side), "body", centre=(0, 0, side / 2)).moved(rotation("z", rng.uniform(0, np.pi))),
             material(rng, ("white", "red", "black", "green"), finish="glossy", pattern_share=0.8))]


def rubber_duck(rng, textures) -> Components:
    size = u(rng, 0.06, 0.12)
    body = sphere(size * 0.5, "body", rings=8, sections=14, scale=(1.3, 1, 0.75)).moved(offset=(0, 0, size * 0.38))
    head = sphere(size * 0.28, "head", rings=8, sections=12).moved(offset=(size * 0.35, 0, size * 0.85))
    beak = sphere(size * 0.12, "head", rings=5, sections=8, scale=(1.5, 1, 0.5)).moved(offset=(size * 0.62, 0, size * 0.8))
    return grounded([(body, material(rng, ("yellow", "yellow", "red", "blue", "pastel"), finish="glossy")), (head, material(rng, "yellow")),
                     (beak, material(rng, "orange"))])


# -- food and drink ------------------------------------------------------------------------------------

def lemon(rng, textures) -> Components:
    r = u(rng, 0.025, 0.032)
    body = sphere(r, "body", rings=10, sections=16, scale=(1.35, 1, 1)).moved(offset=(0, 0, r))
    tips = merge(*[sphere(r * 0.25, "body", rings=4, sections=8).moved(offset=(s * r * 1.35, 0, r)) for s in (-1, 1)])
    return [(merge(body, tips), material(rng, ("yellow", "green") if rng.random() < 0.2 else "yellow", finish="satin", pattern_share=0.3))]


def pear(rng, textures) -> Components:
    r, h = u(rng, 0.03, 0.04), u(rng, 0.09, 0.12)
    profile = [(0, 0), (r * 0.7, 0.003), (r, h * 0.25), (r * 0.85, h * 0.5), (r * 0.5, h * 0.75), (r * 0.3, h * 0.95), (0, h)]
    body = lathe(profile, ["body"] * 6, sections=18)
    stem = rod((0, 0, h - 0.003), (0.004, 0, h + 0.015), 0.002, "stem", sides=6)
    return [(body, material(rng, ("green", "yellow", "brown"), finish="satin", pattern_share=0.3)), (stem, material(rng, "brown"))]


def tomato(rng, textures) -> Components:
    parts = fruit_shape(rng, u(rng, 0.025, 0.045), (1, 1, 0.75), "red")
    top = parts[0][0].vertices[:, 2].max()
    leaves = merge(*[sphere(0.008, "stem", rings=3, sections=6, scale=(1.6, 0.5, 0.2)).moved(rotation("z", a), (0, 0, top))
                     for a in np.linspace(0, 2 * np.pi, 5, endpoint=False)])
    return [parts[0], (merge(parts[1][0], leaves), material(rng, "leaf"))]


def lumpy(rng, radius, scale, noise) -> Shape:
    """A sphere with seeded bumps (a potato, a stone)."""
    shape = sphere(radius, "body", rings=8, sections=14, scale=scale)
    d = shape.vertices / (np.linalg.norm(shape.vertices, axis=1, keepdims=True) + 1e-9)
    bumps = sum(np.sin(d @ rng.normal(size=3) * rng.uniform(2, 5) + rng.uniform(0, 6)) for _ in range(3))
    shape.vertices = shape.vertices * (1 + noise * bumps[:, None] / 3)
    return shape


def potato(rng, textures) -> Components:
    return grounded([(lumpy(rng, u(rng, 0.03, 0.045), (1.4, 1.0, 0.8), 0.08), material(rng, ("brown", "cream", "red"), finish="matte", pattern_share=0.5))])


def onion(rng, textures) -> Components:
    r = u(rng, 0.03, 0.045)
    profile = [(0, 0), (r * 0.4, 0.002), (r, r * 0.8), (r * 0.6, r * 1.5), (r * 0.1, r * 2.0), (0, r * 2.05)]
    return [(lathe(profile, ["body"] * 5, sections=18), material(rng, ("brown", "white", "red", "cream"), finish="glossy", pattern_share=0.3))]


def egg(rng, textures) -> Components:
    r = u(rng, 0.02, 0.025)
    t = np.linspace(-np.pi / 2, np.pi / 2, 9)
    profile = [(float(r * np.cos(a)), float(r * (1 + np.sin(a)) * (1.25 if a > 0 else 1.0))) for a in t]
    profile[0], profile[-1] = (0.0, 0.0), (0.0, profile[-1][1])
    return [(lathe(profile, ["body"] * 8, sections=16).moved(rotation("y", np.pi / 2), (0, 0, r)),
             material(rng, ("white", "cream", "brown"), finish="satin"))]


def bread(rng, textures) -> Components:
    length, width, h = u(rng, 0.2, 0.32), u(rng, 0.1, 0.14), u(rng, 0.06, 0.09)
    loaf = merge(box((length, width, h * 0.6), "body", centre=(0, 0, h * 0.3)),
                 tube([(-length * 0.49, 0, h * 0.6), (length * 0.49, 0, h * 0.6)], width / 2, "body", sides=14, aspect=(h * 0.4) / (width / 2)))
    return [(loaf, material(rng, ("brown", "wood", "cream"), finish="matte", pattern_share=0.3))]


def soda_can(rng, textures) -> Components:
    parts = can(rng, textures)
    top = parts[0][0].vertices[:, 2].max()
    tab = box((0.02, 0.01, 0.002), "lid", centre=(0.006, 0, top + 0.001))
    return parts + [(tab, material(rng, "metal", finish="metallic"))]


def juice_box(rng, textures) -> Components:
    size = (u(rng, 0.035, 0.05), u(rng, 0.055, 0.07), u(rng, 0.09, 0.13))
    body = box(size, "body", centre=(0, 0, size[2] / 2))
    straw = rod((0, size[1] * 0.3, size[2]), (0.01, size[1] * 0.35, size[2] + 0.06), 0.0025, "straw", sides=6)
    return [(body, material(rng, PLASTIC, pattern_share=0.8, textures=textures)), (straw, material(rng, ("white", "red", "yellow", "pastel")))]


def milk_carton(rng, textures) -> Components:
    side, h = u(rng, 0.06, 0.095), u(rng, 0.16, 0.26)
    body = box((side, side, h), "body", centre=(0, 0, h / 2))
    roof = slab([(-side * 0.495, h), (side * 0.495, h), (0, h + side * 0.35)], side * 0.99, "body")
    cap = cylinder(0.012, 0.015, "cap", sections=14).moved(rotation("y", -0.6), (side * 0.2, 0, h + side * 0.15))
    return [(merge(body, roof), material(rng, ("white", "blue", "red", "cream"), pattern_share=0.7, textures=textures)),
            (cap, material(rng, PLASTIC))]


def water_bottle(rng, textures) -> Components:
    radius, height = u(rng, 0.03, 0.04), u(rng, 0.18, 0.26)
    body = lathe([(0, 0), (radius, 0), (radius, height * 0.85), (radius * 0.8, height * 0.92), (0, height * 0.92)], ["body"] * 4, sections=20)
    cap = cylinder(radius * 0.85, height * 0.09, "cap", z0=height * 0.91, sections=20)
    loop = tube(arc((0, 0, height * 1.0), 0.012, 0.0, np.pi, points=8), 0.003, "cap", sides=6)
    return [(body, material(rng, PLASTIC + METAL + ("glass",), finish="glossy", pattern_share=0.3)), (merge(cap, loop), material(rng, PLASTIC + METAL))]


def lunch_box(rng, textures) -> Components:
    size = (u(rng, 0.12, 0.18), u(rng, 0.18, 0.25), u(rng, 0.07, 0.12))
    body = box((size[0], size[1], size[2] * 0.8), "body", centre=(0, 0, size[2] * 0.4))
    lid = box((size[0] * 1.02, size[1] * 1.02, size[2] * 0.2), "lid", centre=(0, 0, size[2] * 0.9))
    handle = tube(arc((0, 0, size[2]), size[1] * 0.2, 0.15, np.pi - 0.15, points=8), 0.005, "handle", sides=6).moved(rotation("z", np.pi / 2))
    mat = material(rng, PLASTIC + METAL, pattern_share=0.5, textures=textures)
    return [(body, mat), (lid, mat if rng.random() < 0.5 else material(rng, PLASTIC)), (handle, material(rng, ("black", "grey") + PLASTIC))]


def tissue_box(rng, textures) -> Components:
    size = (u(rng, 0.11, 0.13), u(rng, 0.2, 0.25), u(rng, 0.06, 0.12))
    body = box(size, "body", centre=(0, 0, size[2] / 2))
    tissue = lumpy(rng, 0.025, (0.8, 1.3, 0.9), 0.2).relabelled("tissue").moved(offset=(0, 0, size[2] + 0.01))
    return [(body, material(rng, PLASTIC + ("cream",), pattern_share=0.8, textures=textures)), (tissue, material(rng, "white", finish="matte"))]


def clipboard(rng, textures) -> Components:
    length, width = u(rng, 0.3, 0.34), u(rng, 0.22, 0.24)
    board = box((length, width, 0.004), "body", centre=(0, 0, 0.002))
    paper = box((length * 0.9, width * 0.92, 0.001), "body", centre=(-0.01, 0, 0.0045))
    clip = box((0.03, width * 0.4, 0.012), "clip", centre=(length / 2 - 0.02, 0, 0.008))
    return [(board, material(rng, ("brown", "wood", "black", "blue"))), (paper, material(rng, "white", pattern_share=0.5)),
            (clip, material(rng, METAL, finish="metallic"))]


def speaker(rng, textures) -> Components:
    length, radius = u(rng, 0.15, 0.22), u(rng, 0.03, 0.045)
    body = tube([(-length / 2, 0, radius), (length / 2, 0, radius)], radius, "body", sides=16)
    buttons = grid(1, 3, (0.008, 0.008, 0.003), (0, 0.016), "button", centre=(0, 0, radius * 2 + 0.001)).moved(rotation("z", np.pi / 2))
    return [(body, material(rng, FABRIC + ("black",), finish="matte", pattern_share=0.5)), (buttons, material(rng, ("black", "grey", "white")))]


def camera(rng, textures) -> Components:
    width, height, depth = u(rng, 0.1, 0.14), u(rng, 0.06, 0.09), u(rng, 0.04, 0.06)
    body = box((depth, width, height), "body", centre=(0, 0, height / 2))
    lens = disc_along_x(height * 0.35, u(rng, 0.03, 0.06), "lens", (depth / 2 + 0.02, 0, height * 0.48), sections=20)
    shutter = cylinder(0.006, 0.006, "button", z0=height, sections=12).moved(offset=(0, width * 0.32, 0))
    return [(body, material(rng, ("black", "grey", "metal", "dark metal"))), (lens, material(rng, ("black", "dark metal"), finish="glossy")),
            (shutter, material(rng, ("metal", "black", "red")))]


def toilet_paper(rng, textures) -> Components:
    radius, height = u(rng, 0.05, 0.06), u(rng, 0.09, 0.11)
    roll = cylinder(radius, height, "body", sections=24)
    core = cylinder(0.022, 0.002, "body", z0=height, sections=16)
    return [(roll, material(rng, ("white", "cream", "pastel"), finish="matte")), (core, material(rng, "brown"))]


CATEGORIES: dict[str, Category] = {
    "computer mouse": Category(computer_mouse, ("body", "button", "wheel")),
    "keyboard": Category(keyboard, ("keys", "body")),
    "remote control": Category(remote_control, ("button", "body")),
    "game controller": Category(game_controller, ("button", "joystick", "grip", "body")),
    "headphones": Category(headphones, ("ear cup", "headband")),
    "phone": Category(phone, ("screen", "button", "body")),
    "calculator": Category(calculator, ("button", "screen", "body")),
    "stapler": Category(stapler, ("top", "base")),
    "tape dispenser": Category(tape_dispenser, ("tape", "blade", "body")),
    "notebook": Category(notebook, ("body", "spine")),
    "pen": Category(pen, ("body", "cap", "tip")),
    "pencil": Category(pencil, ("body", "tip", "eraser")),
    "marker": Category(marker, ("body", "cap", "tip")),
    "glue stick": Category(glue_stick, ("body", "cap")),
    "ruler": Category(ruler, ("body",)),
    "eraser": Category(eraser, ("body",)),
    "desk lamp": Category(desk_lamp, ("shade", "switch", "arm", "base")),
    "lamp": Category(lamp, ("shade", "switch", "base")),
    "clock": Category(clock, ("face", "body")),
    "alarm clock": Category(alarm_clock, ("button", "face", "body")),
    "picture frame": Category(picture_frame, ("picture", "frame")),
    "power strip": Category(power_strip, ("outlet", "switch", "body", "cord")),
    "flashlight": Category(flashlight, ("body", "button", "head")),
    "backpack": Category(backpack, ("handle", "strap", "pocket", "body")),
    "handbag": Category(handbag, ("handle", "body")),
    "shoe": Category(shoe, ("body", "opening", "sole")),
    "hat": Category(hat, ("body", "brim")),
    "glasses": Category(glasses, ("frame", "lens")),
    "umbrella": Category(umbrella, ("handle", "canopy")),
    "wallet": Category(wallet, ("body",)),
    "cutting board": Category(cutting_board, ("surface", "handle", "body")),
    "rolling pin": Category(rolling_pin, ("body", "handle")),
    "whisk": Category(whisk, ("handle", "head")),
    "tongs": Category(tongs, ("handle", "tip")),
    "peeler": Category(peeler, ("handle", "blade")),
    "grater": Category(grater, ("surface", "handle")),
    "colander": Category(colander, ("handle", "inside", "rim", "body")),
    "salt shaker": Category(salt_shaker, ("body", "cap")),
    "pepper grinder": Category(pepper_grinder, ("body", "knob")),
    "tray": Category(tray, ("surface", "handle", "rim")),
    "toaster": Category(toaster, ("body", "slot", "lever")),
    "blender": Category(blender, ("body", "handle", "lid", "button", "base")),
    "coffee maker": Category(coffee_maker, ("body", "handle", "button", "lid", "carafe")),
    "wok": Category(wok, ("handle", "inside", "rim", "body")),
    "sponge": Category(sponge, ("body", "scrubber")),
    "soap dispenser": Category(soap_dispenser, ("pump", "body")),
    "spray bottle": Category(spray_bottle, ("body", "trigger", "nozzle")),
    "toothpaste": Category(toothpaste, ("tube", "cap")),
    "soap bar": Category(soap_bar, ("body",)),
    "comb": Category(comb, ("handle", "teeth")),
    "hairbrush": Category(hairbrush, ("handle", "bristles", "head")),
    "razor": Category(razor, ("handle", "blade", "head")),
    "hair dryer": Category(hair_dryer, ("handle", "nozzle", "switch", "body")),
    "broom": Category(broom, ("handle", "bristles", "head")),
    "dustpan": Category(dustpan, ("handle", "edge", "inside")),
    "scrub brush": Category(scrub_brush, ("handle", "bristles")),
    "mop": Category(mop, ("handle", "head")),
    "trash can": Category(trash_can, ("body", "lid", "pedal", "inside", "rim")),
    "laundry basket": Category(laundry_basket, ("handle", "inside", "rim", "body")),
    "basket": Category(basket, ("handle", "inside", "rim", "body")),
    "watering can": Category(watering_can, ("handle", "spout", "body")),
    "wrench": Category(wrench, ("handle", "head")),
    "pliers": Category(pliers, ("handle", "jaws")),
    "saw": Category(saw, ("handle", "blade")),
    "drill": Category(drill, ("handle", "trigger", "tip", "body")),
    "tape measure": Category(tape_measure, ("body", "tip", "button")),
    "paint brush": Category(paint_brush, ("handle", "bristles")),
    "chair": Category(chair, ("seat", "backrest", "legs")),
    "stool": Category(stool, ("seat", "legs")),
    "table": Category(table, ("surface", "legs")),
    "shelf": Category(shelf, ("shelf", "body")),
    "pillow": Category(pillow, ("body",)),
    "door": Category(door, ("handle", "door", "frame")),
    "window": Category(window, ("handle", "window", "frame")),
    "vase": Category(vase, ("inside", "rim", "body")),
    "pencil holder": Category(pencil_holder, ("inside", "rim", "body")),
    "candle": Category(candle, ("wick", "body", "base")),
    "ball": Category(ball, ("body",)),
    "toy block": Category(toy_block, ("body",)),
    "teddy bear": Category(teddy_bear, ("body", "head")),
    "toy car": Category(toy_car, ("body", "wheel")),
    "dice": Category(dice, ("body",)),
    "rubber duck": Category(rubber_duck, ("body", "head")),
    "lemon": Category(lemon, ("body",)),
    "pear": Category(pear, ("body", "stem")),
    "tomato": Category(tomato, ("body", "stem")),
    "potato": Category(potato, ("body",)),
    "onion": Category(onion, ("body",)),
    "egg": Category(egg, ("body",)),
    "bread": Category(bread, ("body",)),
    "soda can": Category(soda_can, ("lid", "body")),
    "juice box": Category(juice_box, ("straw", "body")),
    "milk carton": Category(milk_carton, ("cap", "body")),
    "water bottle": Category(water_bottle, ("cap", "body")),
    "lunch box": Category(lunch_box, ("handle", "lid", "body")),
    "tissue box": Category(tissue_box, ("tissue", "body")),
    "clipboard": Category(clipboard, ("clip", "body")),
    "speaker": Category(speaker, ("button", "body")),
    "camera": Category(camera, ("button", "lens", "body")),
    "toilet paper": Category(toilet_paper, ("body",)),
}
