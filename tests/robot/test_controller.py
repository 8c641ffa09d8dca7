import math

import numpy as np
import pytest

from uad_lite.robot import panda
from uad_lite.robot.controller import PlacoIK, Workspace
from uad_lite.robot.geometry import action_to_pose, pose, pose_to_action, rotation_angle
from uad_lite.robot.tasks.common import side_grasp, top_grasp


def test_ik_converges_to_reachable_poses():
    ik = PlacoIK()
    rng = np.random.default_rng(0)
    for _ in range(20):
        q_goal = panda.HOME_QPOS + rng.normal(0, 0.25, 7)
        target = ik.forward(q_goal)
        ik.set_joints(panda.HOME_QPOS)
        for _ in range(5):
            q, err_p, err_r = ik.solve(target, iterations=20)
        assert err_p < 1e-4 and err_r < 1e-3
        assert np.allclose(ik.forward(q), target, atol=2e-4)


def test_mujoco_and_placo_agree_on_forward_kinematics(pour_env):
    ctl = pour_env.controller
    pour_env.reset(seed=0)
    assert np.allclose(ctl.ik.forward(pour_env.data.qpos[ctl.arm_qpos]), ctl.tcp_pose(), atol=1e-9)


def test_interpolation_respects_step_limits(pour_env):
    ctl = pour_env.controller
    start = pose([0.4, -0.1, 0.3], top_grasp([1, 0, 0]))
    end = pose([0.55, 0.12, 0.12], side_grasp([1, 0.3, 0]))
    path = ctl.waypoints(start, end)
    dist = np.linalg.norm(end[:3, 3] - start[:3, 3])
    angle = rotation_angle(start[:3, :3].T @ end[:3, :3])
    assert len(path) == max(math.ceil(dist / 0.005), math.ceil(math.degrees(angle)))
    assert np.allclose(path[-1], end, atol=1e-9)
    prev = start
    for p in path:
        assert np.linalg.norm(p[:3, 3] - prev[:3, 3]) <= 0.005 + 1e-9
        assert math.degrees(rotation_angle(prev[:3, :3].T @ p[:3, :3])) <= 1.0 + 1e-6
        prev = p


def test_workspace_clipping():
    ws = Workspace()
    assert np.allclose(ws.clip([2.0, -3.0, -1.0]), [ws.high[0], ws.low[1], ws.low[2]])
    inside = [0.5, 0.1, 0.2]
    assert np.allclose(ws.clip(inside), inside)


def test_keyframe_tracks_and_clips(pour_env):
    pour_env.reset(seed=0)
    ctl = pour_env.controller
    target = pose([0.45, 0.1, 0.25], top_grasp([1, 0, 0]))
    report = ctl.execute(target, close=False)
    assert not report.clipped
    assert report.position_error_m < 0.003 and report.rotation_error_deg < 0.5
    assert report.waypoints >= 1 and report.sim_time_s > 0
    far = pose([0.45, 0.1, 1.5], top_grasp([1, 0, 0]))  # above the workspace: clipped to its top
    report = ctl.execute(far, close=True)
    assert report.clipped
    assert ctl.tcp_pose()[2, 3] == pytest.approx(ctl.workspace.high[2], abs=0.003)
    assert ctl.gripper_width() < 0.002  # closed on nothing


def test_action_round_trip():
    T = pose([0.3, -0.2, 0.4], side_grasp([0.2, 1, 0]))
    back, close = action_to_pose(pose_to_action(T, True))
    assert close and np.allclose(back, T, atol=1e-6)


def test_fingers_close_at_the_hands_speed():
    from uad_lite.robot import make

    env = make("insert", "train", camera_size=None)
    env.reset(seed=0)
    ctl, widths = env.controller, []
    ctl.on_tick = lambda data: widths.append(ctl.gripper_width())
    ctl.actuate_gripper(close=True)
    speeds = -np.diff([2 * panda.FINGER_OPEN] + widths) / ctl.control_dt
    assert speeds.max() <= 2 * panda.FINGER_SPEED * 1.05  # width closes at most 0.1 m/s
    assert widths[-1] < 1e-3 and ctl.data.ctrl[ctl.grip_act] == panda.GRIPPER_CLOSE_TARGET
    env.close()


@pytest.mark.parametrize("offset_mm", [-6, -3, 3, 6])
def test_off_centre_grasp_still_lifts_the_marker(offset_mm):
    """A policy's grasp is a few millimetres off: the thin marker must not be squeezed out under the pads."""
    from uad_lite.robot import make

    env = make("insert", "train", camera_size=None)
    env.reset(seed=0)
    expert = env.task.expert(env)
    for _ in range(3):  # pre-grasp and grasp shifted across the closing axis (world y), then the lift
        a = next(expert).copy()
        a[1] += offset_mm / 1000 if a[2] < 0.2 else 0.0
        env.step(a)
    assert env.pose(env.scene.objects["item"].name)[2, 3] > 0.2
    env.close()


def test_a_repeated_close_keeps_the_grip():
    from uad_lite.robot import make

    env = make("insert", "train", camera_size=None)
    env.reset(seed=0)
    ctl = env.controller
    ctl.actuate_gripper(close=True)
    forces = []
    ctl.on_tick = lambda data: forces.append(float(data.actuator_force[ctl.grip_act]))
    ctl.actuate_gripper(close=True)
    assert min(abs(f) for f in forces) > 0.9 * panda.GRIPPER_FORCE  # never released
    env.close()
