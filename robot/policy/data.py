"""Demonstrations as training samples, and the cache of their affordance maps and DINOv2 features.

A sample is one keyframe of one expert episode: the observation before it (encoded as in `observations`) and
the action the expert took (target position, its rotation relative to the current TCP rotation as Euler
angles, gripper command). Affordance maps and backbone features of every demo frame are computed once per
bundle and cached beside the other robot files (``features/<bundle name>-<fingerprint>/<task>/``), one
``.npz`` per episode written atomically, so training never runs the backbone.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ... import errors
from ...atomic import atomic_path
from ..cameras import depth_to_world
from ..demos import episode_arrangement
from . import robot_home
from .observations import CROP_FILL, CROP_SIZE, OBSERVATION_KINDS, BackboneViews, Frame, ObservationKind, \
    bundle_fingerprint, geometry_channels, needs_robot_mask, object_mask, observation_kind, proprio_features, \
    rotation_matrix

EULER = "yxz"  # for the demos' rotation changes the middle angle stays within 14 degrees: far from gimbal lock


@dataclass
class DemoSet:
    """All keyframes of a task's demonstrations, stacked (N samples, V cameras)."""

    visual: np.ndarray      # (N, V, Cv, h, w) float32 (dinov2: float16 features)
    geom: np.ndarray        # (N, V, 4, H, W) float32
    valid: np.ndarray       # (N, V, H, W) bool
    proprio: np.ndarray     # (N, 11) float32
    step: np.ndarray        # (N,) int64
    target_pos: np.ndarray  # (N, 3) float32 metres
    target_rot: np.ndarray  # (N, 3) float32 radians: Euler angles (EULER) of R_tcp^T R_target
    target_grip: np.ndarray  # (N,) float32
    episode: np.ndarray     # (N,) episode seed
    cameras: list[str]

    def __len__(self) -> int:
        return len(self.step)


def episode_files(demos_dir: Path) -> list[Path]:
    files = sorted(Path(demos_dir).glob("episode_*.npz"))
    if not files:
        raise errors.DatasetError(f"no demonstrations in {demos_dir} (record them with `uad-lite robot demos`)")
    return files


def demos_digest(demos_dir: Path) -> str:
    """Short hash of a demonstrations folder: every episode's name, seed, arrangement, proprioception and actions
    (what a policy learns from), so a checkpoint can tell that its demonstrations were recorded again."""
    h = hashlib.sha256()
    for f in episode_files(demos_dir):
        with np.load(f) as d:
            h.update(f.name.encode())
            h.update(repr((int(d["seed"]), episode_arrangement(d))).encode())
            for key in ("proprio", "action"):
                h.update(np.ascontiguousarray(d[key], np.float32).tobytes())
    return h.hexdigest()[:12]


def _episode_digest(rgb: np.ndarray, instructions: list[str], low, high) -> str:
    h = hashlib.sha256(np.ascontiguousarray(rgb).tobytes())
    h.update("\n".join(instructions).encode())
    h.update(repr((tuple(low), tuple(high), OBSERVATION_KINDS["affordance"].version, CROP_FILL, CROP_SIZE)).encode())
    return h.hexdigest()[:16]


def feature_cache_dir(bundle, task: str) -> Path:
    return robot_home() / "features" / f"{bundle.name}-{bundle_fingerprint(bundle)}" / task


