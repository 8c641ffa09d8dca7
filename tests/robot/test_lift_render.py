"""`uad_lite.lift` on MuJoCo renders, whose geometry is known exactly: the open task's cabinet door."""

import numpy as np
import pytest

import uad_lite
from uad_lite.robot import make
from uad_lite.robot.cameras import PIXEL_CENTER, project


@pytest.fixture(scope="module")
def open_env():
    env = make("open", "train", camera_size=(480, 640), part_masks=True)
    yield env
    env.close()


def door_face(env) -> tuple[np.ndarray, np.ndarray]:
    """Centre of the door panel's front face (world frame) and its outward normal: the panel is a box whose
    front looks along its geom frame's -x."""
    g = env.geom_id("cabinet/door")
    R, centre, half = env.data.geom_xmat[g].reshape(3, 3), env.data.geom_xpos[g], env.model.geom_size[g]
    return centre - R[:, 0] * half[0], -R[:, 0]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_rendered_map_lifts_to_the_door_within_5_mm_and_10_degrees(open_env, seed):
    env = open_env
    obs, _ = env.reset(seed=seed)
    pull = env.scene.steps[-1]  # "door of the cabinet -- region to pull open"
    assert pull.part == "cabinet/door"
    face, normal = door_face(env)
    mask = env.part_masks(pull.part)["left"]
    view, info = obs["cameras"]["left"], env.camera_info()["left"]
    K, T = info["intrinsics"], info["extrinsics"]
    # An oracle map of the step's instruction: the door's pixels, highest at the face's centre.
    u, v = project(face[None], K, T)[0]
    rows, cols = np.mgrid[:mask.shape[0], :mask.shape[1]]
    values = mask * np.exp(-((cols + PIXEL_CENTER - u) ** 2 + (rows + PIXEL_CENTER - v) ** 2) / (2 * 20.0 ** 2))
    m = uad_lite.AffordanceMap(values.astype(np.float32), view["rgb"], pull.instruction)

    lifted = uad_lite.lift(m, view["depth"], K, T, pixel_center=PIXEL_CENTER)
    target = lifted.best()
    assert np.linalg.norm(target.position - face) < 0.005
    assert np.degrees(np.arccos(np.clip(target.normal @ normal, -1, 1))) < 10
    # Every lifted pixel of the door lies on the door: inside its box, to within a millimetre.
    g = env.geom_id("cabinet/door")
    R, centre, half = env.data.geom_xmat[g].reshape(3, 3), env.data.geom_xpos[g], env.model.geom_size[g]
    local = (lifted.points[lifted.values > 0] - centre) @ R
    assert len(local) > 1000 and (np.abs(local) <= half + 1e-3).all()
    # The camera-frame answer is the same point seen from the camera.
    in_camera = uad_lite.lift(m, view["depth"], K, pixel_center=PIXEL_CENTER).best()
    np.testing.assert_allclose(T[:3, :3] @ in_camera.position + T[:3, 3], target.position, atol=1e-5)


def test_the_environment_points_are_the_lifted_depth(open_env):
    env = open_env
    obs, _ = env.reset(seed=0)
    for name, view in obs["cameras"].items():
        info = env.camera_info()[name]
        points = uad_lite.depth_to_points(view["depth"], info["intrinsics"], info["extrinsics"], pixel_center=PIXEL_CENTER)
        hit = view["depth"] > 0
        np.testing.assert_array_equal(view["xyz"][hit], points[hit])
        assert (view["xyz"][~hit] == 0).all()
