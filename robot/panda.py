"""The Franka Panda of pybullet_data, loaded into MuJoCo with position actuators and gravity compensation.

MuJoCo reads the URDF once `package://` is resolved and a ``<mujoco><compiler .../></mujoco>`` block asks it to
keep the visual meshes and every link. The URDF has no actuators: each arm joint gets a position actuator, the
gripper one on ``panda_finger_joint1`` (the second finger follows through the ``<mimic>`` equality), and every
robot body is gravity-compensated so the actuators only track.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import tempfile

import numpy as np

from .. import errors
from ..atomic import write_atomic
from ..headless import import_mujoco

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
TCP = "panda_grasptarget"
FINGER_OPEN = 0.04  # metres per finger (8 cm between the pads)
# Elbow up, hand pointing down, fingers closing along world y.
HOME_QPOS = np.array([0.0, -0.35, 0.0, -2.3, 0.0, 1.95, np.pi / 4])

# Stiff enough to hold a 0.5 kg object within a millimetre, critically damped; limits from the URDF efforts.
ARM_KP = np.array([2500.0, 2500.0, 2000.0, 2000.0, 800.0, 800.0, 600.0])
ARM_FORCE = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
GRIPPER_KP = 2000.0
GRIPPER_FORCE = 40.0  # newtons, the actuator's force limit
# Closing aims past the closed limit, so that on any held object (up to 8 cm) the actuator saturates: the grip
# force is GRIPPER_FORCE whatever the object's width, as with the real gripper's force-controlled grasp.
GRIPPER_CLOSE_TARGET = -0.02
# The Franka Hand's fingers move at most 0.1 m/s apart (libfranka's grasp speed limit), 5 cm/s each; the
# controller ramps the actuator's target at this speed. An instant target step slams the fingers shut at ~1 m/s
# in one 50 ms tick, and a thin object a few millimetres off-centre is squeezed out under the pads.
FINGER_SPEED = 0.05  # m/s per finger

HAND_BODIES = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
# Bounding box of the hand's collision hull in the TCP frame (m): what experts keep clear of obstacles.
HAND_BOX_TCP = ((-0.032, -0.105, -0.131), (0.032, 0.105, -0.039))
VISUAL_GROUP = 2  # rendered
COLLISION_GROUP = 3  # hidden from cameras


def urdf_dir() -> str:
    """The pybullet_data folder that holds panda.urdf and its meshes."""
    try:
        import pybullet_data
    except ImportError as e:
        raise errors.ConfigError(f"the robot needs pybullet_data (pip install 'uad-lite[robot]'): {e}") from None
    return os.path.join(pybullet_data.getDataPath(), "franka_panda")


@functools.lru_cache(maxsize=2)
def resolved_urdf(kinematics_only: bool = False) -> str:
    """Path of a copy of panda.urdf whose mesh paths are absolute.

    With `kinematics_only` the copy has no visual or collision elements (the same links, joints and inertias):
    PlaCo needs nothing else and loads it in milliseconds instead of a second.
    """
    folder = urdf_dir()
    with open(os.path.join(folder, "panda.urdf")) as f:
        text = f.read().replace("package://", folder + "/")
    if kinematics_only:
        text = re.sub(r"<(visual|collision)>.*?</\1>", "", text, flags=re.S)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = os.path.join(tempfile.gettempdir(), f"uad_lite_panda_{digest}.urdf")
    if not os.path.exists(path):  # written once per content, atomically
        write_atomic(path, text)
    return path


def _mujoco_urdf_text() -> str:
    with open(resolved_urdf()) as f:
        text = f.read()
    block = '<mujoco><compiler strippath="false" discardvisual="false" fusestatic="false"/></mujoco>'
    return re.sub(r"(<robot[^>]*>)", r"\1" + block, text, count=1)


def panda_spec():
    """A fresh `mujoco.MjSpec` of the actuated Panda, base at the origin of its own world."""
    mujoco = import_mujoco()

    spec = mujoco.MjSpec.from_string(_mujoco_urdf_text())
    for body in spec.bodies:
        if body.name.startswith("panda_"):
            body.gravcomp = 1.0
    for geom in spec.geoms:
        visual = geom.contype == 0 and geom.conaffinity == 0
        geom.group = VISUAL_GROUP if visual else COLLISION_GROUP
        if geom.parent.name in HAND_BODIES:  # their visual OBJs render with missing faces: show the hulls
            geom.group = COLLISION_GROUP if visual else VISUAL_GROUP
            geom.rgba = [0.25, 0.25, 0.27, 1] if "finger" in geom.parent.name else [0.92, 0.92, 0.92, 1]
        if not visual and "finger" in geom.parent.name:
            geom.condim = 4  # torsional friction: a held object does not spin about the closing axis
            geom.friction = [1.5, 0.02, 0.001]
    for name in ARM_JOINTS + FINGER_JOINTS:
        joint = spec.joint(name)
        joint.armature = 0.1 if name in ARM_JOINTS else 0.01
        joint.damping = [2.0 if name in ARM_JOINTS else 5.0, 0, 0]
    for name, kp, force in zip(ARM_JOINTS, ARM_KP, ARM_FORCE):
        act = spec.add_actuator(name=f"act_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=float(kp), dampratio=1.0, inheritrange=True)
        act.forcerange = [-force, force]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    grip = spec.add_actuator(name="act_gripper", target=FINGER_JOINTS[0], trntype=mujoco.mjtTrn.mjTRN_JOINT)
    grip.set_to_position(kp=GRIPPER_KP, dampratio=1.0)
    grip.ctrlrange = [GRIPPER_CLOSE_TARGET, FINGER_OPEN]
    grip.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    grip.forcerange = [-GRIPPER_FORCE, GRIPPER_FORCE]
    grip.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    for eq in spec.equalities:  # the mimic coupling, stiff so that the fingers close symmetrically
        eq.solref = [0.005, 1.0]
    return spec
