"""Pour: grasp a bottle from the side, bring its opening next to the bowl, tilt it to pour into the bowl.

Scene: a bottle, a bowl and another object (role ``other``). Bottle at (0.58, 0), the bowl and the other object
at (0.6, +-0.2), each moved uniformly within +-5 cm in x and +-3 cm in y; they swap sides at random. The other
object is a jar (a distractor) except in ``instruction``, where it is a potted plant with visible soil (both from
the procedural factory; the plant is in no demonstration).
Settings: ``instance`` uses LIBERO's wine bottle and another bowl, ``category`` robosuite's soda can, and
``instruction`` asks to water the plant instead. Each step's instruction names the region it is about, in the
affordance model's "part -- purpose" form.
Success: the vessel is tilted past horizontal (its opening lower than its base centre: liquid runs out, however
full it is) and its opening is over the target container, within the rim and at most 15 cm above it.
"""

from __future__ import annotations

import math

import numpy as np

from .. import objects, panda
from ..cameras import CameraSpec
from ..geometry import pose, pose_to_action
from .base import Scene, Step, Success, Task
from .common import draw_arrangement, in_container, jitter, rest_on_table, rotate_about, side_grasp, upright

POUR_TILT_DEG = 115.0
POUR_ABOVE_RIM = 0.07  # the expert holds the opening this high over the rim: the hand clears the container
GRASP_MIN_Z = 0.065
HAND_CLEARANCE = 0.015
HAND_BOX_TCP_X, HAND_BOX_TCP_Y, HAND_BOX_TCP_Z = zip(*panda.HAND_BOX_TCP)
MIN_TILT_DEG = 90.0


