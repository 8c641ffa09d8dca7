"""Affordance maps in 3D: a map and an aligned depth image -> points, and a target with its approach direction.

    >>> lifted = uad_lite.lift(m, depth, (fx, fy, cx, cy))       # depth in metres, aligned with m's image
    >>> t = lifted.best()
    >>> t.position, t.normal, t.approach                         # metres and unit vectors, camera frame

Frames follow OpenCV: x right, y down, z forward (the optical axis), origin at the camera centre; with a 4 x 4
camera-to-world pose, points and normals are in the world frame instead. Depth is the distance along the optical
axis (what RealSense-style cameras report after aligning depth to colour), not along the ray.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ConfigError, DepthError
from .maps import AffordanceMap


def camera_matrix(intrinsics) -> np.ndarray:
    """The 3 x 3 pinhole matrix K from K itself or from ``(fx, fy, cx, cy)``; :class:`ConfigError` otherwise."""
    k = np.asarray(intrinsics, dtype=np.float64)
    if k.shape == (4,):
        fx, fy, cx, cy = k
        k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    if k.shape != (3, 3):
        raise ConfigError(f"intrinsics must be a 3 x 3 matrix or (fx, fy, cx, cy), got shape {k.shape}")
    if not np.isfinite(k).all() or k[0, 0] <= 0 or k[1, 1] <= 0 or k[0, 1] != 0 or (k[2] != (0, 0, 1)).any():
        raise ConfigError(f"intrinsics are not a pinhole matrix (fx, fy > 0, no skew): {k.tolist()}")
    return k


def check_pose(camera_to_world) -> np.ndarray:
    """`camera_to_world` as a 4 x 4 rigid transform; :class:`ConfigError` for anything else."""
    T = np.asarray(camera_to_world, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ConfigError(f"camera_to_world must be a finite 4 x 4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if (T[3] != (0, 0, 0, 1)).any() or not np.allclose(R @ R.T, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0:
        raise ConfigError("camera_to_world is not a rigid transform (rotation and translation, last row 0 0 0 1)")
    return T


def depth_to_points(depth: np.ndarray, intrinsics, camera_to_world=None, *, depth_scale: float = 1.0,
                    pixel_center: float = 0.0) -> np.ndarray:
    """H x W x 3 float32 point (metres) of every pixel of a depth image, in the camera frame, or the world
    frame with `camera_to_world`; NaN where the depth is invalid (0, negative, NaN or infinite).

    `depth_scale` turns the raw values into metres (0.001 for a uint16 image in millimetres). `pixel_center`
    is where K puts the centre of pixel (col, row): at (col, row) + 0 for OpenCV and RealSense intrinsics,
    + 0.5 for the robot module's MuJoCo cameras."""
    z = _metres(depth, depth_scale)
    k = camera_matrix(intrinsics)
    h, w = z.shape
    u, v = np.meshgrid(np.arange(w) + pixel_center, np.arange(h) + pixel_center)
    cam = np.stack([(u - k[0, 2]) / k[0, 0] * z, (v - k[1, 2]) / k[1, 1] * z, z], axis=-1)
    if camera_to_world is not None:
        T = check_pose(camera_to_world)
        cam = cam @ T[:3, :3].T + T[:3, 3]
    return cam.astype(np.float32)


def _metres(depth, depth_scale: float) -> np.ndarray:
    z = np.asarray(depth)
    if z.ndim == 3 and z.shape[2] == 1:
        z = z[..., 0]
    if z.ndim != 2 or z.size == 0 or not (np.issubdtype(z.dtype, np.floating) or np.issubdtype(z.dtype, np.integer)):
        raise DepthError(f"depth must be a non-empty H x W array of numbers, got {z.dtype} of shape {z.shape}")
    if not (np.isfinite(depth_scale) and depth_scale > 0):
        raise ConfigError(f"depth_scale must be a positive number, got {depth_scale}")
    z = z.astype(np.float64) * depth_scale
    z[~(np.isfinite(z) & (z > 0))] = np.nan
    return z


@dataclass(frozen=True)
class Target:
    """The best point of a lifted map: where to go and from which side."""

    position: np.ndarray  # 3, metres
    normal: np.ndarray    # 3, unit: the surface normal there, pointing out of the surface toward the camera
    value: float          # the map's value at its pixel
    pixel: tuple[int, int]  # (x, y) in the map

    @property
    def approach(self) -> np.ndarray:
        """Unit direction in which a gripper moves to reach the surface: against the normal."""
        return -self.normal


