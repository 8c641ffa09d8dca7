"""What a task is: its scene per setting, the random layout, the per-step instructions, success and expert."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Protocol

import numpy as np

from ... import errors
from .. import SETTINGS
from ..cameras import CameraSpec
from ..controller import KeyframeController, Workspace
from ..objects import SceneObject


class TaskEnv(Protocol):
    """What a task reads and moves in its environment (`uad_lite.robot.env.PandaTaskEnv` is one); tasks do not
    import the environment, which imports them."""

    scene: "Scene"
    data: object                  # mujoco.MjData
    controller: KeyframeController

    def body_id(self, name: str) -> int: ...
    def joint_id(self, name: str) -> int: ...
    def pose(self, body: str) -> np.ndarray: ...
    def place(self, obj: SceneObject, position, quat) -> None: ...
    def local_points(self, obj: SceneObject) -> np.ndarray: ...
    def joint_angle(self, name: str) -> float: ...
    def in_contact(self, body_a: str, bodies_b: tuple[str, ...]) -> bool: ...



@dataclass(frozen=True)
class Step:
    """One keyframe step: its language instruction and the object part it is about (`object/part`)."""

    instruction: str
    part: str


@dataclass
class Scene:
    """The objects of one setting, keyed by role ("vessel", "target", ...), and the steps to do."""

    objects: dict[str, SceneObject]
    steps: list[Step]


@dataclass
class Success:
    """Outcome of a success check and the quantities it was decided on."""

    success: bool
    details: dict


class Task:
    """Base class of the three tasks; subclasses fill in the scene, layout, success check and expert."""

    name: str = ""
    settings: tuple[str, ...] = SETTINGS
    cameras: tuple[CameraSpec, ...] = ()
    workspace: Workspace = Workspace()
    max_keyframes: int = 10
    arrangements: int = 1  # discrete layouts `randomize` chooses among (which object stands in which slot)

    def check_setting(self, setting: str) -> str:
        """`setting`, if this task has it; otherwise `ConfigError`."""
        if setting not in self.settings:
            raise errors.ConfigError(f"task {self.name!r} has no setting {setting!r}; "
                                     f"choose from {', '.join(self.settings)}")
        return setting

    def build(self, spec, setting: str) -> Scene:
        """Add this setting's objects to `spec`; return them with the steps."""
        raise NotImplementedError

    def randomize(self, env: TaskEnv, rng: np.random.Generator, arrangement: int | None = None) -> dict:
        """Place the objects at a random layout (sets qpos / body poses); returns the layout drawn.

        `arrangement` (0 .. `arrangements` - 1) fixes the discrete choice instead of drawing it; the draw is
        made either way, so the rest of the layout is the seed's."""
        raise NotImplementedError

    def check(self, env: TaskEnv) -> Success:
        """Is the task done, judged from the simulator state?"""
        raise NotImplementedError

    def expert(self, env: TaskEnv) -> Iterator[np.ndarray]:
        """Scripted keyframe actions, computed from the simulator state before each one."""
        raise NotImplementedError
