"""Fixed RGB-D cameras: placement, intrinsics/extrinsics, offscreen rendering, depth to world points.

Conventions: images are row-major with the origin at the top-left pixel; intrinsics are the pinhole matrix K
of that image (pixel centres at integer + 0.5); extrinsics are the 4x4 camera-to-world pose in the OpenCV
convention (x right, y down, z forward). Depth is the distance along the optical axis in metres.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .. import errors
from ..headless import import_mujoco
from ..lift import depth_to_points
from .geometry import look_at, quat_wxyz
from .panda import VISUAL_GROUP

_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])  # MuJoCo cameras look along -z with y up
PIXEL_CENTER = 0.5  # where `intrinsics` puts the centre of pixel (col, row): at (col + 0.5, row + 0.5)


@dataclass(frozen=True)
class CameraSpec:
    """A fixed camera looking from `eye` at `target` (world frame) with vertical field of view `fovy` (deg)."""

    name: str
    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fovy: float = 55.0

    def add_to(self, spec) -> None:
        spec.worldbody.add_camera(name=self.name, pos=list(self.eye), quat=list(quat_wxyz(look_at(self.eye, self.target))),
                                  fovy=self.fovy)


def mirror_order(specs, names: list[str]) -> list[int] | None:
    """For cameras `names` (of `specs`): the index of each one's mirror image in the plane y = 0 (the camera
    whose eye and target are its own with y negated), or None if some camera has no mirror image there.

    Seen through its mirror camera and flipped left-right, a camera's image is what it would see of the scene
    mirrored in y = 0, which is what `policy.train`'s mirror augmentation uses."""
    by_name = {c.name: c for c in specs}
    flip = np.array([1.0, -1.0, 1.0])
    order = []
    for name in names:
        c = by_name[name]
        match = [i for i, other in enumerate(names)
                 if np.allclose(np.array(by_name[other].eye) * flip, c.eye, atol=1e-6)
                 and np.allclose(np.array(by_name[other].target) * flip, c.target, atol=1e-6)
                 and by_name[other].fovy == c.fovy]
        if not match:
            return None
        order.append(match[0])
    return order


def intrinsics(fovy_deg: float, height: int, width: int) -> np.ndarray:
    """Pinhole matrix of a MuJoCo camera rendered at height x width (square pixels)."""
    f = 0.5 * height / np.tan(np.radians(fovy_deg) / 2)
    return np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])


def depth_to_world(depth: np.ndarray, K: np.ndarray, camera_to_world: np.ndarray) -> np.ndarray:
    """World coordinates (H x W x 3 float32) of every pixel of a depth image of these cameras (metres along the
    optical axis; 0 where nothing was hit, and there the point is 0 too): `uad_lite.depth_to_points` with
    these cameras' pixel centres."""
    xyz = depth_to_points(depth, K, camera_to_world, pixel_center=PIXEL_CENTER)
    xyz[np.isnan(xyz[..., 0])] = 0.0
    return xyz


def project(points: np.ndarray, K: np.ndarray, camera_to_world: np.ndarray) -> np.ndarray:
    """Pixel coordinates (N x 2, u right, v down) of world points (N x 3)."""
    T = np.linalg.inv(camera_to_world)
    cam = np.asarray(points) @ T[:3, :3].T + T[:3, 3]
    uv = cam @ K.T
    return uv[:, :2] / uv[:, 2:3]


class CameraRig:
    """Renders the model's named cameras: RGB (uint8), depth (float32 m), geom segmentation (int32 ids)."""

    def __init__(self, model, names: list[str], height: int, width: int):
        mujoco = import_mujoco()

        self._mj = mujoco
        self.model, self.names, self.height, self.width = model, list(names), height, width
        try:
            self.renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as e:  # no GL context: e.g. mujoco was imported before MUJOCO_GL=egl was set
            raise errors.ConfigError(f"cannot open an offscreen renderer (MUJOCO_GL="
                                     f"{os.environ.get('MUJOCO_GL')}; set MUJOCO_GL=egl before importing mujoco): "
                                     f"{e}") from None
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = 0
        self.option.geomgroup[VISUAL_GROUP] = 1
        self.option.sitegroup[:] = 0
        self.ids = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, n) for n in self.names}
        self.K = {n: intrinsics(float(model.cam_fovy[i]), height, width) for n, i in self.ids.items()}

    def extrinsics(self, data, name: str) -> np.ndarray:
        """Camera-to-world pose (OpenCV convention) of camera `name`."""
        i = self.ids[name]
        T = np.eye(4)
        T[:3, :3] = data.cam_xmat[i].reshape(3, 3) @ _MJ_TO_CV
        T[:3, 3] = data.cam_xpos[i]
        return T

    def rgb(self, data, name: str) -> np.ndarray:
        self.renderer.update_scene(data, camera=self.ids[name], scene_option=self.option)
        return self.renderer.render().copy()

    def depth(self, data, name: str) -> np.ndarray:
        self.renderer.enable_depth_rendering()
        try:
            self.renderer.update_scene(data, camera=self.ids[name], scene_option=self.option)
            return self.renderer.render().astype(np.float32)
        finally:
            self.renderer.disable_depth_rendering()

    def geom_ids(self, data, name: str) -> np.ndarray:
        """Per-pixel id of the visible geom (-1 for the background)."""
        self.renderer.enable_segmentation_rendering()
        try:
            self.renderer.update_scene(data, camera=self.ids[name], scene_option=self.option)
            seg = self.renderer.render()
        finally:
            self.renderer.disable_segmentation_rendering()
        ids = seg[..., 0].astype(np.int32)
        ids[seg[..., 1] != int(self._mj.mjtObj.mjOBJ_GEOM)] = -1
        return ids

    def close(self) -> None:
        self.renderer.close()
