"""`uad_lite.lift`: maps to 3D points on synthetic depth whose surface is known in closed form."""

import numpy as np
import pytest

import uad_lite
from uad_lite.errors import ConfigError, DepthError, ImageError

K = (100.0, 110.0, 40.0, 30.0)  # fx, fy, cx, cy of an 80 x 60 image
H, W = 60, 80
U, V = np.meshgrid(np.arange(W), np.arange(H))


def tilted_plane(normal=(0.3, -0.2, -1.0), offset=1.0) -> tuple[np.ndarray, np.ndarray]:
    """Depth of the plane n . p = -offset seen by camera K, and the plane's unit normal (toward the camera)."""
    n = np.asarray(normal) / np.linalg.norm(normal)
    rays = np.stack([(U - K[2]) / K[0], (V - K[3]) / K[1], np.ones_like(U, float)], -1)
    return -offset / np.linalg.norm(normal) / (rays @ n), n


def bump(x: int, y: int, width: float = 4.0) -> np.ndarray:
    return np.exp(-((U - x) ** 2 + (V - y) ** 2) / (2 * width ** 2)).astype(np.float32)


def test_the_best_point_and_its_normal_on_a_tilted_plane():
    depth, normal = tilted_plane()
    t = uad_lite.lift(bump(55, 20), depth, K).best()
    assert t.pixel == (55, 20) and t.value == pytest.approx(1.0)
    expected = depth[20, 55] * np.array([(55 - K[2]) / K[0], (20 - K[3]) / K[1], 1.0])
    np.testing.assert_allclose(t.position, expected, atol=1e-6)
    np.testing.assert_allclose(t.normal, normal, atol=1e-5)
    np.testing.assert_allclose(t.approach, -normal, atol=1e-5)
    assert t.normal @ t.position < 0  # toward the camera at the origin


def test_points_values_and_pixels_agree_and_a_3x3_matrix_equals_the_four_numbers():
    depth, _ = tilted_plane()
    m = bump(10, 40)
    lifted = uad_lite.lift(uad_lite.AffordanceMap(m, np.zeros((H, W, 3), np.uint8), "x"), depth, K)
    assert lifted.frame == "camera" and lifted.points.shape == (H * W, 3) and lifted.points.dtype == np.float32
    x, y = lifted.pixels[123]
    assert lifted.values[123] == m[y, x]
    np.testing.assert_allclose(lifted.points[:, 2], depth[lifted.pixels[:, 1], lifted.pixels[:, 0]], rtol=1e-6)
    matrix = uad_lite.camera_matrix(K)
    np.testing.assert_array_equal(uad_lite.depth_to_points(depth, matrix), uad_lite.depth_to_points(depth, K))


def test_a_camera_to_world_pose_moves_points_and_turns_normals():
    depth, normal = tilted_plane()
    angle = np.radians(30)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    T[:3, 3] = [0.5, -0.2, 1.0]
    cam, world = uad_lite.lift(bump(30, 30), depth, K).best(), uad_lite.lift(bump(30, 30), depth, K, T)
    best = world.best()
    assert world.frame == "world"
    np.testing.assert_allclose(best.position, T[:3, :3] @ cam.position + T[:3, 3], atol=1e-5)
    np.testing.assert_allclose(best.normal, T[:3, :3] @ normal, atol=1e-5)
    np.testing.assert_allclose(uad_lite.depth_to_points(depth, K, T)[30, 30], best.position, atol=1e-5)


def test_invalid_depth_is_left_out_and_a_depth_edge_does_not_tilt_the_normal():
    depth, normal = tilted_plane()
    depth = depth.astype(np.float32)
    depth[20, 55] = 0.0             # the map's maximum has no depth: the next best pixel wins
    depth[20, 56] = np.nan
    depth[:, :54] = 0.2             # a box in front, its edge inside the window around the target
    lifted = uad_lite.lift(bump(55, 20), depth, K)
    assert len(lifted.points) == H * W - 2 and not np.isnan(lifted.points).any()
    t = lifted.best()
    assert t.pixel not in [(55, 20), (56, 20)] and abs(t.pixel[0] - 55) + abs(t.pixel[1] - 20) <= 2
    np.testing.assert_allclose(t.normal, normal, atol=1e-4)


def test_millimetre_depth_with_a_scale_and_pixel_centres_at_one_half():
    depth, _ = tilted_plane()
    mm = np.round(depth * 1000).astype(np.uint16)
    points = uad_lite.depth_to_points(mm, K, depth_scale=0.001, pixel_center=0.5)
    np.testing.assert_allclose(points[0, 0], np.array([(0.5 - K[2]) / K[0], (0.5 - K[3]) / K[1], 1.0]) * mm[0, 0] / 1000,
                               rtol=1e-6)


@pytest.mark.parametrize("intrinsics", [(1.0, 2.0, 3.0), np.eye(4), (0.0, 100.0, 40.0, 30.0),
                                        [[100, 1, 40], [0, 100, 30], [0, 0, 1]], (np.nan, 1.0, 1.0, 1.0)])
def test_bad_intrinsics_are_a_config_error(intrinsics):
    with pytest.raises(ConfigError, match="intrinsics"):
        uad_lite.lift(bump(1, 1), tilted_plane()[0], intrinsics)


def test_bad_depth_maps_and_poses_are_typed_errors():
    depth, _ = tilted_plane()
    with pytest.raises(DepthError, match="align depth to the colour image"):
        uad_lite.lift(bump(1, 1), depth[:, :-1], K)
    with pytest.raises(DepthError, match="H x W array of numbers"):
        uad_lite.depth_to_points(np.array([["a"]]), K)
    with pytest.raises(ConfigError, match="the map must be"):
        uad_lite.lift(np.zeros(5), depth, K)
    with pytest.raises(ConfigError, match="depth_scale"):
        uad_lite.lift(bump(1, 1), depth, K, depth_scale=0)
    with pytest.raises(ConfigError, match="rigid transform"):
        uad_lite.lift(bump(1, 1), depth, K, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ConfigError, match="window"):
        uad_lite.lift(bump(1, 1), depth, K).best(window=4)
    with pytest.raises(DepthError, match="no pixel of the map has a valid depth"):
        uad_lite.lift(bump(1, 1), np.zeros_like(depth), K).best()
    lonely = np.full_like(depth, np.nan)
    lonely[5, 5] = 1.0
    with pytest.raises(DepthError, match="too few valid depth points"):
        uad_lite.lift(bump(5, 5), lonely, K).best()
    assert issubclass(DepthError, ImageError)
