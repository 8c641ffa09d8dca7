"""Keyframe control of the simulated Panda: workspace clipping, interpolation, PlaCo IK, 20 Hz position control.

An action is a keyframe: a TCP pose (``panda_grasptarget``) and a binary gripper command. The controller clips
the position into the workspace, interpolates from the current TCP pose in steps of at most 5 mm and 1 degree,
solves inverse kinematics for every step with PlaCo on the same URDF, sends the joint targets to the position
actuators at 20 Hz, lets the arm settle, and then opens or closes the gripper at the Franka Hand's speed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..headless import import_mujoco
from . import panda
from .geometry import rotation_angle


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned box (world frame, metres) that the TCP position is clipped into."""

    low: tuple[float, float, float] = (0.15, -0.55, 0.005)
    high: tuple[float, float, float] = (0.85, 0.55, 0.70)

    def clip(self, position) -> np.ndarray:
        return np.clip(np.asarray(position, dtype=float), self.low, self.high)


@dataclass
class KeyframeReport:
    """What executing one keyframe did: errors are measured after settling, against the clipped target."""

    position_error_m: float
    rotation_error_deg: float
    ik_error_m: float
    waypoints: int
    sim_time_s: float
    wall_time_s: float
    clipped: bool


class PlacoIK:
    """Inverse kinematics of the Panda's TCP with a PlaCo `KinematicsSolver` (arm joints only)."""

    def __init__(self, regularization: float = 1e-4, posture_weight: float = 1e-5):
        import placo

        self._placo = placo
        self.robot = placo.RobotWrapper(panda.resolved_urdf(kinematics_only=True), placo.Flags.ignore_collisions)
        self.solver = placo.KinematicsSolver(self.robot)
        self.solver.mask_fbase(True)
        self.solver.enable_joint_limits(True)
        for name in panda.FINGER_JOINTS:
            self.solver.mask_dof(name)
        self.solver.add_regularization_task(regularization)
        # A weak pull toward the home posture resolves the arm's redundancy (elbow up, wrist unfolded), so that
        # long paths do not drift into folded configurations near the joint limits.
        self.posture = self.solver.add_joints_task()
        self.posture.set_joints(dict(zip(panda.ARM_JOINTS, map(float, panda.HOME_QPOS))))
        self.posture.configure("posture", "soft", posture_weight)
        self.task = self.solver.add_frame_task(panda.TCP, np.eye(4))
        self.task.configure("tcp", "soft", 1.0, 1.0)

    def set_joints(self, q) -> None:
        for name, value in zip(panda.ARM_JOINTS, q):
            self.robot.set_joint(name, float(value))
        self.robot.update_kinematics()

    def joints(self) -> np.ndarray:
        return np.array([self.robot.get_joint(name) for name in panda.ARM_JOINTS])

    def forward(self, q=None) -> np.ndarray:
        """TCP pose (4x4) for joint vector `q` (default: the solver's current state)."""
        if q is not None:
            self.set_joints(q)
        return np.array(self.robot.get_T_world_frame(panda.TCP))

    def solve(self, target: np.ndarray, iterations: int = 10, tol_m: float = 1e-4, tol_rad: float = 1e-3):
        """Move the solver's state toward `target`; returns (joints, position error m, rotation error rad)."""
        self.task.T_world_frame = target
        for _ in range(iterations):
            self.solver.solve(True)
            self.robot.update_kinematics()
            T = self.forward()
            err_p = float(np.linalg.norm(T[:3, 3] - target[:3, 3]))
            err_r = rotation_angle(T[:3, :3].T @ target[:3, :3])
            if err_p < tol_m and err_r < tol_rad:
                break
        return self.joints(), err_p, err_r

    def interpolate(self, start: np.ndarray, end: np.ndarray, t: float) -> np.ndarray:
        return np.array(self._placo.interpolate_frames(start, end, float(t)))


