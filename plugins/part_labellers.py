"""Built-in part labellers: named parts from geometric rules, for assets their package did not split.

These parts come from the object's shape and a rule chosen by its category, not from a VLM and not
from the asset's authors: a mug's inside is where the surface faces its axis or up below the rim, its
handle is what sticks out of the body's radius. Each rule fits a few parameters on the object's
visible surface (points with normals, see :mod:`uad_lite.annotate.geometry`) and then labels every
pixel of every view. The parameters are recorded with the object.

- ``container``: upright open containers (bowl, cup, mug, pan, pot, vase ...): inside, rim, outside,
  and a handle for the kinds that have one.
- ``open-box``: upright rectangular open containers (bin, basket, crate, tray, caddy): inside, rim,
  outside, about the smallest rectangle around the object seen from above.
- ``bottle``: cap, neck and body along the axis of revolution, the cap at the narrow end.
- ``can``: side and ends about the axis of revolution (the upper end is the lid when it stands).
- ``plate``: eating surface, edge (outer band) and underside.
- ``elongated``: tools and utensils (knife, toothbrush, flashlight ...): the two ends along the
  longest axis, split where the cross-section steps, named by which end is thinner.
"""

from __future__ import annotations

import numpy as np

from uad_lite.annotate.geometry import (
    UP, Cylindrical, Surface, change_point, principal_axes, radial_profile, symmetry_axis)
from uad_lite.annotate.hookspecs import hookimpl
from uad_lite.errors import ConfigError


def head_noun(category: str) -> str:
    """The word that names the kind of object: the last one ("coffee mug" -> "mug")."""
    words = category.lower().split()
    return words[-1] if words else ""


class RuleLabeller:
    """What the built-in rules share: `categories` (head nouns they apply to) and `parts`."""

    name = ""
    description = ""
    categories: tuple[str, ...] = ()
    parts: tuple[str, ...] = ()

    def parts_for(self, category: str) -> list[str]:
        return list(self.parts)

    def applies_to(self, category: str) -> bool:
        return head_noun(category) in self.categories


