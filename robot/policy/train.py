"""Imitation training of a `KeyframePolicy` on a task's demonstrations: seeded, resumable, checkpointed.

The checkpoint (``$UAD_LITE_HOME/robot/policies/<task>-<kind>.pt`` unless another path is given) is rewritten
atomically every `TrainConfig.checkpoint_every` steps with the optimiser, the schedule and every random state,
so a killed run continues where it stopped and ends with the same weights as an uninterrupted one.

`RECIPES` names the settings a run can be trained with (``uad-lite robot train --recipe NAME``): every default
(`plain`) and the variants that docs/experiments/ reports on; `TASK_RECIPES` is the one each task's policies are
trained with by default and in the study.
"""

from __future__ import annotations

import math
import time
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from ... import errors
from ..cameras import mirror_order
from . import default_checkpoint, default_demos_dir
from .data import EULER
from .observations import CAMERA_SIZE, ObservationKind, bundle_fingerprint, bundle_summary, observation_kind


@dataclass
class TrainConfig:
    """Optimisation settings (saved with the checkpoint)."""

    steps: int = 1500
    batch_size: int = 8
    lr: float = 5e-4
    weight_decay: float = 1e-4
    warmup: int = 100
    crop_pad: int = 8          # random crop: pad each view by this many pixels, crop back at a random offset
    mirror: float = 0.0        # share of samples mirrored in the plane y = 0 (off; needs mirror-symmetric cameras)
    seed: int = 0
    checkpoint_every: int = 100
    demos: int = 10            # demonstrations recorded when the demos folder is empty
    threads: int = 1          # one torch thread: on two shared cores, two threads ran up to 5x slower


# Augmentations of earlier editions (a random 3-D shift and a random scaling of each sample's scene), off by
# default and dropped since: a checkpoint trained with one of them on cannot be resumed.
RETIRED_SETTINGS = {"shift_m": (0.0, 0.0, 0.0), "scale": 0.0}


@dataclass(frozen=True)
class Recipe:
    """Named training settings: `TrainConfig` fields and `PolicyConfig` fields that differ from the defaults."""

    about: str
    train: dict = field(default_factory=dict)
    model: dict = field(default_factory=dict)


VOTE_PRIOR = {"visual_votes": True, "robot_votes": False}  # a learned vote prior, only the scene's pixels voting
RECIPES = {
    "plain": Recipe("every default: 1500 steps, every pixel voting"),
    "mirror": Recipe("pour's two arrangements alike: half of the samples mirrored in the plane y = 0, a learned "
                     "vote prior from the visual channels, only the scene's pixels voting, 4000 steps",
                     train={"mirror": 0.5, "steps": 4000}, model=VOTE_PRIOR),
    "vote-prior": Recipe("insert's: a learned vote prior from the visual channels, only the scene's pixels voting, "
                         "3000 steps (at 1500 some training seeds have not converged)",
                         train={"steps": 3000}, model=VOTE_PRIOR),
    "height-votes": Recipe("insert's grasp height: each pixel votes for a multiple of its own height above the "
                           "table, only the scene's pixels voting",
                           model={"height_votes": True, "robot_votes": False}),
}
# Each task's recipe (`robot train` without --recipe, and the study): pour's policies see both of its arrangements
# only when half of their samples are mirrored; without the vote prior and twice the steps, one of insert's training
# seeds in three fits not even its demonstrations (docs/experiments/2026-robot-policy.md).
TASK_RECIPES = {"pour": "mirror", "open": "plain", "insert": "vote-prior"}


def recipe(name: str, **train) -> tuple[TrainConfig, dict]:
    """The `TrainConfig` of recipe `name` (with `train` fields on top, e.g. ``seed``, ``steps``) and its
    `PolicyConfig` overrides (the ``model_config`` of `train_policy`)."""
    if name not in RECIPES:
        raise errors.ConfigError(f"unknown recipe {name!r}; choose from {', '.join(RECIPES)}")
    r = RECIPES[name]
    return TrainConfig(**{**r.train, **train}), dict(r.model)