def episode_geometry(d, low, high) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geometry channels (K, V, 4, H, W), workspace masks (K, V, H, W) and world points (K, V, H, W, 3; 0 where
    nothing was hit) of every frame of a demo file `d`."""
    depth, K, T = d["depth"], d["intrinsics"], d["extrinsics"]
    geoms, valids, points = [], [], []
    for k in range(len(depth)):
        xyz = np.stack([depth_to_world(depth[k, v], K[v], T[v]) for v in range(len(K))])
        geom, valid = geometry_channels(depth[k], xyz, low, high)
        geoms.append(geom)
        valids.append(valid)
        points.append(xyz.astype(np.float32))
    return np.stack(geoms), np.stack(valids), np.stack(points)


def _robot_mask(d, path: Path) -> np.ndarray:
    if "robot_mask" not in d:
        raise errors.DatasetError(f"{path} has no robot_mask (recorded by an older uad-lite): record the "
                                  "demonstrations again with `uad-lite robot demos`")
    return d["robot_mask"]


def episode_frames(d, path: Path, low, high, robot_mask: bool = True) -> tuple[list[Frame], np.ndarray]:
    """Every keyframe of a demo file `d` as a `Frame` (the robot's pixels only if `robot_mask`), and the geometry
    channels (K, V, 4, H, W)."""
    geoms, valids, points = episode_geometry(d, low, high)
    robot = _robot_mask(d, path) if robot_mask else [None] * len(geoms)
    frames = [Frame(rgb, valid, pts, str(text), robot_mask=r, part_mask=part)
              for rgb, valid, pts, text, r, part in zip(d["rgb"], valids, points, d["instruction"], robot,
                                                         d["part_mask"])]
    return frames, geoms


def model_kinds() -> list[ObservationKind]:
    """The observation kinds computed with a uad-lite model: what the feature cache holds."""
    return [kind for kind in OBSERVATION_KINDS.values() if kind.needs_model]


def cached_backbone_views(files: list[Path], model, cache_dir: Path, low, high, progress: bool = True) -> list[dict]:
    """Per episode, what each kind that needs the model computes for every keyframe (``affordance``: (K, V, H, W)
    per-object maps, ``dinov2``: (K, V, C, r, c) features; float16), computed once and cached.

    A cache file holds a digest of its episode's images and instructions, the workspace box and the map
    method, so re-recorded demonstrations or a new map method are recomputed.
    """
    views = BackboneViews(model)
    out = []
    it = files
    if progress:
        from tqdm import tqdm

        it = tqdm(files, desc="affordance maps and features of the demos", unit="episode")
    for f in it:
        with np.load(f) as d:
            digest = _episode_digest(d["rgb"], [str(s) for s in d["instruction"]], low, high)
            path = Path(cache_dir) / f.name
            if path.exists():
                with np.load(path) as c:
                    if str(c["digest"]) == digest:
                        out.append({kind.name: c[kind.name] for kind in model_kinds()})
                        continue
            frames, _ = episode_frames(d, f, low, high)
        entry = {kind.name: np.stack([kind.compute(views, frame) for frame in frames]).astype(np.float16)
                 for kind in model_kinds()}
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, **entry, digest=digest)
        out.append(entry)
    return out


def rotation_target(proprio: np.ndarray, action: np.ndarray) -> np.ndarray:
    """Euler angles (EULER, radians) of the keyframe's rotation relative to the current TCP rotation."""
    delta = rotation_matrix(proprio[3:7]).T @ Rotation.from_rotvec(action[3:6]).as_matrix()
    return Rotation.from_matrix(delta).as_euler(EULER).astype(np.float32)


def load_demos(demos_dir: Path, kind: str | ObservationKind, low, high, model=None, cache_dir: Path | None = None,
               progress: bool = True, robot_votes: bool = True) -> DemoSet:
    """Every keyframe of the episodes in `demos_dir` as samples for observation kind `kind`.

    `model` (a uad-lite `Model`) is needed for the kinds that compute with one (``affordance``, ``dinov2``);
    `cache_dir` is where their maps and features are cached (default: `feature_cache_dir`). Without
    `robot_votes`, `valid` (the pixels that vote) leaves out the robot's pixels (`PolicyConfig.robot_votes`).
    """
    kind = observation_kind(kind)
    files = episode_files(demos_dir)
    computed = None
    if kind.needs_model:
        if model is None:
            raise errors.ConfigError(f"the {kind.name} observation needs a uad-lite model (bundle)")
        computed = cached_backbone_views(files, model, cache_dir or feature_cache_dir(model.bundle, _task_of(files)),
                                         low, high, progress=progress)
    parts: dict[str, list] = {k: [] for k in ("visual", "geom", "valid", "proprio", "step", "target_pos",
                                              "target_rot", "target_grip", "episode")}
    cameras = None
    for i, f in enumerate(files):
        with np.load(f) as d:
            names = [str(c) for c in d["cameras"]]
            if cameras is None:
                cameras = names
            elif names != cameras:
                raise errors.DatasetError(f"{f} has cameras {names}, the other episodes {cameras}")
            frames, geoms = episode_frames(d, f, low, high, robot_mask=needs_robot_mask(kind, robot_votes))
            proprio, action, seed = d["proprio"], d["action"], int(d["seed"])
        for k, frame in enumerate(frames):
            vis = kind.encode(frame, computed[i][kind.name][k] if computed else None)
            parts["visual"].append(vis.astype(kind.sample_dtype))
            parts["geom"].append(geoms[k])
            parts["valid"].append(frame.valid if robot_votes else object_mask(frame.valid, frame.robot_mask))
            parts["proprio"].append(proprio_features(proprio[k], low, high))
            parts["step"].append(k)
            parts["target_pos"].append(action[k, :3].astype(np.float32))
            parts["target_rot"].append(rotation_target(proprio[k], action[k]))
            parts["target_grip"].append(np.float32(action[k, 6] >= 0.5))
            parts["episode"].append(seed)
    arrays = {k: np.stack(v) for k, v in parts.items()}
    arrays["step"] = arrays["step"].astype(np.int64)
    return DemoSet(**arrays, cameras=cameras)


def _task_of(files: list[Path]) -> str:
    with np.load(files[0]) as d:
        return str(d["task"]) if "task" in d else Path(files[0]).parent.name
