"""Simulated Franka Panda tasks (pour, open, insert) in MuJoCo with a PlaCo IK keyframe controller.

>>> from uad_lite.robot import make
>>> env = make("pour", "train", camera_size=(224, 224))
>>> obs, info = env.reset(seed=0)
>>> for action in env.task.expert(env):
...     obs, reward, terminated, truncated, info = env.step(action)

Needs the ``robot`` extra (mujoco, placo, pybullet, gymnasium, scipy).
"""

from __future__ import annotations

from ..headless import use_headless_gl

use_headless_gl()  # before anything imports mujoco

TASKS = ("pour", "open", "insert")
# The paper's evaluation settings (Sec. IV-B) plus the training distribution; open has no "instruction".
SETTINGS = ("train", "pose", "instance", "category", "instruction")


def make(task: str, setting: str = "train", **kwargs):
    """A `PandaTaskEnv` of `task` in `setting` (keyword arguments go to its constructor)."""
    from .env import PandaTaskEnv

    return PandaTaskEnv(task, setting, **kwargs)


__all__ = ["SETTINGS", "TASKS", "make"]
