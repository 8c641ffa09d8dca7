"""Surface geometry of rendered objects, for part labellers that name parts from shape alone.

A part labeller (a plugin, see :mod:`uad_lite.annotate.hookspecs`) names the parts of an asset that
its package did not split: the inside, rim and handle of a mug, the cap and neck of a bottle. It sees
the object as the views see it: every foreground pixel back-projected to a world point, with the
surface normal there (from the depth image, turned towards the camera, so the inner and outer sides
of a thin wall differ). :func:`surface` gathers these points; :func:`label_views` asks the labeller
to fit its rule on a uniform sample of them and then labels every pixel of every view, so the views'
part images, the point cloud and the part masks of the dataset all carry the labeller's parts.

The helpers below (circle fit, cylindrical profile, symmetry axis, change point) are what the
built-in rules in :mod:`uad_lite.plugins.part_labellers` are made of.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np
from scipy.ndimage import uniform_filter

from .fusion import backproject
from .render import Views

UP = np.array([0.0, 0.0, 1.0])


@dataclass
class Surface:
    """Points of the object's visible surface with their normals (world frame, unit length)."""

    xyz: np.ndarray       # N x 3
    normals: np.ndarray   # N x 3

    def __len__(self) -> int:
        return len(self.xyz)

    def subset(self, keep: np.ndarray) -> "Surface":
        return Surface(self.xyz[keep], self.normals[keep])


def view_normals(views: Views, i: int) -> np.ndarray:
    """World-frame unit normals (H x W x 3, zeros on the background) of view `i`'s depth image.

    At each pixel, the tangent along rows and columns is the difference to the neighbour (before or
    after) whose depth is closer, so depth edges do not bend the normals of the surface in front;
    normals are averaged over 3 x 3 foreground pixels and turned to face the camera.
    """
    depth, mask, k = views.depth[i].astype(np.float64), views.mask[i], views.intrinsics
    h, w = depth.shape
    u = (np.arange(w) + 0.5 - k[0, 2]) / k[0, 0]
    v = (np.arange(h) + 0.5 - k[1, 2]) / k[1, 1]
    cam = np.stack([u[None, :] * depth, v[:, None] * depth, depth], -1)

    def tangent(axis: int) -> np.ndarray:
        diff = np.diff(cam, axis=axis)
        ok = np.diff(mask.astype(np.int8), axis=axis) == 0
        ok &= (mask[1:, :] if axis == 0 else mask[:, 1:])
        pad = [(0, 0)] * 3
        pad[axis] = (1, 0)
        before = np.pad(diff, pad)
        ok_before = np.pad(ok, pad[:2])
        pad[axis] = (0, 1)
        after = np.pad(diff, pad)
        ok_after = np.pad(ok, pad[:2])
        use_after = ok_after & (~ok_before | (np.abs(after[..., 2]) < np.abs(before[..., 2])))
        return np.where(use_after[..., None], after, np.where(ok_before[..., None], before, 0.0))

    n = np.cross(tangent(1), tangent(0))
    facing = np.sum(n * cam, -1) > 0                      # pointing away from the camera: flip
    n[facing] *= -1
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    n *= mask[..., None]
    n = np.stack([uniform_filter(n[..., c], 3, mode="constant") for c in range(3)], -1)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    world = n @ views.cam_to_world[i][:3, :3].T
    return (world * mask[..., None]).astype(np.float32)


def view_surface(views: Views, i: int) -> tuple[Surface, np.ndarray, np.ndarray]:
    """(surface points of view `i`'s foreground pixels, their rows, their cols)."""
    xyz, rows, cols = backproject(views, i)
    normals = view_normals(views, i)[rows, cols].astype(np.float64)
    return Surface(xyz, normals), rows, cols