def recipe_of(train_config: dict, model_config: dict) -> str | None:
    """The recipe a checkpoint's settings (`train_config`, `model_config` as saved) are, its steps and seed aside
    (a pilot may shorten any recipe); None for settings no recipe has."""
    from .model import PolicyConfig

    defaults = {f.name: f.default for f in (*fields(TrainConfig), *fields(PolicyConfig)) if f.default is not MISSING}
    saved = {**defaults, **train_config, **model_config}
    keys = {k for r in RECIPES.values() for k in (*r.train, *r.model)} - {"steps"}
    for name, r in RECIPES.items():
        wanted = {**defaults, **r.train, **r.model}
        if all(saved[k] == wanted[k] for k in keys):
            return name
    return None


# What every policy checkpoint holds (`Trainer.snapshot`); a file without them is refused, not half read.
CHECKPOINT_KEYS = ("task", "obs", "complete", "step", "train_config", "model", "model_config", "history")


def load_checkpoint(path: Path) -> dict:
    """A policy checkpoint (a `uad_lite.nn.statefile`: no pickle, no code run from the file)."""
    from ...nn.statefile import load_state

    path = Path(path)
    if not path.is_file():
        raise errors.ConfigError(f"no policy checkpoint at {path} (train it with `uad-lite robot train`)")
    try:
        state = load_state(path)
    except errors.WeightsError as e:
        raise errors.ConfigError(f"unreadable policy checkpoint: {e}") from None
    missing = [k for k in CHECKPOINT_KEYS if k not in state]
    if missing or not isinstance(state["complete"], bool):
        raise errors.ConfigError(f"{path} is not a policy checkpoint (it lacks {', '.join(missing) or 'a true/false complete'})")
    return state


def weights_digest(model_state: dict) -> str:
    """A digest of a policy's weights: what an evaluation record names its policy by, on any machine."""
    import hashlib

    h = hashlib.sha256()
    for name in sorted(model_state):
        h.update(name.encode())
        h.update(model_state[name].detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def check_observation_version(state: dict, path: Path) -> None:
    """Refuse a checkpoint trained on another version of its observation kind (`ObservationKind.version`)."""
    kind, trained = observation_kind(state["obs"]), state.get("obs_version", 1)
    if trained != kind.version:
        raise errors.ConfigError(f"{path} was trained on version {trained} of the {kind.name} observation; this "
                                 f"uad-lite makes version {kind.version}: delete it and train again")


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


def _result_settings(config: dict, path: Path | None = None) -> dict:
    """The settings that change the trained weights (not the thread count or checkpoint interval). A checkpoint
    from before `TrainConfig.mirror` existed was trained without it; one trained with a retired augmentation
    (`RETIRED_SETTINGS`) on is refused, naming `path`."""
    config = {"mirror": 0.0, **config}
    for key, off in RETIRED_SETTINGS.items():
        value = config.pop(key, off)
        if np.any(np.asarray(value, float) != np.asarray(off, float)):
            raise errors.ConfigError(f"{path} was trained with {key}={value}, an augmentation this uad-lite no longer "
                                     "has: delete it or give another --checkpoint")
    return {k: v for k, v in config.items() if k not in ("threads", "checkpoint_every")}


def _lr_factor(step: int, config: TrainConfig) -> float:
    if step < config.warmup:
        return (step + 1) / config.warmup
    progress = (step - config.warmup) / max(1, config.steps - config.warmup)
    return 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))


