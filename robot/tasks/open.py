"""Open: grasp the handle of a cabinet's revolute door and pull the door open.

Scene: a cabinet whose front is at (0.62, 0), moved uniformly within +-5 cm in x and y and turned within
+-15 degrees about z. Settings: ``instance`` is another cabinet (other size, legs, colours and handle, hinged on
the same side: it opens the way the demonstrations teach), ``category`` a small fridge; there is no novel-instruction setting (as in the paper).
Success: the door's hinge angle is at least 45 degrees.
"""

from __future__ import annotations

import math

import numpy as np

from .. import objects
from ..cameras import CameraSpec
from ..geometry import pose, pose_to_action, yaw_quat
from .base import SETTINGS, Scene, Step, Success, Task
from .common import jitter, rotate_about, side_grasp

MIN_OPEN_DEG = 45.0
PULL_TO_DEG = 60.0
PULL_STEP_DEG = 12.0
GRASP_DEPTH = 0.015  # TCP this far past the handle bar's axis


class OpenTask(Task):
    name = "open"
    settings = tuple(s for s in SETTINGS if s != "instruction")
    cameras = (CameraSpec("left", eye=(0.3, 0.8, 0.8), target=(0.6, 0.0, 0.2), fovy=55),
               CameraSpec("right", eye=(0.3, -0.8, 0.8), target=(0.6, 0.0, 0.2), fovy=55))
    max_keyframes = 10

    def build(self, spec, setting: str) -> Scene:
        style = {"instance": objects.CABINET_B, "category": objects.FRIDGE}.get(setting, objects.CABINET)
        cabinet = objects.add_cabinet(spec, "cabinet", style)
        k = cabinet.kind
        steps = [Step(f"handle of the {k} -- region to grasp and pull open", "cabinet/handle")] * 2 + \
            [Step(f"door of the {k} -- region to pull open", "cabinet/door")]  # reach, grasp; pull
        return Scene({"cabinet": cabinet}, steps)

    def randomize(self, env, rng, arrangement=None) -> dict:
        xy = jitter(rng, (0.62, 0.0), (0.05, 0.05))
        yaw = float(rng.uniform(-1, 1) * math.radians(15))
        env.place(env.scene.objects["cabinet"], [xy[0], xy[1], 0.0], yaw_quat(yaw))
        return {"cabinet": [round(float(v), 4) for v in (*xy, yaw)]}

    def door_angle(self, env) -> float:
        return math.degrees(env.joint_angle(env.scene.objects["cabinet"].props["joint"]))

    def check(self, env) -> Success:
        angle = self.door_angle(env)
        return Success(angle >= MIN_OPEN_DEG, {"door_deg": round(angle, 1)})

    def _plan(self, env, yaw_offset: float) -> list[tuple[np.ndarray, bool]]:
        cab = env.scene.objects["cabinet"]
        T_root = env.pose(cab.name)
        handle = T_root[:3, :3] @ np.asarray(cab.props["handle"]) + T_root[:3, 3]
        inward = T_root[:3, 0]  # the door faces -x of the cabinet frame
        heading = math.atan2(inward[1], inward[0]) + yaw_offset
        R = side_grasp([math.cos(heading), math.sin(heading), 0.0])
        j = env.joint_id(cab.props["joint"])
        axis, anchor = env.data.xaxis[j].copy(), env.data.xanchor[j].copy()
        handle = handle + GRASP_DEPTH * R[:, 2]  # the bar sits between the pads, not at the tapered tips
        plan = [(pose(handle - 0.10 * R[:, 2], R), False), (pose(handle, R), True)]
        n = math.ceil(PULL_TO_DEG / PULL_STEP_DEG)
        for i in range(1, n + 1):  # follow the handle's arc around the hinge in short chords
            Rz = rotate_about(axis, math.radians(PULL_TO_DEG * i / n))
            plan.append((pose(Rz @ (handle - anchor) + anchor, Rz @ R), True))
        return plan

    def expert(self, env):
        offsets = [math.radians(d) for d in (0, 20, -20, 35, -35)]
        errors_, plans = {}, {}
        for off in offsets:
            plans[off] = self._plan(env, off)
            errors_[off] = env.controller.dry_run([p for p, _ in plans[off]])
            if errors_[off] < 1e-3:
                break
        for T, close in plans[min(errors_, key=errors_.get)]:
            yield pose_to_action(T, close)
