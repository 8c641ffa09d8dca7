"""What the policy sees: per camera a visual representation plus depth, world xyz and (in the model) pixel
coordinates, and a proprioception vector; normalised as the paper's appendix says.

Visual representations (``obs``), each in (-1, 1):

- ``affordance``: the uad-lite affordance map of the current step's instruction with the robot's own pixels and
  the points outside the workspace box cleared, scaled so that its maximum over the views is 1, then ``2 a - 1``
  (the model was never trained on robot arms, which it often lights up, and its raw maps are low in absolute
  terms);
- ``rgb``: the camera image, ``rgb / 127.5 - 1``;
- ``dinov2``: the bundle backbone's patch features; the model standardises them, reduces them to 3 channels
  with a learned 1x1 convolution, upsamples them to the image and squashes them with tanh;
- ``oracle``: the ground-truth mask of the step's part, ``2 m - 1`` (an upper bound).

Geometry, per pixel: depth in units of `DEPTH_SCALE_M`, set to 0 where the point lies outside the workspace
box (or nothing was hit); world xyz clipped to the workspace box and mapped to (-1, 1). Pixels inside the box
are the policy's candidate points for the translation (see `model`).
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
from scipy.spatial.transform import Rotation

from ... import errors

CAMERA_SIZE = (128, 128)  # (H, W) of the policy's cameras
DEPTH_SCALE_M = 2.0
MIN_MAP_PEAK = 1e-3  # the affordance maps' scale floor: an empty map stays empty
VISUAL_CHANNELS = {"affordance": 1, "rgb": 3, "dinov2": 3, "oracle": 1}
PROPRIO_DIM = 11  # position (3), rotation 6-D (6), finger opening (1), gripper command (1)
FINGER_OPEN_M = 0.08


def geometry_channels(depth: np.ndarray, xyz: np.ndarray, low, high) -> tuple[np.ndarray, np.ndarray]:
    """(V, 4, H, W) float32 [depth, x, y, z] and the (V, H, W) mask of points inside the workspace box.

    `depth` is (V, H, W) metres (0: no return), `xyz` (V, H, W, 3) world metres.
    """
    low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
    valid = (depth > 0) & np.all((xyz >= low) & (xyz <= high), axis=-1)
    d = np.where(valid, depth / DEPTH_SCALE_M, 0.0)
    p = 2.0 * (np.clip(xyz, low, high) - low) / (high - low) - 1.0
    geom = np.concatenate([d[:, None], np.moveaxis(p, -1, 1)], axis=1).astype(np.float32)
    return geom, valid


def rotation_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(quat_wxyz, float)
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def proprio_features(proprio: np.ndarray, low, high) -> np.ndarray:
    """(11,) float32: TCP position in (-1, 1) of the workspace box, the first two columns of its rotation
    matrix, finger opening / 8 cm and the gripper command."""
    proprio = np.asarray(proprio, np.float64)
    low, high = np.asarray(low), np.asarray(high)
    pos = 2.0 * (proprio[:3] - low) / (high - low) - 1.0
    rot6 = rotation_matrix(proprio[3:7])[:, :2].T.reshape(-1)
    return np.concatenate([pos, rot6, [proprio[7] / FINGER_OPEN_M], [proprio[8]]]).astype(np.float32)


def bundle_fingerprint(bundle, obs: str = "affordance") -> str:
    """Short hash of what `obs` reads from a bundle: for ``dinov2`` the backbone and preprocessing only (a
    new head leaves those policies valid), otherwise every file (their sha256s in the manifest)."""
    m = bundle.manifest
    files = m["files"]
    if obs == "dinov2":
        files = {k: v for k, v in files.items() if k in (m["backbone"]["file"], m["backbone"]["pos_embed"])}
    return hashlib.sha256(json.dumps([files, m["preprocess"]], sort_keys=True).encode()).hexdigest()[:12]


class BackboneViews:
    """Affordance maps and DINOv2 features of camera images from one uad-lite model (one backbone pass each)."""

    def __init__(self, model):
        self.model = model

    def __call__(self, rgb: np.ndarray, instruction: str) -> dict[str, np.ndarray]:
        """`rgb` (V, H, W, 3) uint8 -> ``affordance`` (V, H, W) float32 in [0, 1], ``dinov2`` (V, C, r, c)."""
        from ...text import check_instruction

        text = check_instruction(instruction)
        emb = self.model.embed([text])
        aff, feats = [], []
        for image in rgb:
            f = self.model.features(image)
            aff.append(self.model.maps_from_embeddings(f, emb)[0])
            feats.append(f.features[0])
        return {"affordance": np.stack(aff).astype(np.float32), "dinov2": np.stack(feats).astype(np.float32)}


def affordance_channel(affordance: np.ndarray, robot_mask: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(V, H, W) maps in [0, 1] of one step -> (V, 1, H, W) in (-1, 1): robot pixels (`robot_mask`) and pixels
    outside the workspace (not `valid`) cleared, scaled to a maximum of 1 over the views."""
    a = np.where(np.asarray(robot_mask, bool) | ~np.asarray(valid, bool), 0.0, np.asarray(affordance, np.float32))
    a = a / max(float(a.max()), MIN_MAP_PEAK)
    return (2.0 * a - 1.0).astype(np.float32)[:, None]


