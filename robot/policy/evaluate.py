"""Rollouts of a trained policy: success rate over seeded episodes of a task in one setting.

Each trial resets the environment with its seed (seeds `seed` .. `seed + trials - 1`, a stream per setting that
is disjoint from the demonstrations') and runs the policy's keyframes until the task's success check passes
or the task's keyframe budget is spent. With a `record` file, each finished trial is saved at once (atomic
rewrite) and a rerun continues from there, so a killed evaluation loses no finished trial; a record names its
policy by the digest of its weights, not by a path, so it continues on any machine that has the same weights.
With `sheets`, each trial also leaves a PNG of what the policy saw: one column per camera, per keyframe a row of
camera images and (for the affordance and oracle observations) a row of that channel.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ... import errors
from ...atomic import write_json
from .observations import ObservationEncoder, bundle_fingerprint, needs_robot_mask, observation_kind
from .shipped import pinned_bundle, policy_checkpoint
from .train import check_observation_version, load_checkpoint, recipe_of, weights_digest


class PolicyAgent:
    """A trained checkpoint ready to act: environment observation -> keyframe action."""

    def __init__(self, checkpoint: Path, bundle=None, threads: int = 2):
        import torch

        from .model import KeyframePolicy, PolicyConfig

        torch.set_num_threads(threads)
        self.path = Path(checkpoint)
        state = load_checkpoint(self.path)
        if not state["complete"]:
            raise errors.ConfigError(f"{self.path} is unfinished (step {state['step']} of "
                                     f"{state['train_config']['steps']}); rerun `uad-lite robot train` to finish it")
        check_observation_version(state, self.path)
        self.task, self.kind, self.cameras = state["task"], observation_kind(state["obs"]), list(state["cameras"])
        self.config = PolicyConfig.from_dict(state["model_config"])
        self.policy = KeyframePolicy(self.config)
        self.policy.load_state_dict(state["model"])
        self.policy.eval()
        self.summary = {"checkpoint": str(self.path), "trained_steps": state["step"],
                        "train_wall_s": round(state["wall_s"], 1)}
        # What a trial record names the policy by: no machine paths, so records travel to another machine.
        self.identity = {"policy": self.path.name, "policy_digest": weights_digest(state["model"]),
                         "recipe": recipe_of(state["train_config"], state["model_config"]),
                         "trained_steps": state["step"]}
        uad_model = None
        if self.kind.needs_model:
            import uad_lite

            uad_model = uad_lite.load(bundle, num_threads=threads)
            wanted = state["bundle"]["fingerprint"]
            if bundle_fingerprint(uad_model.bundle, self.kind.backbone_only) != wanted and bundle is None \
                    and not self.kind.backbone_only and (pinned := pinned_bundle(wanted)) is not None:
                uad_model = uad_lite.load(pinned, num_threads=threads)  # the default head moved on: the pinned one
            if bundle_fingerprint(uad_model.bundle, self.kind.backbone_only) != wanted:
                raise errors.ConfigError(
                    f"{self.path} was trained on the maps of bundle {state['bundle']['name']} at "
                    f"{state['bundle']['path']} (fingerprint {state['bundle']['fingerprint']}), not on "
                    f"{uad_model.bundle.path}: pass that bundle or retrain")
            self.summary["bundle"] = state["bundle"]
            self.identity["bundle"] = {k: state["bundle"][k] for k in ("name", "fingerprint")}
        self.encoder = ObservationEncoder(self.kind, self.cameras, self.config.low, self.config.high, uad_model,
                                          robot_votes=self.config.robot_votes)
        self._torch = torch

    @property
    def camera_size(self) -> tuple[int, int]:
        return tuple(self.config.image_size)

    def act(self, observation: dict) -> np.ndarray:
        """The next keyframe [x, y, z, rotation vector, gripper] for an environment observation."""
        from .model import decode_action

        torch = self._torch
        self.last_input = self.encoder(observation)
        x = {k: torch.from_numpy(v) for k, v in self.last_input.items()}
        with torch.no_grad():
            out = self.policy(self.policy.visual(x["visual"]), x["geom"], x["valid"], x["proprio"], x["step"])
        return decode_action(out, observation["proprio"])


def run_episode(env, agent: PolicyAgent, seed: int, sheet: Path | None = None) -> dict:
    """One trial: reset with `seed`, act until success or the keyframe budget; the outcome (and, with `sheet`,
    a PNG of the policy's observations)."""
    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed)
    success, keyframes, check = False, 0, {}
    seen = []
    while True:
        action = agent.act(obs)
        if sheet is not None:  # a one-channel observation (a map, a mask) is shown beside the images
            weight = (agent.last_input["visual"][0, :, 0] + 1) / 2 if agent.kind.channels == 1 else None
            seen.append((np.stack([obs["cameras"][c]["rgb"] for c in agent.cameras]), weight))
        obs, _, terminated, truncated, info = env.step(action)
        keyframes += 1
        success, check = bool(info["success"]), info["check"]
        if terminated or truncated:
            break
    if sheet is not None:
        _save_sheet(seen, Path(sheet))
    return {"seed": seed, "success": success, "keyframes": keyframes, "check": check,
            "wall_s": round(time.perf_counter() - t0, 2)}


