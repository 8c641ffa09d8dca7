"""``uad-lite robot demos|expert|render``: record expert demonstrations, measure expert success, animate.

Light at import time: the simulator is imported only when a command runs.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ConfigError


def add_parser(sub) -> None:
    from ..cli import _Parser

    robot = sub.add_parser("robot", help="simulated Panda tasks: expert demos, success rates, animations")
    rsub = robot.add_subparsers(dest="robot_command", required=True, parser_class=_Parser)

    def common(p, setting=True):
        p.add_argument("--task", required=True, help="pour, open or insert")
        if setting:
            p.add_argument("--setting", default="train",
                           help="train (default), pose, instance, category or instruction (not for open)")
        p.add_argument("--seed", type=int, default=0, help="first episode seed (default 0)")

    d = rsub.add_parser("demos", help="record expert demonstrations (RGB-D, masks, proprio, instruction, action)")
    common(d)
    d.add_argument("--n", type=int, default=10, help="episodes (default 10)")
    d.add_argument("--out", type=Path, required=True, help="output folder (finished episodes are skipped)")
    d.add_argument("--size", type=int, nargs=2, default=(224, 224), metavar=("H", "W"), help="camera image size")
    d.set_defaults(func=_demos)

    e = rsub.add_parser("expert", help="success rate of the scripted expert over seeded episodes")
    common(e)
    e.add_argument("--trials", type=int, default=50, help="episodes (default 50)")
    e.add_argument("--json", action="store_true", help="print a JSON object with success_rate and outcomes")
    e.set_defaults(func=_expert)

    r = rsub.add_parser("render", help="save one expert episode as an animated GIF")
    common(r)
    r.add_argument("--out", type=Path, required=True, help="output .gif")
    r.set_defaults(func=_render)


def _check(args) -> None:
    """Reject an unknown task or setting before any simulator is built."""
    from .tasks import get_task

    task = get_task(args.task)
    if args.setting not in task.settings:
        raise ConfigError(f"task {args.task!r} has no setting {args.setting!r}; choose from {', '.join(task.settings)}")


def _demos(args) -> int:
    _check(args)
    if min(args.size) < 16:
        raise ConfigError(f"--size must be at least 16 x 16, got {args.size}")
    from .demos import record_demos

    paths = record_demos(args.task, args.out, args.n, setting=args.setting, seed=args.seed,
                         camera_size=tuple(args.size))
    print(f"{len(paths)} demonstrations of {args.task}/{args.setting} in {args.out}")
    return 0


def _expert(args) -> int:
    _check(args)
    from .demos import evaluate_expert

    result = evaluate_expert(args.task, args.setting, args.trials, seed=args.seed, progress=not args.json)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{args.task}/{args.setting}: expert success {result['success_rate']:.0%} "
              f"over {args.trials} episodes (seeds {args.seed}..{args.seed + args.trials - 1})")
    return 0


def _render(args) -> int:
    _check(args)
    from .demos import render_episode

    result = render_episode(args.task, args.setting, args.out, seed=args.seed)
    print(f"{result['frames']} frames written to {args.out} (success: {result['success']})")
    return 0
