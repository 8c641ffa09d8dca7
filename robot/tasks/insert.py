"""Insert: pick up the marker lying on the table, hold it upright over the pencil holder and drop it in.

Keyframes: reach, grasp, lift, hold upright over the opening, lower in and let go, slide the fingers back.
Scene: a marker and another long object (role ``other``) lying along x at (0.5, -0.12) and (0.5, -0.02)
(swapped at random, each moved within +-1.5 cm in x) and a pencil holder at (0.55, 0.18) moved within +-3 cm in x
and y. The other object is a screwdriver (a distractor) except in ``instruction``, where it is a carrot (both
from the procedural factory; the carrot is in no demonstration). Settings: ``instance`` a white, longer marker
(as thick as the training one); ``category`` a coffee cup instead of the holder; ``instruction`` insert the
carrot instead.
Success: after release, the object's lower end is inside the container's cavity (within the inner radius,
between the base and the rim), the object stands in it (axis within 45 degrees of vertical), and the gripper
no longer touches it.
"""

from __future__ import annotations

import math

import numpy as np

from .. import objects
from ..cameras import CameraSpec
from ..geometry import pose, pose_to_action
from .base import Scene, Step, Success, Task
from .common import draw_arrangement, in_container, jitter, rest_on_table, rotate_about, top_grasp

LIFT_Z = 0.28
ABOVE_RIM = 0.025  # the expert holds the lower end this far over the rim before lowering it in
INSERT_DEPTH = 0.035  # then lowers it this far into the container before letting go
RETREAT = 0.10
MAX_LEAN_DEG = 45.0
MIN_GRASP_Z = 0.009  # fingertips 2 mm above the table


