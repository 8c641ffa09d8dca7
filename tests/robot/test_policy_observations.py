import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from uad_lite import errors
from uad_lite.robot.policy.observations import (CROP_FILL, CROP_SIZE, DEPTH_SCALE_M, MIN_OBJECT_PIXELS,
                                                 OBSERVATION_KINDS, BackboneViews, Frame, ObservationEncoder,
                                                 geometry_channels, object_boxes, observation_kind, proprio_features)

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
    robot, valid = np.zeros((2, 4, 5), bool), np.ones((2, 4, 5), bool)
    mask = np.zeros((2, 4, 5), bool)
    mask[0, 1, 1] = True
    frame = Frame(rgb, valid, np.zeros((2, 4, 5, 3)), "x", robot_mask=robot, part_mask=mask)
    v = OBSERVATION_KINDS["rgb"].encode(frame, None)
    assert v.shape == (2, 3, 4, 5) and v.min() >= -1 and v.max() <= 1
    np.testing.assert_allclose(v[1, 2, 3, 4], rgb[1, 3, 4, 2] / 127.5 - 1)
    m = OBSERVATION_KINDS["oracle"].encode(frame, None)
    assert m.shape == (2, 1, 4, 5) and set(np.unique(m)) == {-1.0, 1.0} and m[0, 0, 1, 1] == 1
    assert OBSERVATION_KINDS["geometry"].encode(frame, None).shape == (2, 0, 4, 5)
    aff = np.full((2, 4, 5), 0.1, np.float32)
    aff[1, 2, 2], aff[0, 0, 0], aff[0, 3, 3] = 0.2, 0.9, 0.8
    robot[0, 0, 0], valid[0, 3, 3] = True, False  # the two strongest responses: on the arm, outside the box
    a = OBSERVATION_KINDS["affordance"].encode(frame, aff)
    assert a.shape == (2, 1, 4, 5)
    assert a[0, 0, 0, 0] == a[0, 0, 3, 3] == -1  # cleared
    assert a[0, 0, 1, 1] == a[0, 0, 0, 1] == -1  # and so is the arm's one-pixel rim
    assert a[1, 0, 2, 2] == 1 and a.max() == 1  # scaled to the strongest remaining response over the views
    np.testing.assert_allclose(a[0, 0, 2, 2], 2 * 0.1 / 0.2 - 1, atol=1e-6)
    empty = OBSERVATION_KINDS["affordance"].encode(frame, np.zeros((2, 4, 5)))
    assert (empty == -1).all()  # an empty map is not blown up
    with pytest.raises(errors.ConfigError, match="unknown observation 'depth'.*affordance, rgb, dinov2"):
        observation_kind("depth")


def test_the_kinds_table_says_what_each_needs():
    assert list(OBSERVATION_KINDS) == ["affordance", "rgb", "dinov2", "oracle", "geometry"]
    assert [k.name for k in OBSERVATION_KINDS.values() if k.needs_model] == ["affordance", "dinov2"]
    assert {k.name: k.channels for k in OBSERVATION_KINDS.values()} == \
        {"affordance": 1, "rgb": 3, "dinov2": 3, "oracle": 1, "geometry": 0}
    assert [k.name for k in OBSERVATION_KINDS.values() if k.backbone_only] == ["dinov2"]
    assert observation_kind(OBSERVATION_KINDS["rgb"]) is OBSERVATION_KINDS["rgb"]


def test_object_boxes_split_objects_where_their_points_jump():
    objects = np.zeros((40, 60), bool)
    points = np.zeros((40, 60, 3))
    points[..., 0] = np.arange(60) * 0.005  # 5 mm per pixel, as on a surface facing the camera
    points[..., 1] = np.arange(40)[:, None] * 0.005
    objects[10:14, 20:30] = True  # a 4 x 10 object
    objects[10:14, 30:36] = True  # touching it in the image, but 10 cm behind it: another object
    points[10:14, 30:36, 2] = 0.1
    objects[30:33, 50:52] = True  # 6 pixels: still an object
    objects[2, 2] = objects[2, 3] = True  # a speck
    boxes = sorted(object_boxes(objects, points))
    assert MIN_OBJECT_PIXELS == 6 and len(boxes) == 3
    assert boxes[0] == (2, 15, int(np.ceil(10 / CROP_FILL)))  # centred on the object, its width filling CROP_FILL
    assert boxes[1] == (6, 27, 12)
    assert boxes[2] == (28, 48, 6)
    objects[10:14, 30:36], points[10:14, 30:36, 2] = True, 0.0  # the same pixels at the same depth: one object
    assert sorted(object_boxes(objects, points))[0] == (-4, 12, 32)  # reaching past the top edge
    assert object_boxes(np.zeros((8, 8), bool), np.zeros((8, 8, 3))) == []


