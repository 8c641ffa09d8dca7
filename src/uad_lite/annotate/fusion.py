"""From views to a labelled point cloud with fused DINOv2 features, and back from points to pixels.

- :func:`point_cloud`: back-project every view's foreground pixels to the world frame and downsample
  uniformly on a voxel grid; each point keeps the part and link of the pixel it came from.
- :func:`fuse_features`: a point counts in a view where it projects inside the image onto the
  foreground and its depth agrees with the depth image within `mu`; its feature is the mean over the
  views that see it of the view's features, bilinearly upsampled to the image (sampled at the point's
  pixel, which equals reading the upsampled map there without building it).
- :class:`PixelIndex`: nearest point (scipy cKDTree) of every foreground pixel of every view, so that
  any per-point value (cluster, similarity) becomes per-pixel images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .render import Views


@dataclass
class PointCloud:
    xyz: np.ndarray    # N x 3 world coordinates
    part: np.ndarray   # N part indices
    link: np.ndarray   # N link indices


def backproject(views: Views, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points of view `i`'s foreground pixels, with their (rows, cols)."""
    rows, cols = np.nonzero(views.mask[i])
    z = views.depth[i][rows, cols].astype(np.float64)
    k = views.intrinsics
    x = (cols + 0.5 - k[0, 2]) / k[0, 0] * z
    y = (rows + 0.5 - k[1, 2]) / k[1, 1] * z
    pose = views.cam_to_world[i]
    xyz = np.stack([x, y, z], 1) @ pose[:3, :3].T + pose[:3, 3]
    return xyz, rows, cols


def point_cloud(views: Views, voxels: int = 96, max_points: int = 8000, seed: int = 0) -> PointCloud:
    """Aggregated foreground points of all views, one per cell of a grid with `voxels` cells along
    the object's longest side, at most `max_points` (a uniform random subset beyond that)."""
    chunks, parts, links = [], [], []
    for i in range(len(views)):
        xyz, rows, cols = backproject(views, i)
        chunks.append(xyz)
        parts.append(views.part[i][rows, cols])
        links.append(views.link[i][rows, cols])
    xyz, part, link = np.concatenate(chunks), np.concatenate(parts), np.concatenate(links)
    lo, hi = xyz.min(0), xyz.max(0)
    cell = max(float((hi - lo).max()) / voxels, 1e-9)
    keys = np.floor((xyz - lo) / cell).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    if len(first) > max_points:
        first = np.random.default_rng(seed).choice(first, max_points, replace=False)
    first = np.sort(first)
    return PointCloud(xyz[first], part[first].astype(np.int16), link[first].astype(np.int16))


def project(views: Views, i: int, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates (u, v: continuous, pixel centres at +0.5) and depth of points in view `i`."""
    world_to_cam = np.linalg.inv(views.cam_to_world[i])
    cam = xyz @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    z = cam[:, 2]
    safe = np.where(z > 1e-9, z, 1e-9)
    k = views.intrinsics
    return cam[:, 0] / safe * k[0, 0] + k[0, 2], cam[:, 1] / safe * k[1, 1] + k[1, 2], z


def visibility(views: Views, xyz: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(visible K x N, u K x N, v K x N): where each point is seen by each view (depth test within mu)."""
    h, w = views.size
    vis, us, vs = [], [], []
    for i in range(len(views)):
        u, v, z = project(views, i, xyz)
        col, row = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        inside = (z > 0) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
        col, row = np.clip(col, 0, w - 1), np.clip(row, 0, h - 1)
        seen = inside & views.mask[i][row, col] & (np.abs(views.depth[i][row, col] - z) <= mu)
        vis.append(seen)
        us.append(u)
        vs.append(v)
    return np.stack(vis), np.stack(us), np.stack(vs)


def sample_bilinear(grid: np.ndarray, u: np.ndarray, v: np.ndarray, height: int, width: int) -> np.ndarray:
    """Values (N x C) of a C x rows x cols feature grid, bilinearly upsampled to height x width
    (``align_corners=False``, as torch and Pillow resize), at continuous pixel positions (u, v)."""
    channels, rows, cols = grid.shape
    gx = np.clip(u * cols / width - 0.5, 0, cols - 1)
    gy = np.clip(v * rows / height - 0.5, 0, rows - 1)
    x0, y0 = np.floor(gx).astype(np.int64), np.floor(gy).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, cols - 1), np.minimum(y0 + 1, rows - 1)
    fx, fy = (gx - x0)[:, None], (gy - y0)[:, None]
    flat = grid.reshape(channels, -1).T
    top = flat[y0 * cols + x0] * (1 - fx) + flat[y0 * cols + x1] * fx
    bottom = flat[y1 * cols + x0] * (1 - fx) + flat[y1 * cols + x1] * fx
    return top * (1 - fy) + bottom * fy


def fuse_features(views: Views, xyz: np.ndarray, features: list[np.ndarray], mu: float) -> tuple[np.ndarray, np.ndarray]:
    """(N x C fused features, N views-seen counts); `features[i]` is view i's C x rows x cols grid."""
    visible, us, vs = visibility(views, xyz, mu)
    h, w = views.size
    total = np.zeros((len(xyz), features[0].shape[0]), np.float64)
    for i, grid in enumerate(features):
        idx = np.nonzero(visible[i])[0]
        if idx.size:
            total[idx] += sample_bilinear(grid, us[i, idx], vs[i, idx], h, w)
    count = visible.sum(0)
    fused = total / np.maximum(count, 1)[:, None]
    return fused.astype(np.float32), count


class PixelIndex:
    """The nearest point of each foreground pixel, per view (for overlays and map projection)."""

    def __init__(self, views: Views, xyz: np.ndarray):
        tree = cKDTree(xyz)
        self.shape = views.mask.shape
        self.pixels, self.nearest = [], []
        for i in range(len(views)):
            pts, rows, cols = backproject(views, i)
            self.pixels.append((rows, cols))
            self.nearest.append(tree.query(pts)[1])

    def image(self, i: int, values: np.ndarray, background=0) -> np.ndarray:
        """View `i` as an image of per-point `values` (background elsewhere)."""
        out = np.full(self.shape[1:] + values.shape[1:], background, dtype=values.dtype)
        rows, cols = self.pixels[i]
        out[rows, cols] = values[self.nearest[i]]
        return out
