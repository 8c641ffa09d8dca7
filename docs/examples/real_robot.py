"""From one RGB-D frame to robot keyframes: camera frame -> affordance map -> 3D target -> PlaCo IK controller.

    MUJOCO_GL=egl python docs/examples/real_robot.py [--bundle DIR] [--seed N]

The frame is rendered (the open task's left camera, 640 x 480); with a real camera, `rgb`, `depth`, `K` and
`camera_to_world` below come from the camera instead (docs/real-robot.md). Needs the robot extra.
"""

from __future__ import annotations

import argparse

import numpy as np

import uad_lite

STANDOFF = 0.08  # metres before the surface: the first keyframe, then along the approach onto it


def gripper_rotation(approach: np.ndarray) -> np.ndarray:
    """TCP rotation whose z axis (the Panda's, out of the fingers) is `approach`, its x axis as close to world
    down as that allows."""
    z = approach / np.linalg.norm(approach)
    down = np.array([0.0, 0.0, -1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = down - (down @ z) * z
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bundle", help="bundle folder (default: the default bundle)")
    p.add_argument("--seed", type=int, default=0, help="the scene's random layout")
    args = p.parse_args(argv)

    from uad_lite.headless import use_headless_gl

    use_headless_gl()  # before mujoco is imported
    from uad_lite.robot import make
    from uad_lite.robot.cameras import PIXEL_CENTER
    from uad_lite.robot.geometry import pose, pose_to_action

    env = make("open", "train", camera_size=(480, 640))
    try:
        obs, _ = env.reset(seed=args.seed)
        frame, camera = obs["cameras"]["left"], env.camera_info()["left"]
        rgb, depth = frame["rgb"], frame["depth"]                # H x W x 3 uint8; H x W metres, 0 = no return
        K, camera_to_world = camera["intrinsics"], camera["extrinsics"]

        m = uad_lite.Affordance(rgb, model=uad_lite.load(args.bundle)).query(obs["instruction"])
        target = uad_lite.lift(m, depth, K, camera_to_world, pixel_center=PIXEL_CENTER).best()
        print(f"{m.instruction!r}: peak {target.pixel} (value {target.value:.3f}) at {np.round(target.position, 3)} m, "
              f"approach {np.round(target.approach, 2)}")

        R = gripper_rotation(target.approach)
        for name, position, close in (("before", target.position - STANDOFF * target.approach, False),
                                      ("onto", target.position, True)):
            env.step(pose_to_action(pose(position, R), close))
            k = env.last_keyframe
            print(f"keyframe {name}: TCP {np.round(env.controller.tcp_pose()[:3, 3], 3)} m, error "
                  f"{k.position_error_m * 1000:.1f} mm / {k.rotation_error_deg:.1f} deg"
                  + (" (clipped to the workspace)" if k.clipped else ""))
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
