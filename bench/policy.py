"""Benchmark of the keyframe policies: observation encoding, model inference and one training step per observation.

    python bench/policy.py                      # default bundle (the affordance and dinov2 encoders need one)
    python bench/policy.py --bundle /path/to/bundle --threads 1

Per observation, on a pour scene with three 128 x 128 cameras: the encoder (the backbone pass per camera for
affordance and dinov2), one model forward at inference, and one training step (batch 8, forward and backward,
Adam). Baseline in the same run: the rgb observation (no backbone). Also prints the wall time of every trained
checkpoint found in ``$UAD_LITE_HOME/robot/policies``. Results are printed as Markdown tables.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time


def timed(fn, repeats: int) -> float:
    fn()  # warm up
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bundle", help="uad-lite bundle (default: the default bundle)")
    p.add_argument("--threads", type=int, default=1, help="torch and onnxruntime threads (default 1)")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)

    import torch

    import uad_lite
    from uad_lite.robot import make
    from uad_lite.robot.policy import default_checkpoint
    from uad_lite.robot.policy.model import KeyframePolicy, PolicyConfig, policy_loss
    from uad_lite.robot.policy.observations import CAMERA_SIZE, OBSERVATION_KINDS, ObservationEncoder
    from uad_lite.robot.policy.train import load_checkpoint, summary
    from uad_lite.robot.tasks import TASKS

    torch.set_num_threads(args.threads)
    model = uad_lite.load(args.bundle, num_threads=args.threads)
    env = make("pour", "train", camera_size=CAMERA_SIZE, part_masks=True, robot_masks=True)
    obs, _ = env.reset(seed=0)
    ws = env.task.workspace
    print(f"machine: {platform.machine()}, {platform.processor() or platform.platform()}; torch {torch.__version__}, "
          f"{args.threads} thread(s); bundle {model.bundle.name}; command: python bench/policy.py "
          f"{' '.join(argv or sys.argv[1:])}")
    rows = {}
    for name in OBSERVATION_KINDS:
        encoder = ObservationEncoder(name, env.camera_names, ws.low, ws.high, model)
        x = {k: torch.from_numpy(v) for k, v in encoder(obs).items()}
        torch.manual_seed(0)
        policy = KeyframePolicy(PolicyConfig(kind=name, views=len(env.camera_names), low=ws.low, high=ws.high,
                                             max_steps=env.task.max_keyframes + 1, image_size=CAMERA_SIZE,
                                             feature_dim=model.features(obs["cameras"]["front"]["rgb"]).features.shape[1]))
        policy.eval()

        def infer():
            with torch.no_grad():
                policy(policy.visual(x["visual"]), x["geom"], x["valid"], x["proprio"], x["step"])

        big = {k: v.repeat(8, *[1] * (v.dim() - 1)) for k, v in x.items()}
        optim = torch.optim.AdamW(policy.parameters(), lr=1e-4)

        def train_step():
            policy.train()
            out = policy(policy.visual(big["visual"]), big["geom"], big["valid"], big["proprio"], big["step"])
            loss = policy_loss(out, torch.zeros(8, 3) + 0.5, torch.zeros(8, 3), torch.ones(8))["loss"]
            optim.zero_grad()
            loss.backward()
            optim.step()
            policy.eval()

        rows[name] = {"encode_ms": 1000 * timed(lambda: encoder(obs), args.repeats),
                      "infer_ms": 1000 * timed(infer, args.repeats),
                      "train_step_ms": 1000 * timed(train_step, args.repeats),
                      "params": sum(q.numel() for q in policy.parameters())}
    env.close()
    base = rows["rgb"]
    print("\n| observation | parameters | encode ms / keyframe (x rgb) | inference ms | training step ms, batch 8 (x rgb) |")
    print("|---|---|---|---|---|")
    for name, r in rows.items():
        print(f"| {name} | {r['params']:,} | {r['encode_ms']:.0f} ({r['encode_ms'] / base['encode_ms']:.1f}x) | "
              f"{r['infer_ms']:.0f} | {r['train_step_ms']:.0f} ({r['train_step_ms'] / base['train_step_ms']:.2f}x) |")
    trained = []
    for task in TASKS:
        for name in OBSERVATION_KINDS:
            path = default_checkpoint(task, name)
            if path.is_file():
                trained.append(summary(load_checkpoint(path), path))
    if trained:
        print("\n| policy | steps | keyframes | training wall s (of which demo maps/features s) | complete |")
        print("|---|---|---|---|---|")
        for s in trained:
            print(f"| {s['task']}-{s['obs']} | {s['step']}/{s['steps']} | {s['samples']} | {s['train_wall_s']:.0f} "
                  f"({s['feature_s'] or 0:.0f}) | {s['complete']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
