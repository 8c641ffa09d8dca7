"""Keyframe policies that see the scene through task-conditioned affordance maps, and the paper's baselines.

A multi-view transformer in the spirit of RVT maps, per camera, a visual representation (the policy's observation
kind: the affordance map of the current step's instruction, RGB, DINOv2 features reduced to 3 channels by a
learned 1x1 convolution, the ground-truth mask of the step's part, or nothing: the geometry-only control; see
`observations.OBSERVATION_KINDS`) plus depth, world xyz and pixel coordinates, and the proprioception, to the
next keyframe: TCP pose and gripper command. It is trained by imitation on 10 expert demonstrations per task and
evaluated in the paper's generalisation settings.

>>> from uad_lite.robot.policy import train_policy, evaluate_policy
>>> train_policy("pour", "affordance")                              # writes policies/pour-affordance.pt
>>> evaluate_policy("pour", "instruction", "affordance", trials=15)["success_rate"]

Needs the ``robot`` and ``torch`` extras. Files live under ``$UAD_LITE_HOME/robot`` (see `paths`).
"""

from __future__ import annotations

from pathlib import Path

from ...bundle import home

# The paper's generalisation settings (the training distribution itself is not part of the study).
STUDY_SETTINGS = ("pose", "instance", "category", "instruction")


def robot_home() -> Path:
    """``$UAD_LITE_HOME/robot``: demonstrations, feature caches, policy checkpoints, study results."""
    return home() / "robot"


def default_demos_dir(task: str) -> Path:
    return robot_home() / "demos" / task


def seed_suffix(train_seed: int) -> str:
    """File-name suffix of a training seed: none for seed 0 (the study's first run), ``-seed<N>`` otherwise."""
    return f"-seed{train_seed}" if train_seed else ""


def default_checkpoint(task: str, kind: str, train_seed: int = 0) -> Path:
    """Where `train_policy` writes the policy of observation kind `kind` (a name) for `task`."""
    return robot_home() / "policies" / f"{task}-{kind}{seed_suffix(train_seed)}.pt"


def train_policy(*args, **kwargs):
    """See `uad_lite.robot.policy.train.train_policy`."""
    from .train import train_policy as run

    return run(*args, **kwargs)


def evaluate_policy(*args, **kwargs):
    """See `uad_lite.robot.policy.evaluate.evaluate_policy`."""
    from .evaluate import evaluate_policy as run

    return run(*args, **kwargs)


__all__ = ["STUDY_SETTINGS", "default_checkpoint", "default_demos_dir", "evaluate_policy", "robot_home",
           "train_policy"]