def train_policy(task: str, kind: str | ObservationKind, demos_dir: Path | None = None,
                 checkpoint: Path | None = None, bundle=None, config: TrainConfig | None = None,
                 progress: bool = True, model_config=None) -> dict:
    """Train (or finish training) the policy of observation kind `kind` for `task`; returns a summary with the
    wall time.

    `demos_dir` defaults to ``$UAD_LITE_HOME/robot/demos/<task>`` (10 demonstrations are recorded there at
    128 x 128 if it has none, balanced over the task's arrangements: `record_demos`), `checkpoint` to
    ``policies/<task>-<kind>.pt`` (``-seed<N>`` added for training seed N > 0); `bundle` is the uad-lite bundle
    for the kinds that need one (default: the default bundle); `config` and `model_config` (`PolicyConfig`
    fields, e.g. a tiny model in tests) come from `recipe` or are given outright.
    """
    import torch

    from .data import load_demos

    kind = observation_kind(kind)
    config, model_config = config or TrainConfig(), dict(model_config or {})
    task_def, mirror = _check_settings(task, config, model_config)
    low, high = task_def.workspace.low, task_def.workspace.high
    demos_dir = Path(demos_dir) if demos_dir is not None else default_demos_dir(task)
    checkpoint = Path(checkpoint) if checkpoint is not None else default_checkpoint(task, kind.name, config.seed)
    torch.set_num_threads(config.threads)

    state, digest = _resume_state(checkpoint, config, demos_dir)
    if state is not None and state["complete"]:
        return summary(state, checkpoint)
    if digest is None:
        digest = _record_demos(task, demos_dir, config, progress)
    uad_model = _uad_model(kind, bundle, config.threads, state, checkpoint)
    t_data = time.perf_counter()
    data = load_demos(demos_dir, kind, low, high, model=uad_model, progress=progress,
                      robot_votes=model_config.get("robot_votes", True))
    data_s = time.perf_counter() - t_data
    if mirror is not None and data.cameras != mirror.names:
        raise errors.DatasetError(f"the demonstrations in {demos_dir} have cameras {data.cameras}, {task} has "
                                  f"{mirror.names}: they cannot be mirrored")

    run = _Run(_policy_config(kind, task_def, data, model_config, state, checkpoint), config, data, state)
    meta = {"task": task, "obs": kind.name, "obs_version": kind.version, "cameras": data.cameras,
            "samples": len(data), "episodes": sorted({int(e) for e in data.episode}), "demos_dir": str(demos_dir),
            "demos_digest": digest,
            "bundle": bundle_summary(uad_model.bundle, kind.backbone_only) if uad_model else None,
            "feature_s": round(data_s, 1)}
    run.fit(data, mirror.order if mirror else None, checkpoint, meta, f"{task}-{kind.name}", progress)
    return summary(load_checkpoint(checkpoint), checkpoint)


@dataclass(frozen=True)
class _Mirror:
    names: list[str]   # the task's cameras
    order: list[int]   # each camera's mirror image (`cameras.mirror_order`)


def _check_settings(task: str, config: TrainConfig, model_config: dict):
    """The task's definition and, when `config` mirrors, its cameras' mirror order; ConfigError for settings that
    cannot train."""
    from .. import TASKS
    from ..tasks import get_task

    if task not in TASKS:
        raise errors.ConfigError(f"unknown task {task!r}; choose from {', '.join(TASKS)}")
    if config.steps < 1 or config.batch_size < 1:
        raise errors.ConfigError(f"steps and batch size must be at least 1, got {config.steps}, {config.batch_size}")
    if not 0.0 <= config.mirror <= 1.0:
        raise errors.ConfigError(f"mirror must be a share in [0, 1], got {config.mirror}")
    task_def = get_task(task)
    if config.mirror <= 0:
        return task_def, None
    names = [c.name for c in task_def.cameras]
    order = mirror_order(task_def.cameras, names)
    if order is None or not math.isclose(task_def.workspace.low[1], -task_def.workspace.high[1]):
        raise errors.ConfigError(f"{task}'s cameras and workspace are not mirror images of themselves in the plane "
                                 f"y = 0, so its demonstrations cannot be mirrored")
    return task_def, _Mirror(names, order)