def surface(views: Views, voxels: int = 128, max_points: int = 30000, seed: int = 0) -> Surface:
    """A uniform sample of the visible surface of all views: one point per cell of a grid with `voxels`
    cells along the longest side and per normal direction (so both sides of a thin wall stay),
    at most `max_points`."""
    parts = [view_surface(views, i)[0] for i in range(len(views))]
    xyz = np.concatenate([p.xyz for p in parts])
    normals = np.concatenate([p.normals for p in parts])
    lo, hi = xyz.min(0), xyz.max(0)
    cell = max(float((hi - lo).max()) / voxels, 1e-9)
    keys = np.concatenate([np.floor((xyz - lo) / cell), (normals > 0)], 1).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    if len(first) > max_points:
        first = np.random.default_rng(seed).choice(first, max_points, replace=False)
    return Surface(xyz[np.sort(first)], normals[np.sort(first)])


def label_views(views: Views, labeller, category: str, seed: int = 0) -> tuple[Views, dict]:
    """Views whose part images carry `labeller`'s parts (indices into ``labeller.parts_for(category)``),
    and the parameters the labeller fitted (JSON-able, recorded with the object)."""
    params = labeller.fit(surface(views, seed=seed), category)
    part = np.full(views.part.shape, -1, np.int16)
    for i in range(len(views)):
        points, rows, cols = view_surface(views, i)
        part[i, rows, cols] = labeller.label(points, params)
    return replace(views, part=part), params


# -- helpers for rules --------------------------------------------------------------------------------

def circle_fit(xy: np.ndarray, iterations: int = 8) -> tuple[np.ndarray, float]:
    """(centre, radius) of the circle through 2-D points, robust to a minority of outliers (a handle):
    algebraic (Kasa) least squares, reweighted by the residuals (Cauchy weights)."""
    xy = np.asarray(xy, np.float64)
    centre = np.median(xy, 0)
    weights = np.ones(len(xy))
    radius = float(np.median(np.linalg.norm(xy - centre, axis=1)))
    for _ in range(iterations):
        a = np.column_stack([xy, np.ones(len(xy))]) * weights[:, None]
        b = (xy ** 2).sum(1) * weights
        sol, *_ = np.linalg.lstsq(a, b, rcond=None)
        centre = sol[:2] / 2
        radius = float(np.sqrt(max(sol[2] + centre @ centre, 1e-18)))
        res = np.linalg.norm(xy - centre, axis=1) - radius
        scale = max(1.4826 * float(np.median(np.abs(res))), 1e-3 * radius, 1e-12)
        weights = 1.0 / (1.0 + (res / (2 * scale)) ** 2)
    return centre, radius


def basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors that complete `axis` to an orthonormal frame."""
    axis = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    b1 = np.cross(axis, helper)
    b1 /= np.linalg.norm(b1)
    return b1, np.cross(axis, b1)


@dataclass(frozen=True)
class Cylindrical:
    """Cylindrical coordinates about an axis: ``t`` along it, ``r`` from it, ``theta`` around it."""

    origin: np.ndarray    # a point on the axis
    axis: np.ndarray      # unit direction

    @classmethod
    def fit(cls, xyz: np.ndarray, axis: np.ndarray, weights_from: np.ndarray | None = None) -> "Cylindrical":
        """The axis of direction `axis` through the centre of the circle fitted to the points projected
        on the plane across it (`weights_from`: a mask of the points to fit on, e.g. side-facing ones)."""
        axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
        b1, b2 = basis(axis)
        pts = xyz if weights_from is None or weights_from.sum() < 10 else xyz[weights_from]
        centre, _ = circle_fit(np.column_stack([pts @ b1, pts @ b2]))
        origin = centre[0] * b1 + centre[1] * b2
        return cls(origin, axis)

    def coords(self, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, r, theta) of each point."""
        rel = xyz - self.origin
        t = rel @ self.axis
        radial = rel - t[:, None] * self.axis
        b1, b2 = basis(self.axis)
        return t, np.linalg.norm(radial, axis=1), np.arctan2(radial @ b2, radial @ b1)

    def radial_unit(self, xyz: np.ndarray) -> np.ndarray:
        """Unit vectors from the axis out to each point (across the axis)."""
        rel = xyz - self.origin
        radial = rel - (rel @ self.axis)[:, None] * self.axis
        return radial / np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-12)


