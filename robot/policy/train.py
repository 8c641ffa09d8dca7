"""Imitation training of a `KeyframePolicy` on a task's demonstrations: seeded, resumable, checkpointed.

The checkpoint (``$UAD_LITE_HOME/robot/policies/<task>-<obs>.pt`` unless another path is given) is rewritten
atomically every `TrainConfig.checkpoint_every` steps with the optimiser, the schedule and every random state,
so a killed run continues where it stopped and ends with the same weights as an uninterrupted one.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ... import errors
from ..cameras import mirror_order
from . import check_observation, default_checkpoint, default_demos_dir
from .data import EULER
from .observations import CAMERA_SIZE, OBSERVATION_VERSIONS, bundle_fingerprint, bundle_summary


@dataclass
class TrainConfig:
    """Optimisation settings (saved with the checkpoint)."""

    steps: int = 1500
    batch_size: int = 8
    lr: float = 5e-4
    weight_decay: float = 1e-4
    warmup: int = 100
    crop_pad: int = 8          # random crop: pad each view by this many pixels, crop back at a random offset
    shift_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # random 3-D shift of the scene and keyframe (off)
    scale: float = 0.0         # random scaling of the scene and keyframe by up to this share, about the table (off)
    mirror: float = 0.0        # share of samples mirrored in the plane y = 0 (off; needs mirror-symmetric cameras)
    seed: int = 0
    checkpoint_every: int = 100
    demos: int = 10            # demonstrations recorded when the demos folder is empty
    threads: int = 1          # one torch thread: on two shared cores, two threads ran up to 5x slower


def load_checkpoint(path: Path) -> dict:
    """A policy checkpoint (a `uad_lite.nn.statefile`: no pickle, no code run from the file)."""
    from ...nn.statefile import load_state

    path = Path(path)
    if not path.is_file():
        raise errors.ConfigError(f"no policy checkpoint at {path} (train it with `uad-lite robot train`)")
    try:
        return load_state(path)
    except errors.WeightsError as e:
        raise errors.ConfigError(f"unreadable policy checkpoint: {e}") from None


def check_observation_version(state: dict, path: Path) -> None:
    """Refuse a checkpoint trained on another version of its observation (see `OBSERVATION_VERSIONS`)."""
    obs, trained = state["obs"], state.get("obs_version", 1)
    if trained != OBSERVATION_VERSIONS[obs]:
        raise errors.ConfigError(f"{path} was trained on version {trained} of the {obs} observation; this uad-lite "
                                 f"makes version {OBSERVATION_VERSIONS[obs]}: delete it and train again")


def random_crop(visual, geom, valid, pad: int, generator):
    """Shift every view by a random offset in [-pad, pad] pixels (pad, then crop back; what is shifted in is
    empty: visual -1, depth 0, no valid points). Pixel coordinates are added after this, in the model."""
    import torch
    import torch.nn.functional as F

    if pad <= 0:
        return visual, geom, valid
    b, v, _, h, w = geom.shape
    vis = F.pad(visual.flatten(0, 1), (pad,) * 4, value=-1.0)
    geo = F.pad(geom.flatten(0, 1), (pad,) * 4, value=0.0)
    val = F.pad(valid.flatten(0, 1)[:, None].float(), (pad,) * 4, value=0.0)
    offsets = torch.randint(0, 2 * pad + 1, (b * v, 2), generator=generator).tolist()
    crop = lambda x: torch.stack([x[i, :, dy:dy + h, dx:dx + w] for i, (dy, dx) in enumerate(offsets)])  # noqa: E731
    return (crop(vis).unflatten(0, (b, v)), crop(geo).unflatten(0, (b, v)),
            crop(val)[:, 0].bool().unflatten(0, (b, v)))


def random_mirror(visual, geom, valid, proprio, target_pos, target_rot, share: float, order, generator):
    """Mirror a random `share` of the samples in the plane y = 0 (the workspace box is symmetric about it): each
    view is replaced by its mirror camera's view (`order`, from `cameras.mirror_order`) flipped left-right, and
    world y, the TCP pose and the target keyframe are mirrored with it. A demonstration of a door hinged on the
    left becomes one of a door hinged on the right; the gripper is symmetric about its fingers' plane, so the
    mirrored grasp is a grasp."""
    import torch

    if share <= 0:  # off: no draw, the random stream stays as without the option
        return visual, geom, valid, proprio, target_pos, target_rot
    flip = torch.rand(len(target_pos), generator=generator) < share

    def mirrored(x, negate=()):
        m = x[flip][:, order].flip(-1)
        for c in negate:
            m[:, :, c] = -m[:, :, c]
        out = x.clone()
        out[flip] = m
        return out

    visual, geom, valid = mirrored(visual), mirrored(geom, negate=(2,)), mirrored(valid)
    # Rotation R -> M R M with M = diag(1, -1, 1): the rotation matrix's columns (x, -y, z) * (1, -1, 1), the
    # position's y, and the Euler angles about x and z change sign (M R_x(a) M = R_x(-a), R_y kept).
    sign = lambda values: torch.tensor(values, dtype=torch.float32)  # noqa: E731
    proprio, target_pos, target_rot = proprio.clone(), target_pos.clone(), target_rot.clone()
    proprio[flip, :9] *= sign([1, -1, 1, 1, -1, 1, -1, 1, -1])
    target_pos[flip] *= sign([1, -1, 1])
    target_rot[flip] *= sign([1 if axis == "y" else -1 for axis in EULER])
    return visual, geom, valid, proprio, target_pos, target_rot


def random_shift(geom, proprio, target_pos, shift_m, low, high, generator):
    """Move the whole scene by one random vector per sample, up to `shift_m` metres along each axis: the world
    xyz channels, the TCP position and the target keyframe alike (as RVT augments its point clouds). Depth and
    the images stay, so only positions relative to what is seen predict the keyframe, not where in the
    workspace it lies (a grasp height learnt from one marker's top would otherwise be memorised absolutely)."""
    import torch

    bound = torch.tensor(shift_m, dtype=torch.float32)
    if not bool((bound > 0).any()):  # off: no draw, the random stream stays as without the option
        return geom, proprio, target_pos
    delta = (2 * torch.rand(len(target_pos), 3, generator=generator) - 1) * bound
    per_metre = 2.0 / (torch.as_tensor(high, dtype=torch.float32) - torch.as_tensor(low, dtype=torch.float32))
    geom = geom.clone()
    geom[:, :, 1:4] += (delta * per_metre)[:, None, :, None, None]
    proprio = proprio.clone()
    proprio[:, :3] += delta * per_metre
    return geom, proprio, target_pos + delta


def random_scale(geom, valid, proprio, target_pos, scale, low, high, generator):
    """Scale the whole scene by one random factor per sample, log-uniform in [1 / (1 + scale), 1 + scale], about
    the point of the table (z = 0) under the target keyframe: the valid pixels' world xyz, the TCP position and
    the target alike, so that a bigger object is grasped proportionally higher (a grasp height learnt from one
    marker's thickness would otherwise be memorised absolutely). Depth and the images stay, as in
    `random_shift`; scaled points are clipped to the workspace box as observed points are."""
    import torch

    if scale <= 0:  # off: no draw, the random stream stays as without the option
        return geom, proprio, target_pos
    b = len(target_pos)
    factor = torch.exp((2 * torch.rand(b, generator=generator) - 1) * math.log1p(scale))
    low, high = torch.as_tensor(low, dtype=torch.float32), torch.as_tensor(high, dtype=torch.float32)
    centre = torch.cat([target_pos[:, :2], torch.zeros(b, 1)], dim=1)
    span = high - low

    def scaled(normalised, centre, factor):  # workspace-normalised xyz (last axis) -> scaled, normalised, clipped
        metres = low + (normalised + 1) / 2 * span
        return (2 * (centre + factor * (metres - centre) - low) / span - 1).clamp(-1, 1)

    geom = geom.clone()
    xyz = geom[:, :, 1:4].permute(0, 1, 3, 4, 2)  # (b, v, h, w, 3)
    xyz = torch.where(valid[..., None], scaled(xyz, centre.view(b, 1, 1, 1, 3), factor.view(b, 1, 1, 1, 1)), xyz)
    geom[:, :, 1:4] = xyz.permute(0, 1, 4, 2, 3)
    proprio = proprio.clone()
    proprio[:, :3] = scaled(proprio[:, :3], centre, factor[:, None])
    return geom, proprio, centre + factor[:, None] * (target_pos - centre)


def _result_settings(config: dict) -> dict:
    """The settings that change the trained weights (not the thread count or checkpoint interval); a checkpoint
    from before `TrainConfig.shift_m`, `scale` or `mirror` existed was trained without them."""
    config = {"shift_m": (0.0, 0.0, 0.0), "scale": 0.0, "mirror": 0.0, **config}
    config["shift_m"] = tuple(float(v) for v in config["shift_m"])
    return {k: v for k, v in config.items() if k not in ("threads", "checkpoint_every")}


def _lr_factor(step: int, config: TrainConfig) -> float:
    if step < config.warmup:
        return (step + 1) / config.warmup
    progress = (step - config.warmup) / max(1, config.steps - config.warmup)
    return 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))


