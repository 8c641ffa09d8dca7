"""Helpers the task definitions share: grasp orientations, container geometry, uniform sampling."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..geometry import yaw_quat

UP = np.array([0.0, 0.0, 1.0])


def side_grasp(approach) -> np.ndarray:
    """TCP rotation approaching horizontally along `approach`, fingers closing horizontally, TCP x down.

    (With TCP x down rather than up the Panda reaches such poses from its home posture without running its
    wrist joint 6 into its limit.)
    """
    z = np.asarray(approach, float).copy()
    z[2] = 0.0
    z /= np.linalg.norm(z)
    return np.stack([-UP, np.cross(UP, z), z], axis=1)


def top_grasp(axis) -> np.ndarray:
    """TCP rotation pointing down, fingers closing across the horizontal direction `axis` (TCP x = axis)."""
    x = np.asarray(axis, float).copy()
    x[2] = 0.0
    x /= np.linalg.norm(x)
    z = -UP
    return np.stack([x, np.cross(z, x), z], axis=1)


def rotate_about(axis, angle: float) -> np.ndarray:
    return Rotation.from_rotvec(np.asarray(axis, float) / np.linalg.norm(axis) * angle).as_matrix()


def in_container(point_world, container_pose: np.ndarray, props: dict, below_rim: bool, above: float = 0.15):
    """Where a world point is relative to an upright container: (radial distance, height above its base, inside?).

    `below_rim`: the point must be inside the cavity (base to rim); otherwise above the rim opening by at most
    `above` metres.
    """
    local = container_pose[:3, :3].T @ (np.asarray(point_world) - container_pose[:3, 3])
    radial, height = float(np.hypot(local[0], local[1])), float(local[2])
    if below_rim:
        inside = radial < props["inner_radius"] and props["base_height"] - 0.005 <= height <= props["rim_height"]
    else:
        inside = radial < props["rim_radius"] and props["rim_height"] <= height <= props["rim_height"] + above
    return radial, height, bool(inside)


def upright(pose: np.ndarray, max_tilt_deg: float = 20.0) -> bool:
    return bool(pose[2, 2] >= np.cos(np.radians(max_tilt_deg)))


def draw_arrangement(rng: np.random.Generator, arrangements: int, fixed: int | None) -> int:
    """One of `arrangements` discrete layouts: `fixed` if given, else drawn; `rng` draws either way, so the
    rest of the layout stays the seed's."""
    drawn = int(rng.integers(arrangements))
    return drawn if fixed is None else int(fixed)


def jitter(rng: np.random.Generator, center, half_range) -> np.ndarray:
    """`center` plus a uniform offset in [-half_range, half_range] per axis."""
    c, h = np.asarray(center, float), np.asarray(half_range, float)
    return c + rng.uniform(-h, h)


def rest_on_table(env, obj, xy, yaw: float) -> None:
    """Place a free object upright at `xy` with yaw, its lowest collision point just on the table."""
    bottom = float(env.local_points(obj)[:, 2].min())
    env.place(obj, [xy[0], xy[1], -bottom + 0.0005], yaw_quat(yaw))