class ContainerLabeller(RuleLabeller):
    """Upright open containers: ``inside`` (surface within the body's radius that faces the axis or
    up, or any surface well within that radius; below the rim and not below the cavity's floor), ``rim`` (the top `rim` share of the body's height), ``handle`` (points
    beyond the body's radius at their height by `handle_margin`, or above the body, for categories in
    `HANDLED`), ``outside`` (the rest)."""

    name = "container"
    description = "upright open containers: inside, rim, outside, handle"
    categories = ("bowl", "cup", "mug", "pan", "pot", "saucepan", "wok", "vase", "ramekin", "glass", "tumbler",
                  "jug", "pitcher", "beaker", "goblet", "jar", "casserole")
    HANDLED = ("cup", "mug", "pan", "pot", "saucepan", "wok", "jug", "pitcher", "beaker", "casserole")
    parts = ("outside", "inside", "rim", "handle")
    round_body = True

    def __init__(self, rim: float = 0.08, handle_margin: float = 0.12, min_handle: float = 0.01):
        if not (0 < rim < 0.5 and handle_margin > 0 and 0 <= min_handle < 1):
            raise ConfigError("container: need 0 < rim < 0.5, handle_margin > 0 and 0 <= min_handle < 1")
        self.rim, self.handle_margin, self.min_handle = float(rim), float(handle_margin), float(min_handle)

    def parts_for(self, category: str) -> list[str]:
        return list(self.parts if self._handled(category) else self.parts[:3])

    def _handled(self, category: str) -> bool:
        return self.round_body and head_noun(category) in self.HANDLED

    def fit(self, s: Surface, category: str) -> dict:
        side = np.abs(s.normals @ UP) < 0.7
        handle = np.zeros(len(s), bool)
        for _ in range(2):          # fit the body's axis, find the handle, fit again without it
            cyl = Cylindrical.fit(s.xyz, UP, side & ~handle)
            t, r, theta = cyl.coords(s.xyz)
            centres, radius, covered = radial_profile(t, r, theta)
            step = centres[1] - centres[0]
            body_top = float(centres[covered >= 0.5].max() + step / 2) if (covered >= 0.5).any() else float(t.max())
            params = {"origin": cyl.origin.tolist(), "axis": UP.tolist(), "profile_t": centres.tolist(),
                      "profile_r": radius.tolist(), "body_top": body_top, "handle": self._handled(category),
                      "handle_margin": self.handle_margin, "radius": float(np.nanmax(radius))}
            handle = self._handle(t, r, params)
        if handle.mean() < self.min_handle:
            params["handle"] = False
            handle[:] = False
        body_t = t[~handle]
        top, bottom = float(np.percentile(body_t, 99.5)), float(body_t.min())
        height = max(top - bottom, 1e-9)
        params.update(top=top, bottom=bottom, rim_from=top - self.rim * height)
        # the cavity's floor: the lowest up-facing surface near the axis, below the rim ...
        rim_radius = float(np.interp(top, centres, radius))
        floor = (~handle) & (s.normals @ UP > 0.7) & (r < 0.5 * rim_radius) & (t < params["rim_from"])
        floor = float(np.percentile(t[floor], 5)) if floor.sum() >= 5 else bottom
        # ... but not below where the body narrows to a stem (a wine glass's foot faces up too)
        narrow = (centres < params["rim_from"]) & (radius < 0.3 * rim_radius)
        params["floor"] = max(floor, float(centres[narrow].max())) if narrow.any() else floor
        params["floor_tolerance"] = 0.03 * height
        return params

    def _handle(self, t: np.ndarray, r: np.ndarray, p: dict) -> np.ndarray:
        if not p["handle"]:
            return np.zeros(len(t), bool)
        body_r = np.interp(t, p["profile_t"], p["profile_r"])
        above = t > p["body_top"] + 0.1 * (p["body_top"] - p["profile_t"][0])     # an arched handle
        return (r > body_r * (1 + p["handle_margin"]) + 0.02 * p["radius"]) | above

    def label(self, s: Surface, p: dict) -> np.ndarray:
        cyl = Cylindrical(np.asarray(p["origin"]), np.asarray(p["axis"]))
        t, r, _ = cyl.coords(s.xyz)
        handle = self._handle(t, r, p)
        rim = ~handle & (t > p["rim_from"])
        body_r = np.interp(t, p["profile_t"], p["profile_r"])
        within = r < body_r if p["handle"] else np.ones(len(r), bool)     # (a box's corners lie beyond)
        up = s.normals @ cyl.axis
        facing_axis = np.sum(s.normals * cyl.radial_unit(s.xyz), 1) < -0.2
        inward = facing_axis | (up > 0.6) | ((up > 0.2) & (r < 0.9 * body_r))
        # within the body and facing in (a handle's root faces in, but lies beyond the body), or up
        # (a floor's edge may reach past the body's outer radius at that height), or well within it
        cavity = (inward & (within | ((up > 0.5) & (r < 1.05 * body_r)))) | (r < 0.85 * body_r)
        inside = ~handle & ~rim & cavity & (t >= p["floor"] - p["floor_tolerance"])
        labels = np.zeros(len(t), np.int64)               # outside
        labels[inside] = 1
        labels[rim] = 2
        labels[handle] = 3
        return labels