def visual_input(obs: str, rgb=None, part_mask=None, affordance=None, dinov2=None, robot_mask=None,
                 valid=None) -> np.ndarray:
    """The per-camera visual array the model takes for observation type `obs` (see the module docstring);
    ``affordance`` also needs the step's `robot_mask` and workspace mask `valid`."""
    if obs == "rgb":
        return np.moveaxis(rgb.astype(np.float32) / 127.5 - 1.0, -1, 1)
    if obs == "oracle":
        return (2.0 * np.asarray(part_mask, np.float32) - 1.0)[:, None]
    if obs == "affordance":
        return affordance_channel(affordance, robot_mask, valid)
    if obs == "dinov2":
        return np.asarray(dinov2, np.float32)
    raise errors.ConfigError(f"unknown observation {obs!r}")


class ObservationEncoder:
    """Turns an environment observation into the model's inputs (a batch of one), for rollouts."""

    def __init__(self, obs: str, camera_names: list[str], low, high, model=None):
        if obs in ("affordance", "dinov2") and model is None:
            raise errors.ConfigError(f"the {obs} observation needs a uad-lite model (bundle)")
        self.obs, self.cameras, self.low, self.high = obs, list(camera_names), low, high
        self.backbone = BackboneViews(model) if model is not None else None

    def __call__(self, observation: dict) -> dict[str, np.ndarray]:
        cams = observation["cameras"]
        rgb = np.stack([cams[c]["rgb"] for c in self.cameras])
        depth = np.stack([cams[c]["depth"] for c in self.cameras])
        xyz = np.stack([cams[c]["xyz"] for c in self.cameras])
        geom, valid = geometry_channels(depth, xyz, self.low, self.high)
        extra = {}
        if self.obs == "oracle":
            extra["part_mask"] = np.stack([cams[c]["part_mask"] for c in self.cameras]).astype(bool)
        elif self.obs in ("affordance", "dinov2"):
            extra[self.obs] = self.backbone(rgb, observation["instruction"])[self.obs]
        if self.obs == "affordance":
            if "robot_mask" not in cams[self.cameras[0]]:
                raise errors.ConfigError("the affordance observation needs the robot's pixels: make the environment "
                                         "with robot_masks=True")
            extra.update(robot_mask=np.stack([cams[c]["robot_mask"] for c in self.cameras]).astype(bool), valid=valid)
        return {"visual": visual_input(self.obs, rgb=rgb, **extra)[None], "geom": geom[None], "valid": valid[None],
                "proprio": proprio_features(observation["proprio"], self.low, self.high)[None],
                "step": np.array([int(observation["step"])])}