def _resume_state(checkpoint: Path, config: TrainConfig, demos_dir: Path) -> tuple[dict | None, str | None]:
    """The checkpoint to continue from (None: none yet) and the digest of the demonstrations (None: none recorded
    yet); a checkpoint of other settings, another observation version or other demonstrations is refused."""
    from .data import demos_digest

    state = load_checkpoint(checkpoint) if checkpoint.exists() else None
    if state is not None:
        if _result_settings(state["train_config"], checkpoint) != _result_settings(asdict(config)):
            raise errors.ConfigError(f"{checkpoint} was trained with other settings ({state['train_config']}); "
                                     f"delete it or give another --checkpoint")
        check_observation_version(state, checkpoint)
    digest = demos_digest(demos_dir) if any(demos_dir.glob("episode_*.npz")) else None
    if state is not None and digest is not None and state.get("demos_digest") not in (None, digest):
        raise errors.ConfigError(f"{checkpoint} was trained on other demonstrations than those in {demos_dir} now "
                                 f"(recorded again?); delete it or give another --checkpoint")
    return state, digest


def _record_demos(task: str, demos_dir: Path, config: TrainConfig, progress: bool) -> str:
    """Record `config.demos` demonstrations at the policy's camera size, balanced over the arrangements; their
    digest."""
    from ..demos import record_demos
    from .data import demos_digest

    record_demos(task, demos_dir, config.demos, camera_size=CAMERA_SIZE, progress=progress, balanced=True)
    return demos_digest(demos_dir)


def _uad_model(kind: ObservationKind, bundle, threads: int, state: dict | None, checkpoint: Path):
    """The uad-lite model a kind computes with (None for kinds that need none), the checkpoint's own bundle."""
    if not kind.needs_model:
        return None
    import uad_lite

    model = uad_lite.load(bundle, num_threads=threads)
    if state is not None and state["bundle"]["fingerprint"] != bundle_fingerprint(model.bundle, kind.backbone_only):
        raise errors.ConfigError(f"{checkpoint} was started with another bundle ({state['bundle']['name']}); "
                                 f"delete it or pass that bundle")
    return model


def _policy_config(kind: ObservationKind, task_def, data, model_config: dict, state: dict | None, checkpoint: Path):
    """The `PolicyConfig` of the run (the checkpoint's, or it is refused)."""
    from .model import PolicyConfig

    cfg = PolicyConfig(kind=kind.name, views=len(data.cameras), low=tuple(task_def.workspace.low),
                       high=tuple(task_def.workspace.high), max_steps=task_def.max_keyframes + 1,
                       image_size=tuple(data.geom.shape[-2:]),
                       **({"feature_dim": data.visual.shape[2]} if kind.reduced else {}), **model_config)
    if state is not None and PolicyConfig.from_dict(state["model_config"]) != cfg:
        raise errors.ConfigError(f"{checkpoint} was started with another model ({state['model_config']}); "
                                 f"delete it or give another --checkpoint")
    return cfg