def radial_profile(t: np.ndarray, r: np.ndarray, theta: np.ndarray, bins: int = 24, sectors: int = 36,
                   coverage: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bin centres, outer radius per bin, covered share of sectors per bin) of a body of revolution.

    Each bin along t is cut into `sectors` around the axis; its radius is the median over the
    sectors of the largest r there, so a handle or spout (a few sectors) does not widen it. Bins where
    fewer than `coverage` of the sectors hold points take the radius of the nearest bin that has it.
    """
    edges = np.linspace(t.min(), t.max() + 1e-9, bins + 1)
    b = np.clip(np.digitize(t, edges) - 1, 0, bins - 1)
    s = np.clip(((theta + np.pi) / (2 * np.pi) * sectors).astype(np.int64), 0, sectors - 1)
    cell_max = np.full((bins, sectors), np.nan)
    np.fmax.at(cell_max, (b, s), r)
    covered = np.isfinite(cell_max).mean(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # bins with no point at all
        radius = np.where(covered >= coverage, np.nanmedian(cell_max, 1), np.nan)
    good = np.nonzero(np.isfinite(radius))[0]
    if good.size:
        nearest = good[np.abs(np.arange(bins)[:, None] - good[None, :]).argmin(1)]
        radius = radius[nearest]
    return (edges[:-1] + edges[1:]) / 2, radius, covered


def principal_axes(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centroid, 3 x 3 rows = unit axes, longest first, variances) of a point set."""
    centroid = xyz.mean(0)
    values, vectors = np.linalg.eigh(np.cov((xyz - centroid).T))
    order = np.argsort(values)[::-1]
    return centroid, vectors[:, order].T, values[order]


def symmetry_axis(xyz: np.ndarray, candidates: list[np.ndarray] | None = None, bins: int = 16) -> np.ndarray:
    """The direction, among the principal axes and the world's up (or `candidates`), about which the
    points look most like a body of revolution (the smallest spread of the distance to the axis
    within slices along it, relative to the slice's median distance), refined by :func:`refine_axis`."""
    if candidates is None:
        candidates = list(principal_axes(xyz)[1]) + [UP]
    best, best_score = None, np.inf
    for axis in candidates:
        cyl = Cylindrical.fit(xyz, axis)
        t, r, _ = cyl.coords(xyz)
        edges = np.linspace(t.min(), t.max() + 1e-9, bins + 1)
        b = np.digitize(t, edges) - 1
        spreads = []
        for k in range(bins):
            rk = r[b == k]
            if len(rk) >= 20:
                spreads.append(float(np.median(np.abs(rk - np.median(rk)))) / max(float(np.median(rk)), 1e-9))
        score = float(np.mean(spreads)) if spreads else np.inf
        if score < best_score:
            best, best_score = np.asarray(axis, float) / np.linalg.norm(axis), score
    return refine_axis(xyz, best, bins)


def refine_axis(xyz: np.ndarray, axis: np.ndarray, bins: int = 16) -> np.ndarray:
    """`axis` made to run through the centres of the circles fitted to slices across it (the
    principal axes of a body sampled from one side are a little tilted), keeping its sense."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    b1, b2 = basis(axis)
    t = xyz @ axis
    edges = np.linspace(t.min(), t.max() + 1e-9, bins + 1)
    b = np.digitize(t, edges) - 1
    centres = []
    for k in range(bins):
        pts = xyz[b == k]
        if len(pts) >= 30:
            c, _ = circle_fit(np.column_stack([pts @ b1, pts @ b2]))
            centres.append(c[0] * b1 + c[1] * b2 + np.median(pts @ axis) * axis)
    if len(centres) < 3:
        return axis
    refined = principal_axes(np.array(centres))[1][0]
    return refined if refined @ axis > 0 else -refined


def change_point(values: np.ndarray, min_share: float = 0.15) -> int:
    """Index that splits a sequence into two runs with the least squared deviation from each run's
    mean (each run at least `min_share` of the sequence): the step in a thickness profile."""
    n = len(values)
    lo = max(1, int(np.ceil(min_share * n)))
    best, best_cost = lo, np.inf
    for s in range(lo, n - lo + 1):
        a, b = values[:s], values[s:]
        cost = ((a - a.mean()) ** 2).sum() + ((b - b.mean()) ** 2).sum()
        if cost < best_cost:
            best, best_cost = s, cost
    return best
