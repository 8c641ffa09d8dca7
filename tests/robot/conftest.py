import pytest

from uad_lite.headless import use_headless_gl

use_headless_gl()  # before mujoco is first imported

pytest.importorskip("mujoco")
pytest.importorskip("placo")
pytest.importorskip("gymnasium")


@pytest.fixture(scope="session")
def pour_env():
    """A pour environment without cameras (the controller and success-check tests share it)."""
    from uad_lite.robot import make

    env = make("pour", "train", camera_size=None)
    yield env
    env.close()


@pytest.fixture(scope="session")
def insert_cam_env():
    """An insert environment with tiny cameras and part masks."""
    from uad_lite.robot import make

    env = make("insert", "train", camera_size=(32, 40), part_masks=True, robot_masks=True)
    yield env
    env.close()