def _save_sheet(seen: list, path: Path) -> None:
    """Camera images, one row per keyframe; for one-channel observations each row is followed by the channel."""
    from PIL import Image

    from ..demos import contact_sheet

    rows = []
    for rgb, weight in seen:
        rows.append(rgb)
        if weight is not None:
            rows.append(np.repeat((255 * weight[..., None]).astype(np.uint8), 3, axis=-1))
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(contact_sheet(np.stack(rows))).save(path)


def evaluate_policy(task: str, setting: str, kind: str, trials: int = 15, seed: int = 0,
                    checkpoint: Path | None = None, bundle=None, record: Path | None = None,
                    progress: bool = False, threads: int = 2, sheets: Path | None = None,
                    train_seed: int = 0) -> dict:
    """Success rate of the trained policy of observation kind `kind` for `task` in `setting` over `trials` seeded
    episodes.

    `checkpoint` defaults to the one `train_policy` writes for training seed `train_seed`, or, where none was
    trained, to the task's shipped policy (`shipped.policy_checkpoint`).
    `sheets`: a folder for a PNG per trial run (``<task>-<setting>-<kind>-<seed>.png``) of what the policy saw.

    Returns ``{"task", "setting", "obs", "trials", "success_rate", "outcomes": [...], "checkpoint", ...}``.
    """
    from .. import make
    from ..tasks import get_task

    get_task(task).check_setting(setting)
    kind = observation_kind(kind)
    if trials < 1:
        raise errors.ConfigError(f"trials must be at least 1, got {trials}")
    checkpoint = policy_checkpoint(task, kind.name, train_seed, checkpoint)
    agent = PolicyAgent(checkpoint, bundle=bundle, threads=threads)
    if (agent.task, agent.kind) != (task, kind):
        raise errors.ConfigError(f"{checkpoint} is the {agent.task}-{agent.kind.name} policy, not {task}-{kind.name}")
    key = {"task": task, "setting": setting, "obs": kind.name, **agent.identity}
    done: dict[int, dict] = {}
    if record is not None and Path(record).is_file():
        previous = json.loads(Path(record).read_text())
        if {k: previous.get(k) for k in key} == key:  # same weights: keep their finished trials
            done = {o["seed"]: o for o in previous["outcomes"]}
    env = make(task, setting, camera_size=agent.camera_size, part_masks=kind.needs_part_mask,
               robot_masks=needs_robot_mask(kind, agent.config.robot_votes))
    seeds = range(seed, seed + trials)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=trials, desc=f"eval {task}/{setting}/{kind.name}", unit="trial")
    outcomes = []
    try:
        for s in seeds:
            if s not in done:
                sheet = None if sheets is None else Path(sheets) / f"{task}-{setting}-{kind.name}-{s:05d}.png"
                done[s] = run_episode(env, agent, s, sheet=sheet)
                if record is not None:
                    write_json(record, {**key, "outcomes": sorted(done.values(), key=lambda o: o["seed"])})
            outcomes.append(done[s])
            if bar is not None:
                bar.update(1)
                bar.set_postfix(success=f"{np.mean([o['success'] for o in outcomes]):.0%}")
    finally:
        env.close()
        if bar is not None:
            bar.close()
    return {**key, **agent.summary, "trials": trials, "success_rate": sum(o["success"] for o in outcomes) / trials,
            "outcomes": outcomes}