def test_per_object_maps_are_the_runtime_maps_of_each_crop(tiny_bundle):
    import uad_lite
    from PIL import Image

    model = uad_lite.load(tiny_bundle.path)
    rgb = np.random.default_rng(1).integers(0, 256, (2, 48, 64, 3), dtype=np.uint8)
    objects = np.zeros((2, 48, 64), bool)
    objects[0, 20:30, 28:36] = True  # a 10 x 8 blob: a 20-pixel crop at (15, 22)
    points = np.zeros((2, 48, 64, 3))
    out = BackboneViews(model).affordance(rgb, objects, points, "handle of the mug -- region to grasp")
    assert out.shape == (2, 48, 64) and out.dtype == np.float32
    assert (out[1] == 0).all()  # no object, no map
    crop = np.asarray(Image.fromarray(rgb[0, 15:35, 22:42]).resize((CROP_SIZE, CROP_SIZE), Image.BICUBIC))
    expected = model.affordance(crop).query("handle of the mug -- region to grasp").array
    expected = np.asarray(Image.fromarray(expected).resize((20, 20), Image.BILINEAR))
    np.testing.assert_allclose(out[0, 15:35, 22:42], expected, atol=1e-6)
    assert (out[0, :15] == 0).all() and (out[0, :, 42:] == 0).all()
    assert 0 <= out.min() and out.max() <= 1
    feats = BackboneViews(model).dinov2(rgb)
    np.testing.assert_allclose(feats[1], model.features(rgb[1]).features[0], atol=1e-6)  # whole frames
    with pytest.raises(errors.InstructionError):
        BackboneViews(model).affordance(rgb, objects, points, "   ")


def test_crops_reaching_past_the_image_are_padded_and_clipped(tiny_bundle):
    import uad_lite

    model = uad_lite.load(tiny_bundle.path)
    rgb = np.random.default_rng(2).integers(0, 256, (1, 32, 32, 3), dtype=np.uint8)
    objects = np.zeros((1, 32, 32), bool)
    objects[0, 0:6, 26:32] = True  # in the corner: its 12-pixel crop reaches 3 pixels past two edges
    points = np.zeros((1, 32, 32, 3))
    out = BackboneViews(model).affordance(rgb, objects, points, "rim of the cup -- region to drink from")
    assert out[0, :9, 23:].min() > 0 and (out[0, 9:] == 0).all() and (out[0, :, :23] == 0).all()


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


def test_without_robot_votes_the_robots_pixels_do_not_vote(insert_cam_env):
    obs, _ = insert_cam_env.reset(seed=3)
    ws, names = insert_cam_env.task.workspace, insert_cam_env.camera_names
    both = ObservationEncoder("oracle", names, ws.low, ws.high)(obs)
    scene = ObservationEncoder("oracle", names, ws.low, ws.high, robot_votes=False)(obs)
    robot = np.stack([obs["cameras"][c]["robot_mask"] for c in names]).astype(bool)
    assert (both["valid"][0] & robot).any() and not (scene["valid"][0] & robot).any()
    assert (scene["valid"] <= both["valid"]).all() and scene["valid"].any()
    np.testing.assert_array_equal(scene["geom"], both["geom"])  # the robot stays in the input
    for view in obs["cameras"].values():
        del view["robot_mask"]
    with pytest.raises(errors.ConfigError, match="robot_masks=True"):
        ObservationEncoder("oracle", names, ws.low, ws.high, robot_votes=False)(obs)


def test_affordance_encoder_clears_the_robot(tiny_bundle):
    import uad_lite
    from uad_lite.robot import make

    env = make("insert", "train", camera_size=(96, 96), robot_masks=True)  # big enough for per-object crops
    obs, _ = env.reset(seed=3)
    ws = env.task.workspace
    model = uad_lite.load(tiny_bundle.path)
    enc = ObservationEncoder("affordance", env.camera_names, ws.low, ws.high, model)
    x = enc(obs)
    robot = np.stack([obs["cameras"][c]["robot_mask"] for c in env.camera_names]).astype(bool)
    env.close()
    assert robot.any() and (x["visual"][0, :, 0][robot] == -1).all()
    assert (x["visual"][0, :, 0][~x["valid"][0]] == -1).all() and x["visual"].max() == 1
    for view in obs["cameras"].values():
        del view["robot_mask"]
    with pytest.raises(errors.ConfigError, match="robot_masks=True"):
        enc(obs)