def train_policy(task: str, obs: str, demos_dir: Path | None = None, checkpoint: Path | None = None,
                 bundle=None, config: TrainConfig | None = None, progress: bool = True, model_config=None) -> dict:
    """Train (or finish training) the `obs` policy of `task`; returns a summary with the wall time.

    `demos_dir` defaults to ``$UAD_LITE_HOME/robot/demos/<task>`` (10 demonstrations are recorded there at
    128 x 128 if it has none, balanced over the task's arrangements: `record_demos`), `checkpoint` to
    ``policies/<task>-<obs>.pt`` (``-seed<N>`` added for training seed N > 0); `bundle` is the uad-lite bundle for the affordance and dinov2 observations
    (default: the default bundle); `model_config` overrides `PolicyConfig` fields (e.g. a tiny model in tests).
    """
    import torch

    from ...nn.statefile import save_state
    from .. import TASKS
    from ..demos import record_demos
    from ..tasks import get_task
    from .data import demos_digest, load_demos
    from .model import KeyframePolicy, PolicyConfig, policy_loss

    if task not in TASKS:
        raise errors.ConfigError(f"unknown task {task!r}; choose from {', '.join(TASKS)}")
    check_observation(obs)
    config = config or TrainConfig()
    if config.steps < 1 or config.batch_size < 1:
        raise errors.ConfigError(f"steps and batch size must be at least 1, got {config.steps}, {config.batch_size}")
    if not 0.0 <= config.mirror <= 1.0:
        raise errors.ConfigError(f"mirror must be a share in [0, 1], got {config.mirror}")
    if (model_config or {}).get("height_votes") and config.shift_m[2] > 0:
        raise errors.ConfigError("height votes are multiples of heights above the table; a vertical shift moves "
                                 "the table: use a shift of 0 in z with them")
    task_def = get_task(task)
    low, high = task_def.workspace.low, task_def.workspace.high
    camera_names = [c.name for c in task_def.cameras]
    mirror = mirror_order(task_def.cameras, camera_names) if config.mirror > 0 else None
    if config.mirror > 0 and (mirror is None or not math.isclose(low[1], -high[1])):
        raise errors.ConfigError(f"{task}'s cameras and workspace are not mirror images of themselves in the plane "
                                 f"y = 0, so its demonstrations cannot be mirrored")
    demos_dir = Path(demos_dir) if demos_dir is not None else default_demos_dir(task)
    checkpoint = Path(checkpoint) if checkpoint is not None else default_checkpoint(task, obs, config.seed)
    torch.set_num_threads(config.threads)

    state = load_checkpoint(checkpoint) if checkpoint.exists() else None
    if state is not None and _result_settings(state["train_config"]) != _result_settings(asdict(config)):
        raise errors.ConfigError(f"{checkpoint} was trained with other settings ({state['train_config']}); "
                                 f"delete it or give another --checkpoint")
    if state is not None:
        check_observation_version(state, checkpoint)
    digest = demos_digest(demos_dir) if any(demos_dir.glob("episode_*.npz")) else None
    if state is not None and digest is not None and state.get("demos_digest") not in (None, digest):
        raise errors.ConfigError(f"{checkpoint} was trained on other demonstrations than those in {demos_dir} now "
                                 f"(recorded again?); delete it or give another --checkpoint")
    if state is not None and state["complete"]:
        return summary(state, checkpoint)

    if digest is None:
        record_demos(task, demos_dir, config.demos, camera_size=CAMERA_SIZE, progress=progress, balanced=True)
        digest = demos_digest(demos_dir)
    uad_model = None
    if obs in ("affordance", "dinov2"):
        import uad_lite

        uad_model = uad_lite.load(bundle, num_threads=config.threads)
        if state is not None and state["bundle"]["fingerprint"] != bundle_fingerprint(uad_model.bundle, obs):
            raise errors.ConfigError(f"{checkpoint} was started with another bundle ({state['bundle']['name']}); "
                                     f"delete it or pass that bundle")
    t_data = time.perf_counter()
    data = load_demos(demos_dir, obs, low, high, model=uad_model, progress=progress,
                      robot_votes=(model_config or {}).get("robot_votes", True))
    data_s = time.perf_counter() - t_data
    if mirror is not None and data.cameras != camera_names:
        raise errors.DatasetError(f"the demonstrations in {demos_dir} have cameras {data.cameras}, {task} has "
                                  f"{camera_names}: they cannot be mirrored")

    torch.manual_seed(config.seed)
    cfg = PolicyConfig(obs=obs, views=len(data.cameras), low=tuple(low), high=tuple(high),
                       max_steps=task_def.max_keyframes + 1, image_size=tuple(data.geom.shape[-2:]),
                       **({"feature_dim": data.visual.shape[2]} if obs == "dinov2" else {}), **(model_config or {}))
    if state is not None and PolicyConfig.from_dict(state["model_config"]) != cfg:
        raise errors.ConfigError(f"{checkpoint} was started with another model ({state['model_config']}); "
                                 f"delete it or give another --checkpoint")
    policy = KeyframePolicy(cfg)
    if obs == "dinov2":
        f = torch.from_numpy(data.visual.astype(np.float32)).transpose(0, 2).flatten(1)  # (C, everything else)
        policy.set_feature_stats(f.mean(1), f.std(1))
    optim = torch.optim.AdamW(policy.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(optim, lambda s: _lr_factor(s, config))
    rng = np.random.default_rng(config.seed)
    augment_rng = torch.Generator().manual_seed(config.seed)  # random crops, shifts and scales
    start, history, wall = 0, [], 0.0
    if state is not None:
        policy.load_state_dict(state["model"])
        optim.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        rng.bit_generator.state = state["numpy_rng"]
        augment_rng.set_state(state["augment_rng" if "augment_rng" in state else "crop_rng"])  # the older name
        torch.set_rng_state(state["torch_rng"])
        start, history, wall = state["step"], state["history"], state["wall_s"]

    tensors = {k: torch.from_numpy(getattr(data, k)) for k in ("visual", "geom", "valid", "proprio", "step",
                                                               "target_pos", "target_rot", "target_grip")}
    meta = {"task": task, "obs": obs, "obs_version": OBSERVATION_VERSIONS[obs], "cameras": data.cameras,
            "samples": len(data), "episodes": sorted({int(e) for e in data.episode}), "demos_dir": str(demos_dir),
            "demos_digest": digest,
            "bundle": bundle_summary(uad_model.bundle, obs) if uad_model else None,
            "feature_s": round(data_s, 1)}

    def snapshot(step: int, complete: bool) -> dict:
        return {**meta, "model_config": cfg.to_dict(), "train_config": asdict(config), "model": policy.state_dict(),
                "optimizer": optim.state_dict(), "scheduler": sched.state_dict(), "numpy_rng": rng.bit_generator.state,
                "augment_rng": augment_rng.get_state(), "torch_rng": torch.get_rng_state(), "step": step,
                "complete": complete, "history": history, "wall_s": wall}

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.steps, initial=start, desc=f"train {task}-{obs}", unit="step")
    policy.train()
    window: list[dict] = []
    t0 = time.perf_counter()
    for step in range(start, config.steps):
        idx = torch.from_numpy(rng.integers(0, len(data), config.batch_size))
        b = {k: v[idx] for k, v in tensors.items()}
        visual, geom, valid, proprio, target, target_rot = random_mirror(
            policy.visual(b["visual"]), b["geom"], b["valid"], b["proprio"], b["target_pos"], b["target_rot"],
            config.mirror, mirror, augment_rng)
        visual, geom, valid = random_crop(visual, geom, valid, config.crop_pad, augment_rng)
        geom, proprio, target = random_shift(geom, proprio, target, config.shift_m, low, high, augment_rng)
        geom, proprio, target = random_scale(geom, valid, proprio, target, config.scale, low, high, augment_rng)
        out = policy(visual, geom, valid, proprio, b["step"])
        losses = policy_loss(out, target, target_rot, b["target_grip"])
        optim.zero_grad(set_to_none=True)
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
        optim.step()
        sched.step()
        window.append({k: float(v.detach()) for k, v in losses.items()})
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{window[-1]['loss']:.2f}", pos_cm=f"{window[-1]['pos_cm']:.2f}")
        done = step + 1
        if done % config.checkpoint_every == 0 or done == config.steps:
            history.append({"step": done, **{k: round(float(np.mean([w[k] for w in window])), 4) for k in window[0]}})
            window = []
            wall += time.perf_counter() - t0
            t0 = time.perf_counter()
            save_state(checkpoint, snapshot(done, done == config.steps))
    if bar is not None:
        bar.close()
    return summary(load_checkpoint(checkpoint), checkpoint)


def summary(state: dict, path: Path) -> dict:
    """What a checkpoint says about its training run."""
    last = state["history"][-1] if state["history"] else {}
    return {"task": state["task"], "obs": state["obs"], "checkpoint": str(path), "complete": state["complete"],
            "step": state["step"], "steps": state["train_config"]["steps"], "samples": state["samples"],
            "episodes": len(state["episodes"]), "train_wall_s": round(state["wall_s"], 1),
            "feature_s": state.get("feature_s"), "bundle": (state["bundle"] or {}).get("name"), "final": last}
