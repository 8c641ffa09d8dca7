"""`PandaTaskEnv`: a Gymnasium environment of one task in one setting, driven by keyframe actions.

Action: ``[x, y, z, rx, ry, rz, gripper]``, the TCP target position (m, world frame), its orientation as a
rotation vector (rad) and the gripper command (>= 0.5 closes). Each `step` executes one keyframe through
`KeyframeController` and lets the objects come to rest. With ``normalized_actions=True`` (the registered
Gymnasium ids ``uad_lite/Pour-v0``, ``uad_lite/Open-v0``, ``uad_lite/Insert-v0``) the action space is
[-1, 1]^7, mapped linearly onto the workspace, [-pi, pi] and the gripper's [0, 1]; `normalize_action`
converts a world action (an expert's) into it.

Observation (a dict): ``proprio`` = TCP position, TCP quaternion (w, x, y, z), finger opening (m), gripper
command; ``step`` = index of the current keyframe step; ``instruction`` = that step's language instruction;
and, when cameras are on, ``cameras[name]`` with ``rgb`` (H x W x 3 uint8), ``depth`` (H x W float32, m; 0 where
no surface was hit), ``xyz`` (H x W x 3 float32, world frame; 0 there too), with ``part_masks=True`` ``part_mask``
(H x W int8: pixels of the object part the current step is about) and with ``robot_masks=True`` ``robot_mask``
(H x W int8: pixels of the robot itself, as a real robot knows them from its joint angles and meshes). The masks
come from one segmentation pass per camera, rendered only when one of them is asked for. Camera intrinsics and
extrinsics are in `camera_info()`.
"""

from __future__ import annotations

import copy
import string
import warnings

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import errors
from ..headless import import_mujoco
from . import cameras as cam
from . import geometry, objects, panda
from .controller import KeyframeController
from .tasks import get_task
from .tasks.base import Step

OVERVIEW = cam.CameraSpec("overview", eye=(1.45, -1.0, 0.95), target=(0.4, 0.0, 0.15), fovy=45)
REACH_M = 1.5  # bound on the TCP's coordinates: the Panda reaches about 1.1 m from its base at the origin
_CHARSET = string.ascii_letters + string.digits + " '-,."