class PourTask(Task):
    name = "pour"
    cameras = (CameraSpec("front", eye=(1.3, 0.0, 0.6), target=(0.58, 0.0, 0.08), fovy=45),
               CameraSpec("left", eye=(1.0, 0.65, 0.55), target=(0.58, 0.0, 0.08), fovy=50),
               CameraSpec("right", eye=(1.0, -0.65, 0.55), target=(0.58, 0.0, 0.08), fovy=50))
    arrangements = 2  # swapped or not
    max_keyframes = 6

    def build(self, spec, setting: str) -> Scene:
        vessel = {"instance": objects.add_wine_bottle, "category": objects.add_robosuite_can}.get(
            setting, objects.add_robosuite_bottle)(spec, "vessel")
        bowl = objects.add_bowl(spec, "bowl", variant=1 if setting == "instance" else 0)
        if setting == "instruction":
            other = target = objects.add_potted_plant(spec, "other")
            into = Step(f"soil of the {other.kind} -- region to water", "other/soil")
        else:
            other, target = objects.add_procedural(spec, "other", objects.JAR, free=False), bowl
            into = Step("inside of the bowl -- region to pour liquid into", "bowl/bowl")
        n = vessel.kind
        steps = [Step(f"body of the {n} -- region to grasp and hold", f"vessel/{n}")] * 2 + \
            [into] * 2  # reach, grasp; bring the opening over the target, tilt
        return Scene({"vessel": vessel, "bowl": bowl, "other": other, "target": target}, steps)

    def randomize(self, env, rng, arrangement=None) -> dict:
        o = env.scene.objects
        swap = bool(draw_arrangement(rng, self.arrangements, arrangement))
        spots = {"vessel": (0.58, 0.0), "bowl": (0.6, -0.2 if swap else 0.2), "other": (0.6, 0.2 if swap else -0.2)}
        layout = {"swapped": swap}
        for role, center in spots.items():
            xy = jitter(rng, center, (0.05, 0.03))
            yaw = float(rng.uniform(-np.pi, np.pi))
            rest_on_table(env, o[role], xy, yaw)
            layout[role] = [round(float(v), 4) for v in (*xy, yaw)]
        return layout

    # -- geometry of the vessel ----------------------------------------------------------------------------------
    @staticmethod
    def opening_local(env) -> np.ndarray:
        """Centre of the vessel's opening (its top) in the vessel frame."""
        pts = env.local_points(env.scene.objects["vessel"])
        top = pts[:, 2].max()
        rim = pts[pts[:, 2] > top - 0.004]
        return np.array([rim[:, 0].mean(), rim[:, 1].mean(), top])

    def check(self, env) -> Success:
        o = env.scene.objects
        T_v = env.pose(o["vessel"].name)
        tilt = math.degrees(math.acos(np.clip(T_v[2, 2], -1, 1)))
        opening = T_v[:3, :3] @ self.opening_local(env) + T_v[:3, 3]
        T_c = env.pose(o["target"].name)
        radial, height, over = in_container(opening, T_c, o["target"].props, below_rim=False)
        ok = tilt >= MIN_TILT_DEG and over and upright(T_c)
        return Success(bool(ok), {"tilt_deg": round(tilt, 1), "opening_radial_m": round(radial, 4),
                                  "opening_height_m": round(height, 4), "target_upright": upright(T_c)})

    def _plan(self, env, yaw_offset: float, opening_tcp=None) -> list[tuple[np.ndarray, bool]]:
        """The four keyframes for a side grasp whose approach is turned `yaw_offset` (rad) from the radial line.

        `opening_tcp` is the vessel opening in the TCP frame once held (predicted from the planned grasp when
        None).
        """
        o = env.scene.objects
        pts = env.local_points(o["vessel"])
        T_v = env.pose(o["vessel"].name)
        centre = T_v[:3, 3] + T_v[:3, :3] @ np.array([pts[:, 0].mean(), pts[:, 1].mean(), 0.0])
        bottom, height = T_v[2, 3] + pts[:, 2].min(), np.ptp(pts[:, 2])
        # Low on the body (where it is widest), but high enough that the wrist clears the table.
        grasp_z = bottom + min(max(0.4 * height, GRASP_MIN_Z), height - 0.02)
        grasp_point = np.array([centre[0], centre[1], grasp_z])
        radial = math.atan2(grasp_point[1], grasp_point[0]) + yaw_offset
        R = side_grasp([math.cos(radial), math.sin(radial), 0.0])
        if opening_tcp is None:
            opening_world = T_v[:3, :3] @ self.opening_local(env) + T_v[:3, 3]
            opening_tcp = R.T @ (opening_world - grasp_point)
        target = o["target"]
        goal = env.pose(target.name)[:3, 3] + np.array([0.0, 0.0, target.props["rim_height"] + POUR_ABOVE_RIM])
        lateral = np.cross(np.array([0.0, 0.0, 1.0]), R[:, 2])  # +angle about the approach tips the top to -lateral
        sign = -1.0 if (goal - grasp_point) @ lateral > 0 else 1.0
        R_pour = rotate_about(R[:, 2], sign * math.radians(POUR_TILT_DEG)) @ R
        p_tcp = goal - R_pour @ opening_tcp
        # Rolled, the hand's width points down: raise the pour so that its lowest corner clears the rim.
        corners = np.array([[x, y, z] for x in HAND_BOX_TCP_X for y in HAND_BOX_TCP_Y for z in HAND_BOX_TCP_Z])
        lowest = p_tcp[2] + (corners @ R_pour.T)[:, 2].min()
        rim = env.pose(target.name)[2, 3] + target.props["rim_height"]
        p_tcp[2] += max(0.0, rim + HAND_CLEARANCE - lowest)
        return [(pose(grasp_point - 0.10 * R[:, 2], R), False), (pose(grasp_point, R), True),
                (pose(p_tcp, R), True), (pose(p_tcp, R_pour), True)]

    def expert(self, env):
        # Among approach directions around the radial line, take the first whose whole plan the arm can follow.
        offsets = [math.radians(d) for d in (0, 25, -25, 45, -45, 65, -65)]
        plans = {off: self._plan(env, off) for off in offsets}
        errors_ = {}
        for off in offsets:
            errors_[off] = env.controller.dry_run([p for p, _ in plans[off]])
            if errors_[off] < 1e-3:
                break
        yaw = min(errors_, key=errors_.get)
        for T, close in plans[yaw][:2]:
            yield pose_to_action(T, close)
        # Re-plan the last two keyframes with where the opening actually is in the hand.
        T_tcp = env.controller.tcp_pose()
        T_v = env.pose(env.scene.objects["vessel"].name)
        opening_tcp = T_tcp[:3, :3].T @ (T_v[:3, :3] @ self.opening_local(env) + T_v[:3, 3] - T_tcp[:3, 3])
        for T, close in self._plan(env, yaw, opening_tcp)[2:]:
            yield pose_to_action(T, close)