class KeyframeController:
    """Executes keyframe actions on a MuJoCo model that contains `panda.panda_spec()`."""

    def __init__(self, model, data, workspace: Workspace | None = None, control_hz: float = 20.0,
                 max_step_m: float = 0.005, max_step_deg: float = 1.0, settle_ticks: int = 12):
        mujoco = import_mujoco()

        self.model, self.data = model, data
        self.workspace = workspace or Workspace()
        self.control_dt = 1.0 / control_hz
        self.substeps = max(1, round(self.control_dt / model.opt.timestep))
        self.max_step_m, self.max_step_rad = max_step_m, math.radians(max_step_deg)
        self.settle_ticks = settle_ticks
        self.ik = PlacoIK()
        jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in panda.ARM_JOINTS + panda.FINGER_JOINTS]
        self.arm_qpos = np.array([model.jnt_qposadr[j] for j in jid[:7]])
        self.arm_dof = np.array([model.jnt_dofadr[j] for j in jid[:7]])
        self.finger_qpos = np.array([model.jnt_qposadr[j] for j in jid[7:]])
        self.finger_dof = np.array([model.jnt_dofadr[j] for j in jid[7:]])
        self.arm_act = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"act_{n}")
                                 for n in panda.ARM_JOINTS])
        self.grip_act = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "act_gripper")
        self.tcp_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, panda.TCP)
        self._mj_step = mujoco.mj_step
        self.on_tick = None  # optional callable(data) after every control tick (e.g. to record frames)
        self.gripper_closed = False
        self.finger_step = panda.FINGER_SPEED * model.opt.timestep

    # -- state -------------------------------------------------------------------------------------------
    def reset(self, q=panda.HOME_QPOS, gripper_closed: bool = False) -> None:
        """Put the arm at joint configuration `q` (at rest) with the gripper open or closed."""
        self.data.qpos[self.arm_qpos] = q
        self.data.qvel[self.arm_dof] = 0
        width = 0.0 if gripper_closed else panda.FINGER_OPEN
        self.data.qpos[self.finger_qpos] = width
        self.data.ctrl[self.arm_act] = q
        self.gripper_closed = gripper_closed
        self.data.ctrl[self.grip_act] = self.gripper_target
        self.ik.set_joints(q)

    @property
    def gripper_target(self) -> float:
        """Where the gripper actuator's target is ramped to: past the closed limit, or fully open."""
        return panda.GRIPPER_CLOSE_TARGET if self.gripper_closed else panda.FINGER_OPEN

    def tcp_pose(self) -> np.ndarray:
        """The TCP's current world pose (4x4) in the simulator."""
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[self.tcp_body].reshape(3, 3)
        T[:3, 3] = self.data.xpos[self.tcp_body]
        return T

    def gripper_width(self) -> float:
        """Distance between the finger pads (m)."""
        return float(self.data.qpos[self.finger_qpos].sum())

    def clip(self, target: np.ndarray) -> np.ndarray:
        out = np.array(target, dtype=float)
        out[:3, 3] = self.workspace.clip(out[:3, 3])
        return out

    def waypoints(self, start: np.ndarray, end: np.ndarray) -> list[np.ndarray]:
        """Poses from `start` (excluded) to `end` (included), at most max_step_m and max_step_deg apart."""
        dist = float(np.linalg.norm(end[:3, 3] - start[:3, 3]))
        angle = rotation_angle(start[:3, :3].T @ end[:3, :3])
        n = max(1, math.ceil(dist / self.max_step_m - 1e-9), math.ceil(angle / self.max_step_rad - 1e-9))
        return [self.ik.interpolate(start, end, i / n) for i in range(1, n + 1)]

    def dry_run(self, targets: list[np.ndarray], max_joint_step: float = 0.15) -> float:
        """Worst IK position error (m) along the paths through `targets` from the current state, without moving.

        A path on which the IK solution jumps by more than `max_joint_step` (rad) between two waypoints (a
        branch switch near a joint limit) counts as not followable (inf). Experts use this to pick, among
        equivalent plans, one the arm can follow.
        """
        q = self.data.qpos[self.arm_qpos].copy()
        self.ik.set_joints(q)
        start, worst, prev = self.tcp_pose(), 0.0, q
        for target in targets:
            goal = self.clip(target)
            for waypoint in self.waypoints(start, goal):
                q_next, err, _ = self.ik.solve(waypoint)
                worst = max(worst, err)
                if np.abs(q_next - prev).max() > max_joint_step:
                    worst = float("inf")
                prev = q_next
            start = goal
        self.ik.set_joints(q)
        return worst

    # -- execution -----------------------------------------------------------------------------------------
    def tick(self) -> None:
        ctrl, target = self.data.ctrl, self.gripper_target
        for _ in range(self.substeps):
            gap = target - ctrl[self.grip_act]
            if gap:
                ctrl[self.grip_act] = (target if abs(gap) <= self.finger_step
                                       else ctrl[self.grip_act] + math.copysign(self.finger_step, gap))
            self._mj_step(self.model, self.data)
        if self.on_tick is not None:
            self.on_tick(self.data)

    def move(self, target: np.ndarray) -> tuple[np.ndarray, int, float, bool]:
        """Track a straight-line path to `target` (clipped); returns (clipped target, waypoints, IK error, clipped)."""
        goal = self.clip(target)
        clipped = not np.allclose(goal[:3, 3], np.asarray(target)[:3, 3])
        self.ik.set_joints(self.data.qpos[self.arm_qpos])
        path = self.waypoints(self.tcp_pose(), goal)
        ik_err = 0.0
        for pose in path:
            q, ik_err, _ = self.ik.solve(pose)
            self.data.ctrl[self.arm_act] = q
            self.tick()
        for _ in range(self.settle_ticks):
            if np.abs(self.data.qvel[self.arm_dof]).max() < 0.01:
                break
            self.tick()
        return goal, len(path), ik_err, clipped

    def actuate_gripper(self, close: bool, max_ticks: int = 40) -> None:
        """Move the fingers to closed or open at the hand's speed, and wait until the target is reached and the
        fingers stop (grasped with the full force, or at the limit)."""
        if bool(close) != self.gripper_closed:  # a new command: ramp from where the driven finger is (opening
            # releases the grip at once, as on the real hand); a repeated one keeps the grip as it is
            self.data.ctrl[self.grip_act] = self.data.qpos[self.finger_qpos[0]]
        self.gripper_closed = bool(close)
        still = 0
        for _ in range(max_ticks):
            self.tick()
            ramped = self.data.ctrl[self.grip_act] == self.gripper_target
            still = still + 1 if ramped and np.abs(self.data.qvel[self.finger_dof]).max() < 2e-3 else 0
            if still >= 2:
                break

    def execute(self, target: np.ndarray, close: bool) -> KeyframeReport:
        """Run one keyframe: move the TCP to `target` (4x4), then apply the gripper command."""
        t0, sim0 = time.perf_counter(), self.data.time
        goal, n, ik_err, clipped = self.move(target)
        T = self.tcp_pose()
        pos_err = float(np.linalg.norm(T[:3, 3] - goal[:3, 3]))
        rot_err = math.degrees(rotation_angle(T[:3, :3].T @ goal[:3, :3]))
        self.actuate_gripper(close)
        return KeyframeReport(pos_err, rot_err, ik_err, n, self.data.time - sim0, time.perf_counter() - t0, clipped)