class PandaTaskEnv(gym.Env):
    """A Franka Panda on a table with the objects of `task` (pour, open, insert) in `setting`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task: str = "pour", setting: str = "train", camera_size: tuple[int, int] | None = (224, 224),
                 part_masks: bool = False, robot_masks: bool = False, render_mode: str | None = None,
                 render_size: tuple[int, int] = (240, 320), normalized_actions: bool = False):
        mujoco = import_mujoco()

        self._mj = mujoco
        self.task = get_task(task)
        self.task.check_setting(setting)
        if render_mode not in (None, "rgb_array"):
            raise errors.ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if (part_masks or robot_masks) and camera_size is None:
            raise errors.ConfigError("part_masks and robot_masks need cameras (camera_size)")
        self.setting, self.render_mode = setting, render_mode
        self.with_part_masks, self.with_robot_masks = part_masks, robot_masks
        self.render_size = tuple(render_size)
        spec = panda.panda_spec()
        spec.option.timestep = 0.002
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = 10
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.visual.quality.shadowsize = 0
        spec.visual.global_.offwidth = max(640, render_size[1], (camera_size or (0, 0))[1])
        spec.visual.global_.offheight = max(480, render_size[0], (camera_size or (0, 0))[0])
        spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
        spec.worldbody.add_light(pos=[0.4, 0.0, 1.5], dir=[0, 0, -1], castshadow=False, diffuse=[0.55, 0.55, 0.55])
        objects.add_table(spec)
        for c in self.task.cameras + (OVERVIEW,):
            c.add_to(spec)
        self.scene = self.task.build(spec, setting)
        with warnings.catch_warnings():  # two of the URDF's visual OBJ files lack texture coordinates
            warnings.filterwarnings("ignore", message=".*texture coordinate.*")
            self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.controller = KeyframeController(self.model, self.data, self.task.workspace)
        self.camera_names = [c.name for c in self.task.cameras]
        self.camera_size = camera_size
        self._rig = self._viewer = None
        self._local_points = {o.name: self._points_in_root_frame(o) for o in self.scene.objects.values()}
        self.step_index = 0
        self.last_keyframe = None  # the KeyframeReport of the latest step (with its wall time)
        self.layout: dict = {}
        self._part_geoms = {}
        robot_root = self.body_id("panda_link0")
        self._robot_geoms = np.flatnonzero(self.model.body_rootid[self.model.geom_bodyid] == robot_root)
        self.world_action_space = spaces.Box(
            low=np.array([*self.task.workspace.low, -np.pi, -np.pi, -np.pi, 0.0], dtype=np.float32),
            high=np.array([*self.task.workspace.high, np.pi, np.pi, np.pi, 1.0], dtype=np.float32))
        self.normalized_actions = normalized_actions
        self.action_space = (spaces.Box(-1.0, 1.0, shape=(7,), dtype=np.float32) if normalized_actions
                             else self.world_action_space)
        # Finite bounds: the TCP within the arm's reach of its base, the finger opening within its joint
        # range's width either side of it (the limits are soft: a hard push drives the fingers past them; a
        # random action in the checker reached -0.045 m), depth within the far plane, points within it
        # around the cameras.
        far = float(self.model.vis.map.zfar * self.model.stat.extent)
        span = 2 * far + max(float(np.abs(c.eye).max()) for c in self.task.cameras)
        fingers = [self.joint_id(j) for j in panda.FINGER_JOINTS]
        opening = float(np.ptp(self.model.jnt_range[fingers], axis=1).sum())
        proprio_high = np.array([REACH_M] * 3 + [1.0] * 4 + [2 * opening, 1.0], dtype=np.float32)
        proprio_low = np.array([-REACH_M] * 3 + [-1.0] * 4 + [-opening, 0.0], dtype=np.float32)
        obs = {"proprio": spaces.Box(proprio_low, proprio_high, dtype=np.float32),
               "step": spaces.Discrete(self.task.max_keyframes + 1),
               "instruction": spaces.Text(max_length=96, charset=_CHARSET)}
        if camera_size is not None:
            h, w = camera_size
            per = {"rgb": spaces.Box(0, 255, shape=(h, w, 3), dtype=np.uint8),
                   "depth": spaces.Box(0, far, shape=(h, w), dtype=np.float32),
                   "xyz": spaces.Box(-span, span, shape=(h, w, 3), dtype=np.float32)}
            if part_masks:
                per["part_mask"] = spaces.MultiBinary((h, w))
            if robot_masks:
                per["robot_mask"] = spaces.MultiBinary((h, w))
            obs["cameras"] = spaces.Dict({n: spaces.Dict(dict(per)) for n in self.camera_names})
        self.observation_space = spaces.Dict(obs)

    # -- simulator access used by tasks -----------------------------------------------------------------------
    def body_id(self, name: str) -> int:
        return self._mj.mj_name2id(self.model, self._mj.mjtObj.mjOBJ_BODY, name)

    def joint_id(self, name: str) -> int:
        return self._mj.mj_name2id(self.model, self._mj.mjtObj.mjOBJ_JOINT, name)

    def geom_id(self, name: str) -> int:
        return self._mj.mj_name2id(self.model, self._mj.mjtObj.mjOBJ_GEOM, name)

    def pose(self, body: str) -> np.ndarray:
        """World pose (4x4) of a body."""
        i = self.body_id(body)
        return geometry.pose(self.data.xpos[i], self.data.xmat[i].reshape(3, 3))

    def place(self, obj: objects.SceneObject, position, quat) -> None:
        """Put an object's root body at a world pose (free joint: qpos; fixed body: model.body_pos/quat)."""
        i = self.body_id(obj.name)
        if obj.free:
            adr = self.model.jnt_qposadr[self.model.body_jntadr[i]]
            self.data.qpos[adr:adr + 3] = position
            self.data.qpos[adr + 3:adr + 7] = quat
            dof = self.model.jnt_dofadr[self.model.body_jntadr[i]]
            self.data.qvel[dof:dof + 6] = 0
        else:
            self.model.body_pos[i] = position
            self.model.body_quat[i] = quat

    def local_points(self, obj: objects.SceneObject) -> np.ndarray:
        """Points on the collision surface of `obj`, in its root body frame (for extents and openings)."""
        return self._local_points[obj.name]

    def joint_angle(self, name: str) -> float:
        return float(self.data.qpos[self.model.jnt_qposadr[self.joint_id(name)]])

    def in_contact(self, body_a: str, bodies_b: tuple[str, ...]) -> bool:
        """Does any geom of body `body_a`'s subtree touch a geom of one of `bodies_b`?"""
        a = self.body_id(body_a)
        b = {self.body_id(n) for n in bodies_b}
        root = self.model.body_rootid
        for c in self.data.contact[: self.data.ncon]:
            b1, b2 = self.model.geom_bodyid[c.geom1], self.model.geom_bodyid[c.geom2]
            if (root[b1] == a and b2 in b) or (root[b2] == a and b1 in b):
                return True
        return False

    def _points_in_root_frame(self, obj: objects.SceneObject) -> np.ndarray:
        m = self.model
        scratch = self._mj.MjData(m)
        self._mj.mj_forward(m, scratch)  # every object root sits at the world origin in qpos0
        root = self.body_id(obj.name)
        pts = []
        for g in range(m.ngeom):
            if m.body_rootid[m.geom_bodyid[g]] != root or not (m.geom_contype[g] or m.geom_conaffinity[g]):
                continue
            if m.geom_bodyid[g] != root and m.body_jntnum[m.geom_bodyid[g]]:
                continue  # moving parts (doors) are not part of the rigid outline
            pts.append(_geom_surface_points(m, scratch, g))
        T = geometry.pose(scratch.xpos[root], scratch.xmat[root].reshape(3, 3))
        P = np.concatenate(pts)
        return (P - T[:3, 3]) @ T[:3, :3]

    # -- Gym API ----------------------------------------------------------------------------------------------
    @property
    def current_step(self) -> Step:
        steps = self.scene.steps
        return steps[min(self.step_index, len(steps) - 1)]

    @property
    def instruction(self) -> str:
        return self.current_step.instruction

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Gymnasium reset; ``options={"arrangement": k}`` fixes the task's discrete layout choice (see
        `Task.arrangements`: pour and insert swap two objects' places) instead of drawing it."""
        arrangement = (options or {}).get("arrangement")
        if arrangement is not None and (isinstance(arrangement, bool) or not isinstance(arrangement, (int, np.integer))
                                        or not 0 <= arrangement < self.task.arrangements):
            raise errors.ConfigError(f"task {self.task.name!r} has arrangements 0..{self.task.arrangements - 1}, "
                                     f"got {arrangement!r}")
        super().reset(seed=None if seed is None else int(seed) * len(self.task.settings)
                      + self.task.settings.index(self.setting))
        self._mj.mj_resetData(self.model, self.data)
        self.controller.reset()
        self.layout = self.task.randomize(self, self.np_random, arrangement)
        self._mj.mj_forward(self.model, self.data)
        for _ in range(10):  # let the objects settle on the table
            self.controller.tick()
        self.step_index = 0
        return self._observation(), self._info()

    def normalize_action(self, action) -> np.ndarray:
        """A world action ``[x, y, z, rx, ry, rz, gripper]`` in the normalised [-1, 1]^7 action space."""
        low, high = self.world_action_space.low, self.world_action_space.high
        return (2 * (np.asarray(action, np.float64) - low) / (high - low) - 1).astype(np.float32)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (7,) or not np.all(np.isfinite(a)):
            raise errors.ConfigError(f"an action is 7 finite numbers [x, y, z, rx, ry, rz, gripper], got {action!r}")
        if self.normalized_actions:
            low, high = self.world_action_space.low, self.world_action_space.high
            a = low + (np.clip(a, -1.0, 1.0) + 1) / 2 * (high - low)
        target, close = geometry.action_to_pose(a)
        report = self.last_keyframe = self.controller.execute(target, close)
        self._settle_objects()
        self.step_index += 1
        result = self.task.check(self)
        terminated = result.success
        truncated = not terminated and self.step_index >= self.task.max_keyframes
        info = self._info()
        keyframe = {k: v for k, v in report.__dict__.items() if k != "wall_time_s"}  # info stays deterministic
        info.update(success=result.success, check=result.details, keyframe=keyframe)
        return self._observation(), float(result.success), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._viewer is None:
            self._viewer = cam.CameraRig(self.model, [OVERVIEW.name], *self.render_size)
        return self._viewer.rgb(self.data, OVERVIEW.name)

    def close(self):
        for rig in (self._rig, self._viewer):
            if rig is not None:
                rig.close()
        self._rig = self._viewer = None

    # -- observations -----------------------------------------------------------------------------------------
    def proprio(self) -> np.ndarray:
        T = self.controller.tcp_pose()
        return np.concatenate([T[:3, 3], geometry.quat_wxyz(T[:3, :3]), [self.controller.gripper_width()],
                               [float(self.controller.gripper_closed)]]).astype(np.float32)

    @property
    def rig(self) -> cam.CameraRig:
        if self._rig is None:
            if self.camera_size is None:
                raise errors.ConfigError("this environment was made without cameras (camera_size=None)")
            self._rig = cam.CameraRig(self.model, self.camera_names, *self.camera_size)
        return self._rig

    def camera_info(self) -> dict:
        """Per camera: `intrinsics` (3x3) and `extrinsics` (4x4 camera-to-world, OpenCV convention)."""
        return {n: {"intrinsics": self.rig.K[n], "extrinsics": self.rig.extrinsics(self.data, n)}
                for n in self.camera_names}

    def part_geoms(self, part: str) -> np.ndarray:
        """Geom ids of a part named ``object/part`` (object name as in the scene, part as in its `parts`)."""
        if part not in self._part_geoms:
            obj_name, _, part_name = part.partition("/")
            obj = next((o for o in self.scene.objects.values() if o.name == obj_name), None)
            if obj is None or part_name not in obj.parts:
                raise errors.ConfigError(f"unknown part {part!r}")
            self._part_geoms[part] = np.array([self.geom_id(g) for g in obj.parts[part_name]])
        return self._part_geoms[part]

    def part_masks(self, part: str | None = None) -> dict[str, np.ndarray]:
        """Boolean mask per camera of the pixels showing `part` (default: the current step's part)."""
        ids = self.part_geoms(part or self.current_step.part)
        return {n: np.isin(self.rig.geom_ids(self.data, n), ids) for n in self.camera_names}

    def _observation(self) -> dict:
        obs = {"proprio": self.proprio(), "step": int(min(self.step_index, self.task.max_keyframes)),
               "instruction": self.instruction}
        if self.camera_size is not None:
            rig, views = self.rig, {}
            part = self.part_geoms(self.current_step.part) if self.with_part_masks else None
            far = 0.999 * self.model.vis.map.zfar * self.model.stat.extent
            for n in self.camera_names:
                depth = rig.depth(self.data, n)
                depth[depth >= far] = 0.0  # no surface (background): no return, as a depth camera reports it
                xyz = cam.depth_to_world(depth, rig.K[n], rig.extrinsics(self.data, n))
                views[n] = {"rgb": rig.rgb(self.data, n), "depth": depth, "xyz": xyz}
                if self.with_part_masks or self.with_robot_masks:
                    ids = rig.geom_ids(self.data, n)
                    if part is not None:
                        views[n]["part_mask"] = np.isin(ids, part).astype(np.int8)
                    if self.with_robot_masks:
                        views[n]["robot_mask"] = np.isin(ids, self._robot_geoms).astype(np.int8)
            obs["cameras"] = views
        return obs

    def _info(self) -> dict:
        return {"instruction": self.instruction, "part": self.current_step.part, "step": self.step_index,
                "layout": copy.deepcopy(self.layout)}

    def _settle_objects(self, max_ticks: int = 20, tol: float = 0.02) -> None:
        free = [self.model.jnt_dofadr[j] for j in range(self.model.njnt)
                if self.model.jnt_type[j] == self._mj.mjtJoint.mjJNT_FREE]
        dofs = np.concatenate([np.arange(d, d + 6) for d in free]) if free else np.zeros(0, int)
        for _ in range(max_ticks):
            if dofs.size == 0 or np.abs(self.data.qvel[dofs]).max() < tol:
                break
            self.controller.tick()


def _geom_surface_points(m, d, g: int) -> np.ndarray:
    """Points on geom `g`'s surface in world coordinates (mesh vertices, box corners, rings for round shapes)."""
    mujoco = import_mujoco()

    R, p, size, kind = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g], m.geom_size[g], m.geom_type[g]
    ring = np.stack([np.cos(np.linspace(0, 2 * np.pi, 16, endpoint=False)),
                     np.sin(np.linspace(0, 2 * np.pi, 16, endpoint=False))], axis=1)
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        mid = m.geom_dataid[g]
        local = m.mesh_vert[m.mesh_vertadr[mid]:m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
    elif kind == mujoco.mjtGeom.mjGEOM_BOX:
        local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size
    elif kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
        r, h = size[0], size[1] + (size[0] if kind == mujoco.mjtGeom.mjGEOM_CAPSULE else 0)
        local = np.concatenate([np.c_[ring * r, np.full(16, z)] for z in (-h, h)])
    else:  # sphere, ellipsoid
        s = size if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID else np.repeat(size[0], 3)
        local = np.concatenate([np.eye(3) * s, -np.eye(3) * s])
    return local @ R.T + p
