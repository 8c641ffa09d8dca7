"""Small rigid-transform helpers (poses are 4x4 homogeneous matrices in the world frame)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of the rotation matrix `R`."""
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def pose(position, rotation=None) -> np.ndarray:
    """4x4 pose from a position and a 3x3 matrix or `scipy` Rotation (identity when None)."""
    T = np.eye(4)
    T[:3, 3] = position
    if rotation is not None:
        T[:3, :3] = rotation.as_matrix() if isinstance(rotation, Rotation) else np.asarray(rotation)
    return T


def pose_to_action(T: np.ndarray, close: bool) -> np.ndarray:
    """Keyframe action vector [x, y, z, rotation vector (3), gripper] (gripper 1 = close)."""
    rv = Rotation.from_matrix(T[:3, :3]).as_rotvec()
    return np.concatenate([T[:3, 3], rv, [1.0 if close else 0.0]]).astype(np.float32)


def action_to_pose(action) -> tuple[np.ndarray, bool]:
    """Inverse of `pose_to_action`: (4x4 pose, close?)."""
    a = np.asarray(action, dtype=float)
    return pose(a[:3], Rotation.from_rotvec(a[3:6])), bool(a[6] >= 0.5)


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """MuJoCo-order quaternion (w, x, y, z) of a rotation matrix."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def yaw_quat(yaw: float) -> np.ndarray:
    """MuJoCo quaternion of a rotation by `yaw` (rad) about world z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Rotation (3x3, columns = camera x, y, z axes) of a MuJoCo camera at `eye` looking at `target`.

    MuJoCo cameras look along their -z axis with +y up in the image.
    """
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    x = np.cross(f, up)
    x /= np.linalg.norm(x)
    y = np.cross(x, f)
    return np.stack([x, y, -f], axis=1)