class OpenBoxLabeller(RuleLabeller):
    """Upright rectangular open containers: the body is the smallest rectangle around the points seen
    from above, its half-extents taken at each height; ``inside`` is the surface at least `wall` of the
    rectangle's half-width inside it that
    faces in (away from the nearest side) or up, or any surface well inside it, below the rim and not
    below the floor; ``rim`` the top `rim` share of the height; ``outside`` the rest."""

    name = "open-box"
    description = "upright rectangular open containers: inside, rim, outside"
    categories = ("bin", "basket", "crate", "tray", "caddy", "drainer")
    parts = ("outside", "inside", "rim")
    BINS = 16

    def __init__(self, rim: float = 0.08, wall: float = 0.03):
        if not (0 < rim < 0.5 and 0 < wall < 0.5):
            raise ConfigError("open-box: need 0 < rim < 0.5 and 0 < wall < 0.5")
        self.rim, self.wall = float(rim), float(wall)

    def fit(self, s: Surface, category: str) -> dict:
        centre, frame, half = bounding_rectangle(s.xyz[:, :2])
        t = s.xyz[:, 2]
        top, bottom = float(np.percentile(t, 99.5)), float(t.min())
        height = max(top - bottom, 1e-9)
        # the half-extents at each height (the walls of a basket slope in towards its base)
        local = np.abs((s.xyz[:, :2] - centre) @ frame.T)
        edges = np.linspace(bottom, t.max() + 1e-9, self.BINS + 1)
        b = np.clip(np.digitize(t, edges) - 1, 0, self.BINS - 1)
        profile = np.array([np.percentile(local[b == k], 99, 0) if (b == k).sum() >= 10 else [np.nan, np.nan]
                            for k in range(self.BINS)])
        good = np.nonzero(np.isfinite(profile[:, 0]))[0]
        profile = profile[good[np.abs(np.arange(self.BINS)[:, None] - good[None, :]).argmin(1)]]
        p = {"centre": centre.tolist(), "frame": frame.tolist(), "profile_t": ((edges[:-1] + edges[1:]) / 2).tolist(),
             "profile_half": profile.tolist(), "top": top, "bottom": bottom, "rim_from": top - self.rim * height,
             "wall": self.wall * float(half.min())}
        depth = self._depth(s.xyz, p)[0]
        floor = (s.normals @ UP > 0.7) & (depth > 0.5 * half.min()) & (t < p["rim_from"])
        p["floor"] = float(np.percentile(t[floor], 5)) if floor.sum() >= 5 else bottom
        p["floor_tolerance"] = 0.03 * height
        return p

    @staticmethod
    def _depth(xyz: np.ndarray, p: dict) -> tuple[np.ndarray, np.ndarray]:
        """(distance inside the rectangle from its nearest side, that side's outward normal)."""
        frame, profile = np.asarray(p["frame"]), np.asarray(p["profile_half"])
        half = np.column_stack([np.interp(xyz[:, 2], p["profile_t"], profile[:, k]) for k in range(2)])
        local = (xyz[:, :2] - np.asarray(p["centre"])) @ frame.T
        gaps = half - np.abs(local)
        nearest = gaps.argmin(1)
        normal2 = frame[nearest] * np.sign(local[np.arange(len(local)), nearest])[:, None]
        return gaps.min(1), np.column_stack([normal2, np.zeros(len(local))])

    def label(self, s: Surface, p: dict) -> np.ndarray:
        t = s.xyz[:, 2]
        depth, side_normal = self._depth(s.xyz, p)
        facing_in = (np.sum(s.normals * side_normal, 1) < -0.2) | (s.normals @ UP > 0.6)
        cavity = (facing_in & (depth > p["wall"])) | (depth > 4 * p["wall"])
        rim = t > p["rim_from"]
        inside = ~rim & cavity & (t >= p["floor"] - p["floor_tolerance"])
        return np.where(rim, 2, np.where(inside, 1, 0))


