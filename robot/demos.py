"""Scripted-expert rollouts: success-rate evaluation, demonstration recording and episode animations.

Demonstrations are one compressed ``.npz`` per episode (written to a temporary file, then renamed, so a killed
run leaves only whole episodes and a rerun skips them). Arrays, for K keyframes and C cameras in
``cameras`` order: ``rgb`` (K, C, H, W, 3) uint8, ``depth`` (K, C, H, W) float32 metres, ``part_mask`` and
``robot_mask`` (K, C, H, W) bool, ``proprio`` (K, 9), ``action`` (K, 7), ``instruction`` (K,) and ``part`` (K,)
strings, each observation taken *before* its keyframe's action; ``intrinsics`` (C, 3, 3), ``extrinsics`` (C, 4, 4)
camera-to-world (OpenCV convention; world points per pixel via `cameras.depth_to_world`), ``final_proprio``,
``success``, ``seed`` and ``arrangement`` (the task's discrete layout choice when it was fixed, -1 when drawn).
A PNG contact sheet of each episode is written beside it.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import errors
from ..atomic import atomic_path, write_json


def run_expert_episode(env, seed: int, on_keyframe=None, arrangement: int | None = None) -> dict:
    """Reset `env` with `seed` (and `arrangement`, if given), run its task's expert to the end; returns the
    outcome and timings."""
    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed, options={"arrangement": arrangement})
    reports, success, steps = [], False, 0
    for action in env.task.expert(env):
        if on_keyframe is not None:
            on_keyframe(obs, info, action)
        obs, reward, terminated, truncated, info = env.step(action)
        reports.append(dict(env.last_keyframe.__dict__))
        steps += 1
        success = info["success"]
        if terminated or truncated:
            break
    return {"seed": seed, "success": bool(success), "keyframes": steps, "check": info.get("check", {}),
            "wall_s": time.perf_counter() - t0, "sim_s": float(env.data.time), "reports": reports,
            "final_obs": obs}


def evaluate_expert(task: str, setting: str, trials: int, seed: int = 0, progress: bool = False) -> dict:
    """Success rate of the scripted expert over `trials` seeded episodes (seeds seed .. seed + trials - 1)."""
    from . import make

    if trials < 1:
        raise errors.ConfigError(f"trials must be at least 1, got {trials}")
    env = make(task, setting, camera_size=None)
    outcomes = []
    seeds = range(seed, seed + trials)
    if progress:
        from tqdm import tqdm

        seeds = tqdm(seeds, desc=f"{task}/{setting}", unit="episode")
    for s in seeds:
        r = run_expert_episode(env, s)
        outcomes.append({"seed": s, "success": r["success"], "keyframes": r["keyframes"], "check": r["check"],
                         "wall_s": round(r["wall_s"], 3)})
    env.close()
    return {"task": task, "setting": setting, "trials": trials,
            "success_rate": sum(o["success"] for o in outcomes) / trials, "outcomes": outcomes}


def record_demos(task: str, out: Path, n: int, setting: str = "train", seed: int = 0,
                 camera_size: tuple[int, int] = (224, 224), progress: bool = True, balanced: bool = False) -> list[Path]:
    """Record `n` expert demonstrations of `task` into `out` (episode_<seed>.npz); finished ones are skipped.

    `balanced`: the i-th episode gets the task's arrangement i modulo `Task.arrangements` (pour and insert: the
    two objects' places alternate) instead of a random one, so that few demonstrations cover every arrangement
    equally (ten random draws of insert's put the marker in the same slot eight times). An episode recorded
    with another arrangement is recorded again; a task with one arrangement (open) is recorded as without it."""
    from PIL import Image

    from . import make

    if n < 1:
        raise errors.ConfigError(f"n must be at least 1, got {n}")
    out = Path(out)
    env = make(task, setting, camera_size=camera_size, part_masks=True, robot_masks=True)
    names = env.camera_names
    seeds = list(range(seed, seed + n))
    balanced = balanced and env.task.arrangements > 1  # a task with one arrangement draws nothing to balance
    wanted = {s: (i % env.task.arrangements if balanced else -1) for i, s in enumerate(seeds)}
    todo = [s for s in seeds if _recorded_arrangement(out / f"episode_{s:05d}.npz") != wanted[s]]
    it = todo
    if progress:
        from tqdm import tqdm

        it = tqdm(todo, desc=f"demos {task}/{setting}", unit="episode", initial=n - len(todo), total=n)
    for s in it:
        frames: dict[str, list] = {k: [] for k in ("rgb", "depth", "part_mask", "robot_mask", "proprio",
                                                    "action", "instruction", "part")}

        def keep(obs, info, action):
            cams = obs["cameras"]
            frames["rgb"].append(np.stack([cams[c]["rgb"] for c in names]))
            frames["depth"].append(np.stack([cams[c]["depth"] for c in names]))
            frames["part_mask"].append(np.stack([cams[c]["part_mask"] for c in names]).astype(bool))
            frames["robot_mask"].append(np.stack([cams[c]["robot_mask"] for c in names]).astype(bool))
            frames["proprio"].append(obs["proprio"])
            frames["action"].append(np.asarray(action, np.float32))
            frames["instruction"].append(info["instruction"])
            frames["part"].append(info["part"])

        result = run_expert_episode(env, s, on_keyframe=keep, arrangement=None if wanted[s] < 0 else wanted[s])
        cam_info = env.camera_info()
        path = out / f"episode_{s:05d}.npz"
        arrays = {k: np.stack(v) if k not in ("instruction", "part") else np.array(v) for k, v in frames.items()}
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays, cameras=np.array(names), success=result["success"], seed=s,
                                arrangement=wanted[s],
                                intrinsics=np.stack([cam_info[c]["intrinsics"] for c in names]),
                                extrinsics=np.stack([cam_info[c]["extrinsics"] for c in names]),
                                final_proprio=result["final_obs"]["proprio"], task=task, setting=setting)
        Image.fromarray(contact_sheet(arrays["rgb"], arrays["part_mask"])).save(path.with_suffix(".png"))
    env.close()
    meta = {"task": task, "setting": setting, "episodes": [f"episode_{s:05d}.npz" for s in seeds],
            "cameras": names, "camera_size": list(camera_size), "balanced": balanced}
    write_json(out / "index.json", meta, indent=2)
    return [out / name for name in meta["episodes"]]


def episode_arrangement(episode) -> int:
    """The arrangement a loaded episode (`np.load` of its file) was recorded with; -1: drawn at random (also
    for episodes from before the key existed)."""
    return int(episode["arrangement"]) if "arrangement" in episode.files else -1


def _recorded_arrangement(path: Path) -> int | None:
    """`episode_arrangement` of an episode file; None if there is no file."""
    if not path.exists():
        return None
    with np.load(path) as episode:
        return episode_arrangement(episode)


def contact_sheet(rgb: np.ndarray, masks: np.ndarray | None = None) -> np.ndarray:
    """One row per keyframe, one column per camera; the step's part mask tinted red where given."""
    img = rgb.astype(np.float32)
    if masks is not None:
        img = np.where(masks[..., None], 0.55 * img + 0.45 * np.array([255.0, 0.0, 0.0]), img)
    rows = [np.concatenate(list(row), axis=1) for row in img.astype(np.uint8)]
    return np.concatenate(rows, axis=0)


def render_episode(task: str, setting: str, out: Path, seed: int = 0, every: int = 2, fps: int = 10,
                   size: tuple[int, int] = (240, 320)) -> dict:
    """Run the expert once and save the overview camera as an animated GIF (a frame every `every` ticks)."""
    from PIL import Image

    from . import make

    out = Path(out)
    if out.suffix.lower() != ".gif":
        raise errors.ConfigError(f"the animation is written as a GIF: give a .gif path, got {out}")
    env = make(task, setting, camera_size=None, render_mode="rgb_array", render_size=size)
    frames, ticks = [], [0]

    def grab(_data):
        ticks[0] += 1
        if ticks[0] % every == 0:
            frames.append(Image.fromarray(env.render()))

    env.controller.on_tick = grab
    result = run_expert_episode(env, seed)
    frames.extend([Image.fromarray(env.render())] * fps)  # hold the final state for a second
    env.close()
    with atomic_path(out) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=round(1000 / fps),
                       loop=0)
    return {"task": task, "setting": setting, "seed": seed, "success": result["success"], "frames": len(frames),
            "out": str(out)}
