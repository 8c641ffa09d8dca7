import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from uad_lite import errors
from uad_lite.robot.policy.observations import (DEPTH_SCALE_M, BackboneViews, ObservationEncoder,
                                                 geometry_channels, proprio_features, visual_input)

LOW, HIGH = (0.0, -0.5, 0.0), (1.0, 0.5, 0.5)


def test_geometry_channels_clip_xyz_and_zero_out_of_bound_depth():
    depth = np.array([[[1.0, 1.2, 0.0, 0.8]]], np.float32)  # (V=1, H=1, W=4)
    xyz = np.array([[[[0.5, 0.0, 0.25],      # the workspace centre
                      [1.0, 0.5, 0.5],       # its far corner
                      [0.0, 0.0, 0.0],       # no return
                      [2.0, -1.0, -0.1]]]], np.float32)  # outside on every axis
    geom, valid = geometry_channels(depth, xyz, LOW, HIGH)
    assert geom.shape == (1, 4, 1, 4) and geom.dtype == np.float32
    assert valid.tolist() == [[[True, True, False, False]]]
    np.testing.assert_allclose(geom[0, 0, 0], [1.0 / DEPTH_SCALE_M, 1.2 / DEPTH_SCALE_M, 0.0, 0.0])
    np.testing.assert_allclose(geom[0, 1:, 0, 0], [0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(geom[0, 1:, 0, 1], [1, 1, 1])
    np.testing.assert_allclose(geom[0, 1:, 0, 3], [1, -1, -1])  # clipped to the box, then normalised
    assert np.abs(geom[:, 1:]).max() <= 1.0


def test_proprio_features_normalise_position_and_encode_rotation():
    R = Rotation.from_euler("z", 30, degrees=True)
    x, y, z, w = R.as_quat()
    feats = proprio_features(np.array([0.5, 0.5, 0.0, w, x, y, z, 0.04, 1.0]), LOW, HIGH)
    assert feats.shape == (11,)
    np.testing.assert_allclose(feats[:3], [0.0, 1.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(feats[3:9].reshape(2, 3).T, R.as_matrix()[:, :2], atol=1e-6)
    np.testing.assert_allclose(feats[9:], [0.5, 1.0])


def test_visual_inputs_are_in_minus_one_one():
    rgb = np.random.default_rng(0).integers(0, 256, (2, 4, 5, 3), dtype=np.uint8)
    v = visual_input("rgb", rgb=rgb)
    assert v.shape == (2, 3, 4, 5) and v.min() >= -1 and v.max() <= 1
    np.testing.assert_allclose(v[1, 2, 3, 4], rgb[1, 3, 4, 2] / 127.5 - 1)
    mask = np.zeros((2, 4, 5), bool)
    mask[0, 1, 1] = True
    m = visual_input("oracle", part_mask=mask)
    assert m.shape == (2, 1, 4, 5) and set(np.unique(m)) == {-1.0, 1.0} and m[0, 0, 1, 1] == 1
    aff = np.full((2, 4, 5), 0.1, np.float32)
    aff[1, 2, 2], aff[0, 0, 0], aff[0, 3, 3] = 0.2, 0.9, 0.8
    robot, valid = np.zeros((2, 4, 5), bool), np.ones((2, 4, 5), bool)
    robot[0, 0, 0], valid[0, 3, 3] = True, False  # the two strongest responses: on the arm, outside the box
    a = visual_input("affordance", affordance=aff, robot_mask=robot, valid=valid)
    assert a.shape == (2, 1, 4, 5)
    assert a[0, 0, 0, 0] == a[0, 0, 3, 3] == -1  # cleared
    assert a[1, 0, 2, 2] == 1 and a.max() == 1  # scaled to the strongest remaining response over the views
    np.testing.assert_allclose(a[0, 0, 1, 1], 2 * 0.1 / 0.2 - 1, atol=1e-6)
    empty = visual_input("affordance", affordance=np.zeros((2, 4, 5)), robot_mask=robot, valid=valid)
    assert (empty == -1).all()  # an empty map is not blown up
    with pytest.raises(errors.ConfigError):
        visual_input("depth", rgb=rgb)


def test_backbone_views_give_maps_and_features(tiny_bundle):
    import uad_lite

    model = uad_lite.load(tiny_bundle.path)
    rgb = np.random.default_rng(1).integers(0, 256, (2, 32, 48, 3), dtype=np.uint8)
    out = BackboneViews(model)(rgb, "grasp the marker")
    assert out["affordance"].shape == (2, 32, 48)
    assert 0 <= out["affordance"].min() and out["affordance"].max() <= 1
    single = model.affordance(rgb[1]).query("grasp the marker").array
    np.testing.assert_allclose(out["affordance"][1], single, atol=1e-6)  # the runtime's own map
    assert out["dinov2"].shape[:2] == (2, model.features(rgb[0]).features.shape[1])
    with pytest.raises(errors.InstructionError):
        BackboneViews(model)(rgb, "   ")


def test_encoder_on_a_real_observation(insert_cam_env):
    obs, _ = insert_cam_env.reset(seed=3)
    ws = insert_cam_env.task.workspace
    x = ObservationEncoder("oracle", insert_cam_env.camera_names, ws.low, ws.high)(obs)
    v = len(insert_cam_env.camera_names)
    assert x["visual"].shape == (1, v, 1, 32, 40) and x["geom"].shape == (1, v, 4, 32, 40)
    assert x["proprio"].shape == (1, 11) and x["step"].tolist() == [0]
    assert x["valid"].any() and not x["valid"].all()  # objects and arm inside the box, the table below it
    marker = x["visual"][0, :, 0] > 0
    assert (marker & x["valid"][0]).sum() > 0  # the step's part lies among the candidate points
    with pytest.raises(errors.ConfigError):
        ObservationEncoder("affordance", insert_cam_env.camera_names, ws.low, ws.high)


def test_affordance_encoder_clears_the_robot(insert_cam_env, tiny_bundle):
    import uad_lite

    obs, _ = insert_cam_env.reset(seed=3)
    ws = insert_cam_env.task.workspace
    model = uad_lite.load(tiny_bundle.path)
    enc = ObservationEncoder("affordance", insert_cam_env.camera_names, ws.low, ws.high, model)
    x = enc(obs)
    robot = np.stack([obs["cameras"][c]["robot_mask"] for c in insert_cam_env.camera_names]).astype(bool)
    assert robot.any() and (x["visual"][0, :, 0][robot] == -1).all()
    assert (x["visual"][0, :, 0][~x["valid"][0]] == -1).all() and x["visual"].max() == 1
    for view in obs["cameras"].values():
        del view["robot_mask"]
    with pytest.raises(errors.ConfigError, match="robot_masks=True"):
        enc(obs)