class LiftedMap:
    """A map's pixels with valid depth as 3D points: `points` (N x 3, metres), `values` (N), `pixels` (N x 2,
    x and y), in `frame` ("camera" or "world"); :meth:`best` gives the target with its surface normal."""

    def __init__(self, values: np.ndarray, camera_points: np.ndarray, camera_to_world: np.ndarray | None):
        self._values, self._camera_points, self._pose = values, camera_points, camera_to_world
        self._valid = ~np.isnan(camera_points[..., 0])
        rows, cols = np.nonzero(self._valid)
        self.pixels = np.stack([cols, rows], axis=1)
        self.values = values[rows, cols]
        self.points = self._to_frame(camera_points[rows, cols])
        self.frame = "camera" if camera_to_world is None else "world"

    def _to_frame(self, points: np.ndarray, direction: bool = False) -> np.ndarray:
        if self._pose is None:
            return points
        moved = points @ self._pose[:3, :3].T.astype(np.float32)
        return moved if direction else moved + self._pose[:3, 3].astype(np.float32)

    def best(self, window: int = 7, radius: float = 0.02) -> Target:
        """The valid pixel of highest value, its point, and the normal of the plane fitted to the points of
        the `window` x `window` pixels around it that lie within `radius` metres of it (so that what lies
        behind a depth edge does not tilt it), turned toward the camera."""
        if window < 3 or window % 2 == 0:
            raise ConfigError(f"window must be an odd number of pixels, at least 3, got {window}")
        if not len(self.values):
            raise DepthError("no pixel of the map has a valid depth (all 0, NaN or infinite)")
        x, y = (int(c) for c in self.pixels[int(np.argmax(self.values))])
        centre = self._camera_points[y, x].astype(np.float64)
        r = window // 2
        patch = self._camera_points[max(y - r, 0):y + r + 1, max(x - r, 0):x + r + 1].reshape(-1, 3).astype(np.float64)
        patch = patch[np.linalg.norm(patch - centre, axis=1) <= radius]  # NaN rows drop out here too
        spread = patch - patch.mean(axis=0) if len(patch) else np.zeros((0, 3))
        eigenvalues, eigenvectors = np.linalg.eigh(spread.T @ spread)
        if len(patch) < 3 or eigenvalues[1] <= 1e-9 * eigenvalues[2]:  # fewer than 3 points, or all on a line
            raise DepthError(f"too few valid depth points around the best pixel ({x}, {y}) to fit a surface "
                             f"({len(patch)} within {radius} m in {window} x {window} pixels)")
        normal = eigenvectors[:, 0]
        if normal @ centre > 0:  # the camera sits at the origin: the normal must point back to it
            normal = -normal
        position = self._to_frame(centre[None].astype(np.float32))[0]
        normal = self._to_frame(normal[None].astype(np.float32), direction=True)[0]
        return Target(position.astype(np.float64), normal.astype(np.float64) / np.linalg.norm(normal),
                      float(self._values[y, x]), (x, y))


def lift(affordance, depth: np.ndarray, intrinsics, camera_to_world=None, *, depth_scale: float = 1.0,
         pixel_center: float = 0.0) -> LiftedMap:
    """Lift an :class:`AffordanceMap` (or an H x W array) to 3D with a depth image aligned to its image (same
    H x W) and that image's pinhole intrinsics: a 3 x 3 K or ``(fx, fy, cx, cy)``. `camera_to_world` (4 x 4)
    puts the points in the world frame; `depth_scale` and `pixel_center` as in :func:`depth_to_points`."""
    values = affordance.array if isinstance(affordance, AffordanceMap) else np.asarray(affordance)
    if values.ndim != 2 or not np.issubdtype(values.dtype, np.number):
        raise ConfigError(f"the map must be an AffordanceMap or an H x W array of numbers, got {values.dtype} "
                          f"of shape {values.shape}")
    z = np.asarray(depth)
    if z.shape[:2] != values.shape:
        raise DepthError(f"the depth image is {z.shape[1::-1] if z.ndim >= 2 else z.shape} (W x H) but the map "
                         f"is {values.shape[1]} x {values.shape[0]}: align depth to the colour image first")
    pose = None if camera_to_world is None else check_pose(camera_to_world)
    points = depth_to_points(z, intrinsics, depth_scale=depth_scale, pixel_center=pixel_center)
    return LiftedMap(values.astype(np.float32), points, pose)
