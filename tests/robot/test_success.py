import math

import pytest

from uad_lite.robot import make
from uad_lite.robot.geometry import quat_wxyz
from uad_lite.robot.tasks.common import rotate_about


def _set_free(env, name, position, R):
    obj = next(o for o in env.scene.objects.values() if o.name == name)
    env.place(obj, position, quat_wxyz(R))
    env._mj.mj_forward(env.model, env.data)


def _pour_vessel_over(env, tilt_deg, over_target=True):
    o = env.scene.objects
    opening = env.task.opening_local(env)
    T_c = env.pose(o["target"].name)
    goal = T_c[:3, 3] + [0, 0, o["target"].props["rim_height"] + 0.05]
    if not over_target:
        goal = goal + [0, 0.25, 0]
    R = rotate_about([1, 0, 0], math.radians(tilt_deg))
    _set_free(env, o["vessel"].name, goal - R @ opening, R)
    return env.task.check(env)


def test_pour_success_and_failure_states(pour_env):
    pour_env.reset(seed=0)
    assert _pour_vessel_over(pour_env, 120).success
    pour_env.reset(seed=0)
    assert not _pour_vessel_over(pour_env, 60).success  # opening over the bowl, not tipped enough to pour
    pour_env.reset(seed=0)
    assert not _pour_vessel_over(pour_env, 120, over_target=False).success  # pouring onto the table
    pour_env.reset(seed=0)
    assert not pour_env.task.check(pour_env).success  # the initial scene


def test_open_success_is_the_hinge_angle():
    env = make("open", "train", camera_size=None)
    env.reset(seed=0)
    joint = env.scene.objects["cabinet"].props["joint"]
    adr = env.model.jnt_qposadr[env.joint_id(joint)]
    for deg, expected in ((0, False), (30, False), (50, True)):
        env.data.qpos[adr] = math.radians(deg)
        env._mj.mj_forward(env.model, env.data)
        assert env.task.check(env).success is expected


def test_insert_success_needs_the_marker_inside_and_released():
    env = make("insert", "train", camera_size=None)
    env.reset(seed=0)
    holder = env.scene.objects["holder"]
    T_h = env.pose(holder.name)
    pts = env.local_points(env.scene.objects["marker"])
    upright = rotate_about([0, 1, 0], -math.pi / 2)  # body x (the marker's axis) pointing up
    base = T_h[:3, 3] + [0, 0, holder.props["base_height"] + 0.002]
    _set_free(env, "marker", base - upright @ [pts[:, 0].min(), 0, 0], upright)
    assert env.task.check(env).success
    _set_free(env, "marker", base + [0, 0, 0.2] - upright @ [pts[:, 0].min(), 0, 0], upright)
    assert not env.task.check(env).success  # hovering above the opening
    env.reset(seed=0)
    assert not env.task.check(env).success  # lying on the table


@pytest.mark.slow
@pytest.mark.parametrize("task", ["pour", "open", "insert"])
def test_expert_solves_one_episode(task):
    from uad_lite.robot.demos import run_expert_episode

    env = make(task, "train", camera_size=None)
    result = run_expert_episode(env, seed=0)
    assert result["success"], result["check"]
    assert all(r["position_error_m"] < 0.01 for r in result["reports"])
