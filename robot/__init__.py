"""Simulated Franka Panda tasks (pour, open, insert) in MuJoCo with a PlaCo IK keyframe controller.

>>> from uad_lite.robot import make
>>> env = make("pour", "train", camera_size=(224, 224))
>>> obs, info = env.reset(seed=0)
>>> for action in env.task.expert(env):
...     obs, reward, terminated, truncated, info = env.step(action)

Importing this package registers the Gymnasium ids ``uad_lite/Pour-v0``, ``uad_lite/Open-v0`` and
``uad_lite/Insert-v0`` (normalised [-1, 1] actions; keyword arguments of `gymnasium.make` go to the
environment, e.g. ``setting="pose"``, ``camera_size=None``).

Needs the ``robot`` extra (mujoco, placo, pybullet, gymnasium, scipy).
"""

from __future__ import annotations

TASKS = ("pour", "open", "insert")
# The paper's evaluation settings (Sec. IV-B) plus the training distribution; open has no "instruction".
SETTINGS = ("train", "pose", "instance", "category", "instruction")


def make(task: str, setting: str = "train", **kwargs):
    """A `PandaTaskEnv` of `task` in `setting` (keyword arguments go to its constructor)."""
    from .env import PandaTaskEnv

    return PandaTaskEnv(task, setting, **kwargs)


def _register_gymnasium_ids() -> None:
    try:
        import gymnasium
    except ImportError:  # without the robot extra there is nothing to register
        return
    for task in TASKS:
        env_id = f"uad_lite/{task.capitalize()}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="uad_lite.robot.env:PandaTaskEnv",
                               kwargs={"task": task, "normalized_actions": True})


_register_gymnasium_ids()

__all__ = ["SETTINGS", "TASKS", "make"]
