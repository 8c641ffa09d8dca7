import numpy as np
import pytest

from uad_lite.errors import ConfigError
from uad_lite.robot import make
from uad_lite.robot.cameras import depth_to_world, mirror_order, project


def test_reset_is_deterministic_by_seed(pour_env):
    obs_a, info_a = pour_env.reset(seed=3)
    qpos_a = pour_env.data.qpos.copy()
    obs_b, info_b = pour_env.reset(seed=3)
    assert info_a["layout"] == info_b["layout"]
    assert np.array_equal(qpos_a, pour_env.data.qpos)
    assert np.array_equal(obs_a["proprio"], obs_b["proprio"])
    _, info_c = pour_env.reset(seed=4)
    assert info_c["layout"] != info_a["layout"]


def test_settings_draw_different_layouts_for_the_same_seed():
    train = make("pour", "train", camera_size=None)
    pose_ = make("pour", "pose", camera_size=None)
    assert train.reset(seed=0)[1]["layout"] != pose_.reset(seed=0)[1]["layout"]


def test_arrangement_option_fixes_the_swap_and_keeps_the_rest_of_the_layout(pour_env):
    _, drawn = pour_env.reset(seed=5)
    natural = int(drawn["layout"]["swapped"])
    assert pour_env.reset(seed=5, options={"arrangement": natural})[1]["layout"] == drawn["layout"]
    other = pour_env.reset(seed=5, options={"arrangement": 1 - natural})[1]["layout"]
    assert other["swapped"] == (not drawn["layout"]["swapped"])
    assert other["vessel"] == drawn["layout"]["vessel"]  # the same draws, the containers' slots exchanged
    assert np.allclose(np.abs(other["bowl"][1]), np.abs(drawn["layout"]["other"][1]), atol=0.061)
    assert np.sign(other["bowl"][1]) == np.sign(drawn["layout"]["other"][1])
    for bad in (2, -1, True, "0", 0.0):
        with pytest.raises(ConfigError, match="arrangements 0..1"):
            pour_env.reset(seed=5, options={"arrangement": bad})


def test_a_task_without_arrangements_takes_only_arrangement_zero():
    env = make("open", "train", camera_size=None)
    assert env.reset(seed=1, options={"arrangement": 0})[1]["layout"] == env.reset(seed=1)[1]["layout"]
    with pytest.raises(ConfigError, match="arrangements 0..0"):
        env.reset(seed=1, options={"arrangement": 1})


def test_observation_matches_spaces(insert_cam_env):
    env = insert_cam_env
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert set(obs["cameras"]) == {"front", "left", "right"}
    view = obs["cameras"]["front"]
    assert view["rgb"].shape == (32, 40, 3) and view["rgb"].dtype == np.uint8
    assert view["depth"].shape == (32, 40) and view["xyz"].shape == (32, 40, 3)
    assert obs["proprio"].shape == (9,)
    assert obs["instruction"] == info["instruction"] == "body of the marker -- region to grasp and lift"
    assert obs["step"] == 0
    assert any(v["part_mask"].any() for v in obs["cameras"].values())  # the marker is in view
    assert any(v["robot_mask"].any() for v in obs["cameras"].values())  # so is the arm
    assert not any((v["robot_mask"] & v["part_mask"]).any() for v in obs["cameras"].values())
    assert env.action_space.contains(env.action_space.sample())


@pytest.mark.parametrize("task", ["pour", "open", "insert"])
def test_mirror_order_pairs_each_camera_with_its_mirror_image(task):
    env = make(task, "train", camera_size=(12, 16))
    env.reset(seed=0)
    names = list(env.camera_names)
    order = mirror_order(env.task.cameras, names)
    if task == "insert":  # its cameras look at y = 0.05: no camera is another's mirror image in y = 0
        assert order is None
        return
    assert order == {"pour": [0, 2, 1], "open": [1, 0]}[task]
    info = env.camera_info()
    points = {n: depth_to_world(np.ones((12, 16), np.float32), info[n]["intrinsics"], info[n]["extrinsics"])
              for n in names}
    for name, j in zip(names, order):  # each pixel's point, mirrored, is the mirror camera's left-right flipped pixel's
        np.testing.assert_allclose(points[name] * [1, -1, 1], points[names[j]][:, ::-1], atol=1e-5)


def test_point_cloud_is_consistent_with_the_cameras(insert_cam_env):
    env = insert_cam_env
    obs, _ = env.reset(seed=0)
    info = env.camera_info()
    for name, view in obs["cameras"].items():
        K, T = info[name]["intrinsics"], info[name]["extrinsics"]
        v, u = 20, 13
        uv = project(view["xyz"][v, u][None], K, T)[0]
        assert np.allclose(uv, [u + 0.5, v + 0.5], atol=1e-3)
        seen = view["xyz"][view["depth"] > 0]
        assert len(seen) > 0.5 * view["depth"].size
        assert seen[:, 2].min() > -0.003  # nothing is seen below the table top (z = 0)
        assert np.all(view["xyz"][view["depth"] == 0] == 0)
    # the marker's mask pixels are where the marker is
    marker = env.pose("marker")[:3, 3]
    seen = [obs["cameras"][n]["xyz"][m] for n, m in env.part_masks().items() if m.any()]
    assert seen
    for xyz in seen:
        assert np.linalg.norm(xyz.mean(0)[:2] - marker[:2]) < 0.05


def test_bad_action_and_names_raise_typed_errors(pour_env):
    pour_env.reset(seed=0)
    with pytest.raises(ConfigError):
        pour_env.step([0.0, 1.0])
    with pytest.raises(ConfigError):
        pour_env.step([np.nan] * 7)
    with pytest.raises(ConfigError):
        make("stack", "train")
    with pytest.raises(ConfigError):
        make("open", "instruction")


@pytest.mark.parametrize("task", ["pour", "open", "insert"])
def test_registered_gymnasium_ids_pass_the_checker(task):
    import warnings

    import gymnasium
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(f"uad_lite/{task.capitalize()}-v0", camera_size=(24, 32), render_mode="rgb_array")
    assert env.action_space == gymnasium.spaces.Box(-1.0, 1.0, shape=(7,), dtype=np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every complaint of the checker is a warning: none may be raised
        check_env(env.unwrapped)
    env.close()


def test_normalised_actions_carry_out_the_expert():
    import gymnasium

    env = gymnasium.make("uad_lite/Pour-v0", camera_size=None)
    raw = env.unwrapped
    env.reset(seed=0)
    for action in raw.task.expert(raw):
        normalized = raw.normalize_action(action)
        assert env.action_space.contains(normalized)
        _, reward, terminated, truncated, info = env.step(normalized)
        if terminated or truncated:
            break
    assert terminated and reward == 1.0 and info["success"]
