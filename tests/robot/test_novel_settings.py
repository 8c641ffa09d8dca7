"""The novel settings keep the functional structure that the demonstrations teach (the paper's rule), with another
look; the novel-instruction objects come from the procedural factory and are in no demonstration."""

import numpy as np
import pytest

from uad_lite.robot import make, objects

NOVEL_INSTRUCTION_KINDS = {"potted plant", "carrot"}


def _hinge(env):
    """The door's hinge in the cabinet's frame: its side (sign of y) and the joint axis that opens it."""
    cab = env.scene.objects["cabinet"]
    axis = env.model.jnt_axis[env.joint_id(cab.props["joint"])]
    return np.sign(cab.props["hinge"][1]), tuple(axis), np.sign(cab.props["handle"][1])


def test_the_novel_cabinet_opens_the_way_the_training_one_does_and_looks_otherwise():
    train, instance = make("open", "train", camera_size=None), make("open", "instance", camera_size=None)
    assert _hinge(instance) == _hinge(train)  # hinge side, opening direction and handle side
    a, b = objects.CABINET, objects.CABINET_B
    assert (a.width, a.height, a.legs) != (b.width, b.height, b.legs)
    assert (a.handle_length, a.handle_radius) != (b.handle_length, b.handle_radius)
    assert a.door_rgba != b.door_rgba and a.body_rgba != b.body_rgba


def _thickness(env, role="item"):
    return float(np.ptp(env.local_points(env.scene.objects[role])[:, 2]))


def test_the_novel_things_to_insert_are_held_like_the_training_marker():
    train = make("insert", "train", camera_size=None)
    for setting in ("instance", "instruction"):
        env = make("insert", setting, camera_size=None)
        # The demonstrations' top-down grasp at the centre holds an object about as thick as their marker ...
        assert abs(_thickness(env) - _thickness(train)) < 0.003, setting
        # ... long enough to stand in the holder, lying along x as the marker does.
        pts = env.local_points(env.scene.objects["item"])
        assert np.ptp(pts[:, 0]) > 0.09 and np.ptp(pts[:, 0]) > 3 * np.ptp(pts[:, 1])
    # The white marker is another look at the training marker's length: its centre of mass, where the
    # demonstrations grasp, lies where theirs does between its ends.
    white = make("insert", "instance", camera_size=None)
    assert white.scene.objects["item"].props["half_length"] == train.scene.objects["item"].props["half_length"]
    colours = [env.model.geom_rgba[env.model.geom(f"marker/{g}").id].tolist() for env in (train, white)
               for g in ("barrel", "cap")]
    assert colours[:2] != colours[2:]


@pytest.mark.parametrize("task", ["pour", "insert"])
def test_novel_instruction_objects_are_procedural_seen_and_in_no_demonstration(task):
    train = make(task, "train", camera_size=None)
    assert not NOVEL_INSTRUCTION_KINDS & {o.kind for o in train.scene.objects.values()}
    env = make(task, "instruction", camera_size=(64, 64))
    env.reset(seed=0)
    novel = env.scene.objects["other"]
    assert novel.kind in NOVEL_INSTRUCTION_KINDS and "seed" in novel.props  # from the factory
    # The instructed part is where the target role is, and the cameras see it.
    later = env.scene.steps[-1].part if task == "pour" else env.scene.steps[0].part
    assert later.startswith("other/")
    seen = [int(m.sum()) for m in env.part_masks(later).values()]
    assert sum(n > 5 for n in seen) >= 2, seen
    env.close()


def test_the_potted_plant_is_a_pour_target_shaped_like_the_training_bowl():
    env, train = make("pour", "instruction", camera_size=None), make("pour", "train", camera_size=None)
    plant, bowl = env.scene.objects["target"], train.scene.objects["target"]
    p, b = plant.props, bowl.props
    assert plant.kind == "potted plant" and p["soil_high"][2] < p["rim_height"]
    assert 0.04 < p["rim_radius"] < p["outer_radius"] and p["base_height"] < p["soil_low"][2]
    # Poured into the way the demonstrations pour into the bowl: about as wide and as high at the rim.
    assert abs(p["outer_radius"] - b["outer_radius"]) < 0.015 and abs(p["rim_height"] - b["rim_height"]) < 0.015