class InsertTask(Task):
    name = "insert"
    cameras = (CameraSpec("front", eye=(1.2, 0.0, 0.6), target=(0.52, 0.05, 0.05), fovy=45),
               CameraSpec("left", eye=(0.85, 0.6, 0.5), target=(0.52, 0.05, 0.05), fovy=50),
               CameraSpec("right", eye=(0.85, -0.6, 0.5), target=(0.52, 0.05, 0.05), fovy=50))
    arrangements = 2  # swapped or not
    max_keyframes = 8

    def build(self, spec, setting: str) -> Scene:
        marker = objects.add_marker(spec, "marker", variant=1 if setting == "instance" else 0)
        other = objects.add_carrot(spec, "other") if setting == "instruction" else \
            objects.add_procedural(spec, "other", objects.SCREWDRIVER, free=False)
        holder = objects.add_cup(spec, "holder") if setting == "category" else objects.add_pencil_holder(spec, "holder")
        item = other if setting == "instruction" else marker
        n, h = item.kind, holder.kind
        body = "root" if item is other else n  # the carrot's body is its root, not its leaves
        steps = [Step(f"body of the {n} -- region to grasp and lift", f"{item.name}/{body}")] * 3 + \
            [Step(f"opening of the {h} -- region to put the {n} into", f"holder/{h}")] * 3
        # reach, grasp, lift; hold it upright above the holder, insert, move the gripper away
        return Scene({"marker": marker, "other": other, "holder": holder, "item": item}, steps)

    def randomize(self, env, rng, arrangement=None) -> dict:
        o = env.scene.objects
        swap = bool(draw_arrangement(rng, self.arrangements, arrangement))
        slots = {"marker": (0.5, -0.02 if swap else -0.12), "other": (0.5, -0.12 if swap else -0.02)}
        layout = {"swapped": swap}
        for role, centre in slots.items():
            xy = jitter(rng, centre, (0.015, 0.0))
            rest_on_table(env, o[role], xy, 0.0)
            layout[role] = [round(float(v), 4) for v in xy]
        xy = jitter(rng, (0.55, 0.18), (0.03, 0.03))
        rest_on_table(env, o["holder"], xy, float(rng.uniform(-np.pi, np.pi)))
        layout["holder"] = [round(float(v), 4) for v in xy]
        return layout

    @staticmethod
    def _ends(env, obj) -> tuple[np.ndarray, np.ndarray]:
        """World positions of the two ends of a long object's axis (its body x): (-x end, +x end)."""
        pts = env.local_points(obj)
        T = env.pose(obj.name)
        lo, hi = np.array([pts[:, 0].min(), 0, 0]), np.array([pts[:, 0].max(), 0, 0])
        return T[:3, :3] @ lo + T[:3, 3], T[:3, :3] @ hi + T[:3, 3]

    def check(self, env) -> Success:
        o = env.scene.objects
        item, holder = o["item"], o["holder"]
        a, b = self._ends(env, item)
        lower, upper = (a, b) if a[2] < b[2] else (b, a)
        axis = upper - lower
        lean = math.degrees(math.acos(np.clip(axis[2] / np.linalg.norm(axis), -1, 1)))
        radial, height, inside = in_container(lower, env.pose(holder.name), holder.props, below_rim=True)
        released = not env.in_contact(item.name, ("panda_leftfinger", "panda_rightfinger", "panda_hand"))
        ok = inside and lean <= MAX_LEAN_DEG and released
        return Success(bool(ok), {"lower_end_radial_m": round(radial, 4), "lower_end_height_m": round(height, 4),
                                  "lean_deg": round(lean, 1), "released": released})

    def expert(self, env):
        o = env.scene.objects
        item, holder = o["item"], o["holder"]
        T_i = env.pose(item.name)
        com = env.data.xipos[env.body_id(item.name)].copy()  # grasp at the centre of mass: no torque in hand
        axis = T_i[:3, 0]
        R = top_grasp(axis)
        grasp = np.array([com[0], com[1], max(com[2], MIN_GRASP_Z)])
        yield pose_to_action(pose(grasp + [0, 0, 0.10], R), close=False)
        yield pose_to_action(pose(grasp, R), close=True)
        yield pose_to_action(pose([grasp[0], grasp[1], LIFT_Z], R), close=True)
        # Turn the object upright about the closing axis and bring its lower end over the opening. Either end may
        # go first, and the hand may come from any side of the (round) opening: take the first such plan that
        # the arm can follow.
        T_tcp = env.controller.tcp_pose()
        T_h = env.pose(holder.name)
        above = T_h[:3, 3] + np.array([0, 0, holder.props["rim_height"] + ABOVE_RIM])
        plans, errors_ = [], []
        for end in self._ends(env, item):
            end_tcp = T_tcp[:3, :3].T @ (end - T_tcp[:3, 3])
            for sign in (1, -1):
                turn = rotate_about(T_tcp[:3, 1], sign * math.pi / 2)
                if (turn @ T_tcp[:3, :3] @ end_tcp)[2] > 0:
                    continue  # this turn would put that end up
                for yaw in np.radians([0, 45, -45, 90, -90, 135, -135, 180]):
                    R_up = rotate_about([0, 0, 1], yaw) @ turn @ T_tcp[:3, :3]
                    p_up = above - R_up @ end_tcp
                    plan = [pose(p_up, R_up), pose(p_up - [0, 0, ABOVE_RIM + INSERT_DEPTH], R_up)]
                    plans.append(plan)
                    errors_.append(env.controller.dry_run(plan))
                    if errors_[-1] < 1e-3:
                        break
                if errors_ and errors_[-1] < 1e-3:
                    break
            if errors_ and errors_[-1] < 1e-3:
                break
        upright, inserted = plans[int(np.argmin(errors_))]
        yield pose_to_action(upright, close=True)
        yield pose_to_action(inserted, close=False)
        # Slide the open fingers back off the object, leaving it standing in the container.
        yield pose_to_action(pose(inserted[:3, 3] - RETREAT * inserted[:3, 2], inserted[:3, :3]), close=False)
