"""Benchmark of the simulated Panda tasks: physics and rendering speed, keyframe tracking, expert success.

    python bench/robot.py                         # timings table (about a minute on 2 cores)
    python bench/robot.py --success --trials 50   # + expert success per task and setting (resumable)

Baselines in the same run: physics of the bare arm (no task objects) and rendering with MuJoCo's default
shadow map (the task scenes render without shadows). Results are printed as Markdown tables; with --out the
numbers go to a JSON file (rewritten atomically after every finished task/setting, so a killed run resumes
where it stopped) and the success rates to a PNG chart beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from uad_lite.atomic import write_json
from uad_lite.headless import import_mujoco


def physics_rate(model, data, steps: int = 3000) -> float:
    mujoco = import_mujoco()
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - t0)


def bare_arm_rate(steps: int = 3000) -> float:
    from uad_lite.robot import panda
    from uad_lite.robot.controller import KeyframeController

    mujoco = import_mujoco()
    spec = panda.panda_spec()
    spec.option.timestep = 0.002
    model = spec.compile()
    data = mujoco.MjData(model)
    KeyframeController(model, data).reset()
    return physics_rate(model, data, steps)


def render_ms(env, frames: int = 20) -> dict:
    """Milliseconds per camera frame for RGB, depth and part segmentation (mean over cameras and frames)."""
    rig, out = env.rig, {}
    for kind, fn in (("rgb", rig.rgb), ("depth", rig.depth), ("segmentation", rig.geom_ids)):
        fn(env.data, env.camera_names[0])  # warm up
        t0 = time.perf_counter()
        for _ in range(frames):
            for name in env.camera_names:
                fn(env.data, name)
        out[kind] = 1000 * (time.perf_counter() - t0) / (frames * len(env.camera_names))
    return out


def shadowed_render_ms(task: str, size: tuple[int, int], frames: int = 10) -> float:
    """Baseline: RGB ms per frame of the same scene with a shadow-casting light and the default shadow map."""
    from uad_lite.robot.env import PandaTaskEnv

    env = PandaTaskEnv(task, "train", camera_size=size)
    env.model.light_castshadow[:] = 1
    env.model.vis.quality.shadowsize = 4096
    env.reset(seed=0)
    ms = render_ms(env, frames)["rgb"]
    env.close()
    return ms


def timings(task: str, size: tuple[int, int]) -> dict:
    from uad_lite.robot import make
    from uad_lite.robot.demos import run_expert_episode

    env = make(task, "train", camera_size=size)
    env.reset(seed=0)
    row = {"physics_steps_per_s": physics_rate(env.model, env.data), "render_ms": render_ms(env)}
    # One expert episode with an RGB-D observation of every camera at every keyframe, and one without cameras.
    row["episode_s_cameras"] = run_expert_episode(env, 0)["wall_s"]
    env.close()
    blind = make(task, "train", camera_size=None)
    reports = []
    walls = []
    for seed in range(5):
        r = run_expert_episode(blind, seed)
        walls.append(r["wall_s"])
        reports += r["reports"]
    row["episode_s"] = float(np.mean(walls))
    row["keyframes"] = len(reports)
    row["tracking_mm_mean"] = 1000 * float(np.mean([k["position_error_m"] for k in reports]))
    row["tracking_mm_max"] = 1000 * float(np.max([k["position_error_m"] for k in reports]))
    row["tracking_deg_mean"] = float(np.mean([k["rotation_error_deg"] for k in reports]))
    row["tracking_deg_max"] = float(np.max([k["rotation_error_deg"] for k in reports]))
    row["keyframe_wall_ms"] = 1000 * float(np.mean([k["wall_time_s"] for k in reports]))
    row["keyframe_sim_s"] = float(np.mean([k["sim_time_s"] for k in reports]))
    blind.close()
    row["render_rgb_ms_shadows"] = shadowed_render_ms(task, size)
    return row


def success_chart(success: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(success)
    fig, ax = plt.subplots(figsize=(max(6, 0.6 * len(keys)), 3.2))
    rates = [100 * success[k]["success_rate"] for k in keys]
    ax.bar(range(len(keys)), rates, color="tab:green")
    ax.axhline(95, color="tab:red", linestyle="--", linewidth=1, label="95 %")
    ax.set_xticks(range(len(keys)), keys, rotation=45, ha="right")
    ax.set_ylim(0, 105)
    ax.set_ylabel("expert success (%)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["pour", "open", "insert"])
    p.add_argument("--size", type=int, nargs=2, default=(224, 224), metavar=("H", "W"))
    p.add_argument("--success", action="store_true", help="also measure expert success in every setting")
    p.add_argument("--trials", type=int, default=50)
    p.add_argument("--no-timings", action="store_true")
    p.add_argument("--out", type=Path, help="JSON results (resumed if present); a PNG chart is written beside it")
    args = p.parse_args(argv)

    from uad_lite.robot.demos import evaluate_expert
    from uad_lite.robot.tasks import get_task

    results = json.loads(args.out.read_text()) if args.out and args.out.exists() else {}
    results["machine"] = f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, " \
                         f"Python {platform.python_version()}"
    print(f"machine: {results['machine']}; command: python bench/robot.py {' '.join(argv or sys.argv[1:])}")
    if not args.no_timings:
        arm = bare_arm_rate()
        results["timings"] = {t: timings(t, tuple(args.size)) for t in args.tasks}
        h, w = args.size
        print(f"\n| task | physics steps/s (bare arm {arm:,.0f}) | RGB ms/frame {h}x{w} (with shadows, ratio) "
              "| depth ms | seg. ms | episode s (no cameras / RGB-D every keyframe) | keyframe wall ms "
              "| keyframe sim s | tracking mm mean/max | tracking deg mean/max |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for t, r in results["timings"].items():
            rm = r["render_ms"]
            print(f"| {t} | {r['physics_steps_per_s']:,.0f} ({r['physics_steps_per_s'] / arm:.2f}x) "
                  f"| {rm['rgb']:.1f} ({r['render_rgb_ms_shadows']:.1f}, {r['render_rgb_ms_shadows'] / rm['rgb']:.1f}x "
                  f"faster) | {rm['depth']:.1f} | {rm['segmentation']:.1f} | {r['episode_s']:.2f} / "
                  f"{r['episode_s_cameras']:.2f} | {r['keyframe_wall_ms']:.0f} | {r['keyframe_sim_s']:.2f} "
                  f"| {r['tracking_mm_mean']:.2f} / {r['tracking_mm_max']:.2f} "
                  f"| {r['tracking_deg_mean']:.2f} / {r['tracking_deg_max']:.2f} |")
        results["bare_arm_steps_per_s"] = arm
        if args.out:
            write_json(args.out, results, indent=2)
    if args.success:
        success = results.setdefault("success", {})
        for t in args.tasks:
            for s in get_task(t).settings:
                key = f"{t}/{s}"
                if key in success and success[key]["trials"] == args.trials:
                    continue  # finished in an earlier run
                r = evaluate_expert(t, s, args.trials, progress=True)
                success[key] = {"trials": r["trials"], "success_rate": r["success_rate"],
                                "failed_seeds": [o["seed"] for o in r["outcomes"] if not o["success"]],
                                "mean_episode_s": float(np.mean([o["wall_s"] for o in r["outcomes"]]))}
                if args.out:
                    write_json(args.out, results, indent=2)
        print("\n| task | setting | expert success | failed seeds | mean episode s |")
        print("|---|---|---|---|---|")
        for key, r in success.items():
            t, s = key.split("/")
            print(f"| {t} | {s} | {r['success_rate']:.0%} ({round(r['success_rate'] * r['trials'])}/{r['trials']}) "
                  f"| {r['failed_seeds'] or '-'} | {r['mean_episode_s']:.2f} |")
        if args.out:
            success_chart(success, args.out.with_suffix(".png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