class _Run:
    """One training run: the policy, its optimiser and schedule, the random streams and the loss history, built
    from the seed or restored from a checkpoint's `state`, and snapshotted into the checkpoint as it goes."""

    def __init__(self, cfg, config: TrainConfig, data, state: dict | None):
        import torch

        from .model import KeyframePolicy

        self.config = config
        torch.manual_seed(config.seed)
        self.policy = KeyframePolicy(cfg)
        if self.policy.kind.reduced:  # standardise the raw features with the demonstrations' statistics
            f = torch.from_numpy(data.visual.astype(np.float32)).transpose(0, 2).flatten(1)  # (C, everything else)
            self.policy.set_feature_stats(f.mean(1), f.std(1))
        self.optim = torch.optim.AdamW(self.policy.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        self.sched = torch.optim.lr_scheduler.LambdaLR(self.optim, lambda s: _lr_factor(s, config))
        self.rng = np.random.default_rng(config.seed)
        self.augment_rng = torch.Generator().manual_seed(config.seed)  # random crops and mirrors
        self.step, self.history, self.wall = 0, [], 0.0
        if state is not None:
            self.policy.load_state_dict(state["model"])
            self.optim.load_state_dict(state["optimizer"])
            self.sched.load_state_dict(state["scheduler"])
            self.rng.bit_generator.state = state["numpy_rng"]
            self.augment_rng.set_state(state["augment_rng" if "augment_rng" in state else "crop_rng"])  # older name
            torch.set_rng_state(state["torch_rng"])
            self.step, self.history, self.wall = state["step"], state["history"], state["wall_s"]

    def snapshot(self, meta: dict, complete: bool) -> dict:
        import torch

        return {**meta, "model_config": self.policy.config.to_dict(), "train_config": asdict(self.config),
                "model": self.policy.state_dict(), "optimizer": self.optim.state_dict(),
                "scheduler": self.sched.state_dict(), "numpy_rng": self.rng.bit_generator.state,
                "augment_rng": self.augment_rng.get_state(), "torch_rng": torch.get_rng_state(), "step": self.step,
                "complete": complete, "history": self.history, "wall_s": self.wall}

    def fit(self, data, mirror, checkpoint: Path, meta: dict, label: str, progress: bool) -> None:
        """Optimise to `config.steps`, saving the checkpoint every `config.checkpoint_every` steps and at the end."""
        import torch

        from ...nn.statefile import save_state
        from .model import policy_loss

        config, policy = self.config, self.policy
        tensors = {k: torch.from_numpy(getattr(data, k)) for k in ("visual", "geom", "valid", "proprio", "step",
                                                                   "target_pos", "target_rot", "target_grip")}
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=config.steps, initial=self.step, desc=f"train {label}", unit="step")
        policy.train()
        window: list[dict] = []
        t0 = time.perf_counter()
        while self.step < config.steps:
            idx = torch.from_numpy(self.rng.integers(0, len(data), config.batch_size))
            b = {k: v[idx] for k, v in tensors.items()}
            visual, geom, valid, proprio, target, target_rot = random_mirror(
                policy.visual(b["visual"]), b["geom"], b["valid"], b["proprio"], b["target_pos"], b["target_rot"],
                config.mirror, mirror, self.augment_rng)
            visual, geom, valid = random_crop(visual, geom, valid, config.crop_pad, self.augment_rng)
            losses = policy_loss(policy(visual, geom, valid, proprio, b["step"]), target, target_rot,
                                 b["target_grip"])
            self.optim.zero_grad(set_to_none=True)
            losses["loss"].backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
            self.optim.step()
            self.sched.step()
            self.step += 1
            window.append({k: float(v.detach()) for k, v in losses.items()})
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{window[-1]['loss']:.2f}", pos_cm=f"{window[-1]['pos_cm']:.2f}")
            if self.step % config.checkpoint_every == 0 or self.step == config.steps:
                self.history.append({"step": self.step, **{k: round(float(np.mean([w[k] for w in window])), 4)
                                                          for k in window[0]}})
                window = []
                self.wall += time.perf_counter() - t0
                t0 = time.perf_counter()
                save_state(checkpoint, self.snapshot(meta, self.step == config.steps))
        if bar is not None:
            bar.close()


def summary(state: dict, path: Path) -> dict:
    """What a checkpoint says about its training run."""
    last = state["history"][-1] if state["history"] else {}
    return {"task": state["task"], "obs": state["obs"], "checkpoint": str(path), "complete": state["complete"],
            "step": state["step"], "steps": state["train_config"]["steps"], "samples": state["samples"],
            "episodes": len(state["episodes"]), "train_wall_s": round(state["wall_s"], 1),
            "feature_s": state.get("feature_s"), "bundle": (state["bundle"] or {}).get("name"), "final": last}