def bounding_rectangle(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre, 2 x 2 rows = the sides' directions, half-extents) of the smallest-area rectangle
    around 2-D points (one of its sides lies along an edge of their convex hull)."""
    from scipy.spatial import ConvexHull

    hull = xy[ConvexHull(xy).vertices]
    best = None
    for a, b in zip(hull, np.roll(hull, -1, 0)):
        d = (b - a) / max(np.linalg.norm(b - a), 1e-12)
        frame = np.array([d, [-d[1], d[0]]])
        local = hull @ frame.T
        lo, hi = local.min(0), local.max(0)
        area = float(np.prod(hi - lo))
        if best is None or area < best[0]:
            best = (area, frame, lo, hi)
    _, frame, lo, hi = best
    return ((lo + hi) / 2) @ frame, frame, (hi - lo) / 2


def _axis_frame(s: Surface, axis: np.ndarray, narrow_end_up: bool) -> tuple[Cylindrical, np.ndarray]:
    """The axis through the body's centre, pointing to its narrower end when `narrow_end_up`."""
    cyl = Cylindrical.fit(s.xyz, axis)
    t, r, _ = cyl.coords(s.xyz)
    lo, hi = np.percentile(t, [15, 85])
    if narrow_end_up and np.median(r[t >= hi]) > np.median(r[t <= lo]):
        cyl = Cylindrical(cyl.origin, -cyl.axis)
        t = -t
    return cyl, t


class BottleLabeller(RuleLabeller):
    """Bottles, standing or lying: the axis of revolution, ``cap`` from the narrow end down to the
    first step of the radius (between `cap_min` and `cap_max` of the length), ``neck`` from there to the
    shoulder (where the radius reaches `shoulder` of the body's), ``body`` the rest."""

    name = "bottle"
    description = "bottles: cap (narrow end), neck, body along the axis of revolution"
    categories = ("bottle", "flask")
    parts = ("body", "neck", "cap")

    def __init__(self, cap_min: float = 0.04, cap_max: float = 0.16, shoulder: float = 0.8, step: float = 0.08):
        if not (0 < cap_min <= cap_max < 0.5 and 0 < shoulder < 1 and 0 < step < 1):
            raise ConfigError("bottle: need 0 < cap_min <= cap_max < 0.5, 0 < shoulder < 1, 0 < step < 1")
        self.cap_min, self.cap_max, self.shoulder, self.step = cap_min, cap_max, shoulder, step

    def fit(self, s: Surface, category: str) -> dict:
        cyl, t = _axis_frame(s, symmetry_axis(s.xyz), narrow_end_up=True)
        _, r, theta = cyl.coords(s.xyz)
        centres, radius, _ = radial_profile(t, r, theta, bins=40, coverage=0.25)
        tip, base = float(t.max()), float(t.min())
        length = tip - base
        body_r = float(np.median(radius[(centres > base + 0.1 * length) & (centres < base + 0.6 * length)]))
        from_tip = centres[::-1]
        r_tip = radius[::-1]
        cap_r = float(np.median(r_tip[from_tip > tip - self.cap_min * length]))
        cap_end = tip - self.cap_max * length
        for c, rad in zip(from_tip, r_tip):
            if c < tip - self.cap_min * length and abs(rad - cap_r) > self.step * cap_r:
                cap_end = max(float(c), cap_end)
                break
        shoulder = base
        for c, rad in zip(from_tip, r_tip):
            if rad >= self.shoulder * body_r:
                shoulder = float(c)
                break
        cap_end = max(cap_end, shoulder)
        neck_end = shoulder if cap_end - shoulder >= 0.04 * length else cap_end
        return {"origin": cyl.origin.tolist(), "axis": cyl.axis.tolist(), "tip": tip, "base": base,
                "body_radius": body_r, "cap_from": cap_end, "neck_from": neck_end}

    def label(self, s: Surface, p: dict) -> np.ndarray:
        t, _, _ = Cylindrical(np.asarray(p["origin"]), np.asarray(p["axis"])).coords(s.xyz)
        return np.where(t >= p["cap_from"], 2, np.where(t >= p["neck_from"], 1, 0))


class CanLabeller(RuleLabeller):
    """Cans: ``side`` (normal across the axis of revolution) and the flat ends; when the can stands
    (axis within 30 degrees of up) its upper end is the ``lid`` and the lower the ``bottom``, lying
    down both ends are ``end``."""

    name = "can"
    description = "cans: side, lid (the upper end when standing), bottom, end"
    categories = ("can", "tin")
    parts = ("side", "lid", "bottom", "end")

    def fit(self, s: Surface, category: str) -> dict:
        axis = symmetry_axis(s.xyz)
        standing = abs(float(axis @ UP)) > np.cos(np.radians(30))
        if standing and axis @ UP < 0:
            axis = -axis
        cyl = Cylindrical.fit(s.xyz, axis)
        t, _, _ = cyl.coords(s.xyz)
        return {"origin": cyl.origin.tolist(), "axis": cyl.axis.tolist(), "standing": bool(standing),
                "middle": float((t.max() + t.min()) / 2)}

    def label(self, s: Surface, p: dict) -> np.ndarray:
        axis = np.asarray(p["axis"])
        t, _, _ = Cylindrical(np.asarray(p["origin"]), axis).coords(s.xyz)
        end = np.abs(s.normals @ axis) > 0.7
        if not p["standing"]:
            return np.where(end, 3, 0)
        return np.where(end, np.where(t > p["middle"], 1, 2), 0)


class PlateLabeller(RuleLabeller):
    """Plates: ``edge`` (the outer `edge` share of the radius, both faces), ``surface`` (the upward face
    inside it), ``underside`` (the rest)."""

    name = "plate"
    description = "plates: eating surface, edge, underside"
    categories = ("plate", "saucer", "platter")
    parts = ("underside", "surface", "edge")

    def __init__(self, edge: float = 0.2):
        if not 0 < edge < 1:
            raise ConfigError("plate: need 0 < edge < 1")
        self.edge = float(edge)

    def fit(self, s: Surface, category: str) -> dict:
        cyl = Cylindrical.fit(s.xyz, UP)
        _, r, _ = cyl.coords(s.xyz)
        radius = float(np.percentile(r, 99.5))
        return {"origin": cyl.origin.tolist(), "radius": radius, "edge_from": (1 - self.edge) * radius}

    def label(self, s: Surface, p: dict) -> np.ndarray:
        _, r, _ = Cylindrical(np.asarray(p["origin"]), UP).coords(s.xyz)
        return np.where(r > p["edge_from"], 2, np.where(s.normals @ UP > 0.3, 1, 0))


class ElongatedLabeller(RuleLabeller):
    """Long tools and utensils: a profile of the cross-section along the longest axis (its thickness,
    width or area: smallest, largest or both extents across the axis) tells the thinner end from the
    thicker. `ENDS` gives, per category, the measure, the names of the (thinner, thicker) end, and
    where they meet: at the largest step of the profile (:func:`change_point`); at a fixed share of
    the length from one end (a toothbrush's head is its thick last quarter); or, for ``widest``,
    where the profile, followed from the end that holds its maximum, falls below that share of it (a
    hammer's head)."""

    name = "elongated"
    description = "tools and utensils: the two ends along the longest axis (blade / handle ...)"
    ENDS = {
        "knife": ("thickness", "blade", "handle", None), "cleaver": ("thickness", "blade", "handle", None),
        "spatula": ("thickness", "blade", "handle", None), "screwdriver": ("thickness", "tip", "handle", None),
        "flashlight": ("area", "handle", "head", None), "torch": ("area", "handle", "head", None),
        "spoon": ("area", "handle", "head", None), "ladle": ("area", "handle", "head", None),
        "hammer": ("width", "handle", "head", ("widest", 0.6)), "mallet": ("width", "handle", "head", ("widest", 0.6)),
        "toothbrush": ("thickness", "handle", "head", ("thick", 0.25)),
        "toothpaste": ("width", "cap", "tube", ("thin", 0.07)),
    }
    DEFAULT_ENDS = ("thickness", "blade", "handle", None)     # a category not in ENDS (a forced rule)
    categories = tuple(ENDS)
    parts = ("blade", "handle", "tip", "head", "cap", "tube")
    BINS = 32

    def parts_for(self, category: str) -> list[str]:
        _, thin, thick, _ = self.ENDS.get(head_noun(category), self.DEFAULT_ENDS)
        return [thin, thick]

    def fit(self, s: Surface, category: str) -> dict:
        measure, thin, thick, share = self.ENDS.get(head_noun(category), self.DEFAULT_ENDS)
        centroid, axes, _ = principal_axes(s.xyz)
        rel = s.xyz - centroid
        t = rel @ axes[0]
        edges = np.linspace(t.min(), t.max() + 1e-9, self.BINS + 1)
        b = np.clip(np.digitize(t, edges) - 1, 0, self.BINS - 1)
        size = np.full(self.BINS, np.nan)
        for k in range(self.BINS):
            across = rel[b == k] @ axes[1:].T
            if len(across) >= 5:
                extents = np.maximum(np.percentile(across, 95, 0) - np.percentile(across, 5, 0), 1e-6)
                size[k] = {"thickness": extents.min(), "width": extents.max(), "area": extents.prod()}[measure]
        good = np.nonzero(np.isfinite(size))[0]
        log_size = np.log(size[good[np.abs(np.arange(self.BINS)[:, None] - good[None, :]).argmin(1)]])
        if share is None:
            split = change_point(log_size)
            thin_low = log_size[:split].mean() < log_size[split:].mean()
        elif share[0] == "widest":          # the run of bins, from the end with the widest one, above share
            widest = int(np.argmax(log_size))
            thin_low = widest >= self.BINS / 2
            wide = log_size >= log_size[widest] + np.log(share[1])
            run = np.cumprod(wide[::-1] if thin_low else wide)
            split = self.BINS - int(run.sum()) if thin_low else int(run.sum())
        else:
            end = max(1, self.BINS // 5)
            thin_low = log_size[:end].mean() < log_size[-end:].mean()
            from_low = (share[0] == "thin") == thin_low
            split = share[1] * self.BINS if from_low else (1 - share[1]) * self.BINS
        split_t = float(edges[0] + (edges[-1] - edges[0]) * split / self.BINS)
        return {"centroid": centroid.tolist(), "axis": axes[0].tolist(), "split": split_t, "measure": measure,
                "thin_end": "low" if thin_low else "high", "names": [thin, thick]}

    def label(self, s: Surface, p: dict) -> np.ndarray:
        t = (s.xyz - np.asarray(p["centroid"])) @ np.asarray(p["axis"])
        low = t < p["split"]
        thin = low if p["thin_end"] == "low" else ~low
        return np.where(thin, 0, 1)        # index into parts_for(category): (thin part, thick part)


@hookimpl
def uad_lite_part_labellers():
    return [ContainerLabeller, OpenBoxLabeller, BottleLabeller, CanLabeller, PlateLabeller, ElongatedLabeller]
