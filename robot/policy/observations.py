"""What the policy sees: per camera a visual representation plus depth, world xyz and (in the model) pixel
coordinates, and a proprioception vector; normalised as the paper's appendix says.

The visual representation is the policy's *observation kind* (`ObservationKind`, ``--obs``; every kind is in
`OBSERVATION_KINDS`), each in (-1, 1):

- ``affordance``: the uad-lite affordance map of the current step's instruction, computed per object (below),
  with the robot's own pixels and the points outside the workspace box cleared, scaled so that its maximum over
  the views is 1, then ``2 a - 1`` (the model was never trained on robot arms, which it often lights up, and its
  raw maps are low in absolute terms);
- ``rgb``: the camera image, ``rgb / 127.5 - 1``;
- ``dinov2``: the bundle backbone's patch features; the model standardises them, reduces them to 3 channels
  with a learned 1x1 convolution, upsamples them to the image and squashes them with tanh;
- ``oracle``: the ground-truth mask of the step's part, ``2 m - 1`` (an upper bound);
- ``geometry``: no visual channel at all (a control: what depth, xyz and proprioception alone achieve).

Geometry, per pixel: depth in units of `DEPTH_SCALE_M`, set to 0 where the point lies outside the workspace
box (or nothing was hit); world xyz clipped to the workspace box and mapped to (-1, 1). Pixels inside the box
are the policy's candidate points for the translation (see `model`).

Per-object maps: in the policy's 128 x 128 cameras an object spans a few pixels, one or two DINOv2 patches of the
whole frame, while the affordance head was trained on objects whose longest side fills 30-90 % of the image; on
the whole frame it lights up the wrong object (a pot plant for "body of the can"). So the map is computed on a
crop around each object instead: the pixels that lie inside the workspace box (above the table) and are not the
robot's, split into objects where their 3-D points jump (`object_boxes`), each cut as a square in which the
object's longest side fills `CROP_FILL`, resized to `CROP_SIZE` pixels, and pasted back (the maximum where crops
overlap). No object identity is used: the objects come from depth alone.

Each kind has a version number of what it shows the policy (`ObservationKind.version`; the affordance maps: 1
raw, 2 robot and out-of-workspace pixels cleared and scaled per step, 3 computed per object crop); checkpoints
record it, so a policy trained on an older version is refused rather than fed inputs it never saw.
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass
from typing import Callable

import numpy as np
from PIL import Image
from scipy import ndimage
from scipy.spatial.transform import Rotation

from ... import errors

CAMERA_SIZE = (128, 128)  # (H, W) of the policy's cameras
DEPTH_SCALE_M = 2.0
MIN_MAP_PEAK = 1e-3  # the affordance maps' scale floor: an empty map stays empty
CROP_FILL = 0.5  # an object's longest side fills half of its crop
CROP_SIZE = 112  # pixels a crop is resized to (the model's preprocessing then doubles it: 16 x 16 patches)
MIN_OBJECT_PIXELS = 6  # smaller blobs (specks of a mostly hidden object) get no crop
JOIN_M = 0.02  # neighbouring pixels whose points are closer than this belong to the same object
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


def bundle_fingerprint(bundle, backbone_only: bool = False) -> str:
    """Short hash of what a policy reads from a bundle: every file (their sha256s in the manifest), or with
    `backbone_only` the backbone and preprocessing alone (a new head leaves those policies valid)."""
    m = bundle.manifest
    files = m["files"]
    if backbone_only:
        files = {k: v for k, v in files.items() if k in (m["backbone"]["file"], m["backbone"]["pos_embed"])}
    return hashlib.sha256(json.dumps([files, m["preprocess"]], sort_keys=True).encode()).hexdigest()[:12]


def bundle_summary(bundle, backbone_only: bool = False) -> dict:
    """``{"name", "path", "fingerprint"}`` of a bundle, as checkpoints and reports record it."""
    return {"name": bundle.name, "path": str(bundle.path), "fingerprint": bundle_fingerprint(bundle, backbone_only)}


def object_boxes(objects: np.ndarray, points: np.ndarray) -> list[tuple[int, int, int]]:
    """Square crops ``(top, left, side)`` around each object in one image, each with the object's longest side
    filling `CROP_FILL` of it (boxes may reach past the image).

    An object is a connected set of `objects` pixels (H x W bool) in which neighbouring pixels (8-connected) have
    world `points` (H x W x 3, metres) within `JOIN_M` of each other, so a bottle in front of a plant is two
    objects; sets under `MIN_OBJECT_PIXELS` pixels get no crop.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    objects = np.asarray(objects, bool)
    h, w = objects.shape
    index = np.arange(h * w).reshape(h, w)
    src, dst = [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = (slice(0, h - dy), slice(max(0, -dx), w - max(0, dx)))
        b = (slice(dy, h), slice(max(0, dx), w - max(0, -dx)))
        join = objects[a] & objects[b] & (np.linalg.norm(points[a] - points[b], axis=-1) < JOIN_M)
        src.append(index[a][join])
        dst.append(index[b][join])
    src, dst = np.concatenate(src), np.concatenate(dst)
    graph = coo_matrix((np.ones(len(src), bool), (src, dst)), shape=(h * w, h * w))
    labels = connected_components(graph, directed=False)[1].reshape(h, w) + 1
    labels[~objects] = 0
    boxes = []
    for i in np.unique(labels[objects]):
        rows, cols = np.nonzero(labels == i)
        if len(rows) < MIN_OBJECT_PIXELS:
            continue
        y0, y1, x0, x1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        side = int(np.ceil(max(y1 - y0, x1 - x0) / CROP_FILL))
        boxes.append((int(y0 + y1 - side) // 2, int(x0 + x1 - side) // 2, side))
    return boxes


class BackboneViews:
    """Per-object affordance maps and whole-frame DINOv2 features of camera images from one uad-lite model."""

    def __init__(self, model):
        # The affordance observation is the head's own map. A bundle's calibration (a rescaling of the logits into
        # probabilities for users) would change what a policy sees without changing the bundle's fingerprint, so
        # the maps here are computed without it (a shallow copy: the graphs and caches stay shared).
        if getattr(model, "calibration", None) is not None:
            from ...calibration import Calibration

            model = copy.copy(model)
            model.calibration = Calibration()
        self.model = model

    def affordance(self, rgb: np.ndarray, objects: np.ndarray, points: np.ndarray, instruction: str) -> np.ndarray:
        """`rgb` (V, H, W, 3) uint8, `objects` (V, H, W) bool, `points` (V, H, W, 3) world metres -> (V, H, W)
        float32 maps in [0, 1], computed per object crop (see `object_boxes`); 0 away from every crop."""
        from ...text import check_instruction

        check_instruction(instruction)  # refused before any crop is made
        out = np.zeros(rgb.shape[:3], np.float32)
        for v, (image, mask) in enumerate(zip(rgb, objects)):
            boxes = object_boxes(mask, points[v])
            if not boxes:
                continue
            pad = max(side for _, _, side in boxes)
            padded = np.pad(image, ((pad, pad), (pad, pad), (0, 0)), mode="edge")
            h, w = mask.shape
            for top, left, side in boxes:
                crop = padded[top + pad:top + pad + side, left + pad:left + pad + side]
                crop = np.asarray(Image.fromarray(crop).resize((CROP_SIZE, CROP_SIZE), Image.BICUBIC))
                m = self.model.affordance(crop).query(instruction).array
                m = np.asarray(Image.fromarray(m).resize((side, side), Image.BILINEAR))
                y0, x0, y1, x1 = max(top, 0), max(left, 0), min(top + side, h), min(left + side, w)
                region = out[v, y0:y1, x0:x1]
                np.maximum(region, m[y0 - top:y1 - top, x0 - left:x1 - left], out=region)
        return out

    def dinov2(self, rgb: np.ndarray) -> np.ndarray:
        """`rgb` (V, H, W, 3) uint8 -> (V, C, r, c) float32 patch features of each whole frame."""
        return np.stack([self.model.features(image).features[0] for image in rgb]).astype(np.float32)


def robot_margin(robot_mask: np.ndarray) -> np.ndarray:
    """(..., H, W) robot pixels grown by one pixel in each image: the rim of the arm renders with depth that lands
    in the workspace box but is not in the segmentation."""
    robot_mask = np.asarray(robot_mask, bool)
    structure = np.ones((1,) * (robot_mask.ndim - 2) + (3, 3), bool)
    return ndimage.binary_dilation(robot_mask, structure=structure)


def object_mask(valid: np.ndarray, robot_mask: np.ndarray) -> np.ndarray:
    """The pixels the per-object maps are computed around: inside the workspace box, off the robot (and its rim)."""
    return np.asarray(valid, bool) & ~robot_margin(robot_mask)


def affordance_channel(affordance: np.ndarray, robot_mask: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(V, H, W) maps in [0, 1] of one step -> (V, 1, H, W) in (-1, 1): robot pixels (`robot_mask`, with its rim)
    and pixels outside the workspace (not `valid`) cleared, scaled to a maximum of 1 over the views."""
    a = np.where(~object_mask(valid, robot_mask), 0.0, np.asarray(affordance, np.float32))
    a = a / max(float(a.max()), MIN_MAP_PEAK)
    return (2.0 * a - 1.0).astype(np.float32)[:, None]


def camera_arrays(observation: dict, cameras: list[str], low, high) -> tuple:
    """An environment observation's `cameras`, stacked: rgb (V, H, W, 3), xyz (V, H, W, 3), the geometry channels
    and workspace mask of `geometry_channels`, and the robot mask (V, H, W) bool, None unless rendered."""
    cams = [observation["cameras"][c] for c in cameras]
    rgb, depth, xyz = (np.stack([c[k] for c in cams]) for k in ("rgb", "depth", "xyz"))
    geom, valid = geometry_channels(depth, xyz, low, high)
    robot = np.stack([c["robot_mask"] for c in cams]).astype(bool) if "robot_mask" in cams[0] else None
    return rgb, xyz, geom, valid, robot


@dataclass(frozen=True)
class Frame:
    """One keyframe as the observation kinds read it, every camera stacked (V views of H x W pixels)."""

    rgb: np.ndarray                        # (V, H, W, 3) uint8
    valid: np.ndarray                      # (V, H, W) bool: the point lies inside the workspace box
    points: np.ndarray                     # (V, H, W, 3) world metres (0: nothing was hit)
    instruction: str                       # the current step's
    robot_mask: np.ndarray | None = None   # (V, H, W) bool, where rendered
    part_mask: np.ndarray | None = None    # (V, H, W) bool: the current step's part, where rendered


@dataclass(frozen=True)
class ObservationKind:
    """What a policy sees of the scene besides geometry and proprioception (``--obs``)."""

    name: str
    channels: int                 # visual channels per pixel that the policy's stem sees
    version: int                  # of what it shows the policy: a checkpoint from another version is refused
    encode: Callable              # (Frame, computed) -> (V, C, h, w) visual input: in (-1, 1), or raw features
    compute: Callable | None = None   # (BackboneViews, Frame) -> what it needs of a uad-lite model; None: nothing
    backbone_only: bool = False   # reads only the bundle's backbone (its policies survive a new head)
    reduced: bool = False         # raw backbone features, standardised and reduced to `channels` by the policy
    needs_robot_mask: bool = False
    needs_part_mask: bool = False
    sample_dtype: type = np.float32   # how training keeps its inputs (float16 for the 384 features per patch)

    @property
    def needs_model(self) -> bool:
        return self.compute is not None


def _encode_affordance(frame: Frame, maps: np.ndarray) -> np.ndarray:
    return affordance_channel(maps, frame.robot_mask, frame.valid)


def _encode_rgb(frame: Frame, _) -> np.ndarray:
    return np.moveaxis(frame.rgb.astype(np.float32) / 127.5 - 1.0, -1, 1)


def _encode_features(frame: Frame, features: np.ndarray) -> np.ndarray:
    return np.asarray(features, np.float32)


def _encode_part(frame: Frame, _) -> np.ndarray:
    return (2.0 * np.asarray(frame.part_mask, np.float32) - 1.0)[:, None]


def _encode_nothing(frame: Frame, _) -> np.ndarray:
    return np.zeros((frame.valid.shape[0], 0, *frame.valid.shape[1:]), np.float32)


def _affordance_maps(views: BackboneViews, frame: Frame) -> np.ndarray:
    return views.affordance(frame.rgb, object_mask(frame.valid, frame.robot_mask), frame.points, frame.instruction)


def _backbone_features(views: BackboneViews, frame: Frame) -> np.ndarray:
    return views.dinov2(frame.rgb)


OBSERVATION_KINDS = {kind.name: kind for kind in (
    ObservationKind("affordance", 1, 3, _encode_affordance, _affordance_maps, needs_robot_mask=True),
    ObservationKind("rgb", 3, 1, _encode_rgb),
    ObservationKind("dinov2", 3, 1, _encode_features, _backbone_features, backbone_only=True, reduced=True,
                    sample_dtype=np.float16),
    ObservationKind("oracle", 1, 1, _encode_part, needs_part_mask=True),
    ObservationKind("geometry", 0, 1, _encode_nothing),
)}


def observation_kind(kind: str | ObservationKind) -> ObservationKind:
    """The `ObservationKind` of a name (ConfigError for an unknown one)."""
    if isinstance(kind, ObservationKind):
        return kind
    if kind not in OBSERVATION_KINDS:
        raise errors.ConfigError(f"unknown observation {kind!r}; choose from {', '.join(OBSERVATION_KINDS)}")
    return OBSERVATION_KINDS[kind]


def needs_robot_mask(kind: ObservationKind, robot_votes: bool) -> bool:
    """Whether a policy needs the robot's pixels: the affordance maps clear them, and without robot votes they are
    left out of the vote."""
    return kind.needs_robot_mask or not robot_votes


class ObservationEncoder:
    """Turns an environment observation into the model's inputs (a batch of one), for rollouts."""

    def __init__(self, kind: str | ObservationKind, camera_names: list[str], low, high, model=None,
                 robot_votes: bool = True):
        kind = observation_kind(kind)
        if kind.needs_model and model is None:
            raise errors.ConfigError(f"the {kind.name} observation needs a uad-lite model (bundle)")
        self.kind, self.cameras, self.low, self.high = kind, list(camera_names), low, high
        self.robot_votes = robot_votes
        self.backbone = BackboneViews(model) if model is not None else None

    def __call__(self, observation: dict) -> dict[str, np.ndarray]:
        kind = self.kind
        rgb, xyz, geom, valid, robot = camera_arrays(observation, self.cameras, self.low, self.high)
        if robot is None and needs_robot_mask(kind, self.robot_votes):
            raise errors.ConfigError(f"the {kind.name} policy needs the robot's pixels: make the environment "
                                     "with robot_masks=True")
        part = np.stack([observation["cameras"][c]["part_mask"] for c in self.cameras]).astype(bool) \
            if kind.needs_part_mask else None
        frame = Frame(rgb, valid, xyz, observation["instruction"], robot_mask=robot, part_mask=part)
        computed = kind.compute(self.backbone, frame) if kind.needs_model else None
        votes = valid if self.robot_votes else object_mask(valid, robot)
        return {"visual": kind.encode(frame, computed)[None], "geom": geom[None], "valid": votes[None],
                "proprio": proprio_features(observation["proprio"], self.low, self.high)[None],
                "step": np.array([int(observation["step"])])}
