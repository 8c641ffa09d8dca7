"""Render K views around an object: RGB, metric depth, foreground, part and link labels, cameras.

Headless on the CPU with MuJoCo's offscreen renderer (``MUJOCO_GL=egl``), shadows off. Cameras look at
the centre of the object's bounds from a sphere that fits it in the frame; yaws are spaced evenly
and elevations cycle through `elevations`. Camera frames follow OpenCV: x right, y down, z forward.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import AssetError
from ..headless import import_mujoco
from .scene import VISIBLE_GROUP, ObjectScene

ELEVATIONS = (20.0, 40.0, 60.0)
BACKGROUND = (255, 255, 255)


@dataclass
class Views:
    """K rendered views of one object."""

    rgb: np.ndarray           # K x H x W x 3 uint8, background set to `BACKGROUND`
    depth: np.ndarray         # K x H x W float32 metres along the optical axis, 0 on the background
    mask: np.ndarray          # K x H x W bool foreground
    part: np.ndarray          # K x H x W int16 index into ObjectScene.parts, -1 on the background
    link: np.ndarray          # K x H x W int16 index into ObjectScene.links, -1 on the background
    intrinsics: np.ndarray    # 3 x 3 pinhole matrix (same for every view)
    cam_to_world: np.ndarray  # K x 4 x 4 camera-to-world transforms (OpenCV camera axes)
    azimuth: np.ndarray       # K degrees
    elevation: np.ndarray     # K degrees above the horizon

    def __len__(self) -> int:
        return self.rgb.shape[0]

    @property
    def size(self) -> tuple[int, int]:
        return self.rgb.shape[1], self.rgb.shape[2]


def view_angles(k: int, elevations=ELEVATIONS) -> tuple[np.ndarray, np.ndarray]:
    """(azimuths, elevations) in degrees of `k` views: even yaws, elevations cycling."""
    if k < 1:
        raise AssetError(f"need at least one view, got {k}")
    azimuth = np.arange(k) * 360.0 / k
    elevation = np.array([elevations[i % len(elevations)] for i in range(k)], float)
    return azimuth, elevation


def render_views(scene: ObjectScene, k: int = 14, size: int = 448, margin: float = 1.08,
                 elevations=ELEVATIONS, background=BACKGROUND) -> Views:
    """Render `k` square views of `size` pixels; raises :class:`AssetError` if the object is not seen."""
    mujoco = import_mujoco()

    model, data = scene.model, scene.data
    extent = scene.extent_points()
    lo, hi = extent.min(0), extent.max(0)
    centre, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2)
    if not np.isfinite(radius) or radius <= 0:
        raise AssetError("the object's bounds are empty")
    fovy = float(model.vis.global_.fovy)
    corners = extent - centre
    far = margin * radius / np.sin(np.radians(fovy) / 2) + 2 * radius   # beyond any fitted distance
    model.vis.map.znear = 1e-3 * radius / max(model.stat.extent, 1e-9)
    model.vis.map.zfar = 2 * far / max(model.stat.extent, 1e-9)
    model.vis.headlight.ambient[:] = 0.35
    model.vis.headlight.diffuse[:] = 0.45
    model.vis.headlight.specular[:] = 0.05

    geom_part = np.full(model.ngeom, -1, np.int16)
    geom_part[scene.geoms] = scene.geom_part
    geom_link = np.full(model.ngeom, -1, np.int16)
    geom_link[scene.geoms] = scene.geom_link

    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    option.geomgroup[VISIBLE_GROUP] = 1
    option.sitegroup[:] = 0
    option.tendongroup[:] = 0
    option.flags[mujoco.mjtVisFlag.mjVIS_LIGHT] = 0
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = centre

    azimuth, elevation = view_angles(k, elevations)
    rgbs, depths, segs, poses = [], [], [], []
    try:
        renderer = mujoco.Renderer(model, size, size)
    except Exception as e:
        raise AssetError(f"cannot open an offscreen renderer (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {e}") from None
    off = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX,
           mujoco.mjtRndFlag.mjRND_FOG, mujoco.mjtRndFlag.mjRND_HAZE)
    with renderer:
        for az, el in zip(azimuth, elevation):
            camera.azimuth, camera.elevation, camera.distance = az, -el, 1.0
            renderer.update_scene(data, camera, option)
            camera.distance = _fit_distance(mujoco.mjv_averageCamera(*renderer.scene.camera), corners, fovy, margin)
            renderer.update_scene(data, camera, option)
            for flag in off:
                renderer.scene.flags[flag] = 0
            poses.append(_cam_to_world(mujoco.mjv_averageCamera(*renderer.scene.camera)))
            rgbs.append(renderer.render().copy())
            renderer.enable_depth_rendering()
            depths.append(renderer.render().copy())
            renderer.disable_depth_rendering()
            renderer.enable_segmentation_rendering()
            segs.append(renderer.render().copy())
            renderer.disable_segmentation_rendering()

    seg = np.stack(segs)
    is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (seg[..., 0] >= 0)
    gid = np.where(is_geom, seg[..., 0], 0)
    part = np.where(is_geom, geom_part[gid], -1).astype(np.int16)
    link = np.where(is_geom, geom_link[gid], -1).astype(np.int16)
    mask = part >= 0
    if not mask.any():
        raise AssetError("empty render: no pixel of the object is visible in any view")
    depth = np.where(mask, np.stack(depths), 0).astype(np.float32)
    rgb = np.stack(rgbs)
    rgb[~mask] = np.asarray(background, np.uint8)
    focal = (size / 2) / np.tan(np.radians(fovy) / 2)
    intrinsics = np.array([[focal, 0, size / 2], [0, focal, size / 2], [0, 0, 1]], float)
    return Views(rgb, depth, mask, part, link, intrinsics, np.stack(poses), azimuth, elevation)


def _fit_distance(glcam, corners: np.ndarray, fovy: float, margin: float) -> float:
    """Camera distance at which the object's extent points (relative to the centre) fill the frame."""
    forward, up = np.asarray(glcam.forward, float), np.asarray(glcam.up, float)
    right = np.cross(forward, up)
    t = np.tan(np.radians(fovy) / 2) / margin
    z = corners @ forward
    extent = np.maximum(np.abs(corners @ right), np.abs(corners @ up))
    return float(max((extent / t - z).max(), (-z).max() * 1.05, 1e-6))


def _cam_to_world(glcam) -> np.ndarray:
    """OpenCV camera-to-world pose of MuJoCo's mono camera (the average of its two eyes)."""
    forward = np.asarray(glcam.forward, float)
    up = np.asarray(glcam.up, float)
    right = np.cross(forward, up)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = right, -up, forward
    pose[:3, 3] = glcam.pos
    return pose
