"""``uad-lite robot demos|expert|render|train|eval|maps|ship|study``: expert demonstrations, success rates, animations,
the keyframe policies (train, evaluate, the generalisation study) and the quality of their affordance maps.

Light at import time: the simulator is imported only when a command runs.
"""

from __future__ import annotations

from pathlib import Path

from ..output import print_result
from ..errors import ConfigError


def add_parser(sub) -> None:
    robot = sub.add_parser("robot", help="simulated Panda tasks: expert demos, success rates, animations")
    rsub = robot.add_subparsers(dest="robot_command", required=True)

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
    d.add_argument("--balanced", action="store_true",
                   help="alternate the task's arrangements (pour, insert: which object stands where) over the episodes "
                        "instead of drawing them")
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

    _add_policy_parsers(rsub, common)


def _add_policy_parsers(rsub, common) -> None:
    """``robot train``, ``robot eval`` and ``robot study``: the keyframe policies of `uad_lite.robot.policy`."""
    obs_help = "observation kind: affordance, rgb, dinov2, oracle or geometry"
    t = rsub.add_parser("train", help="train a keyframe policy on 10 demonstrations (resumable)")
    t.add_argument("--task", required=True, help="pour, open or insert")
    t.add_argument("--obs", required=True, help=obs_help)
    t.add_argument("--recipe", default=None,
                   help="training settings (default: the task's, as in the study: mirror for pour, plain for open, "
                        "vote-prior for insert): plain (every default), mirror (half of the samples mirrored, visual "
                        "vote prior, only the scene votes, 4000 steps), vote-prior (visual vote prior, only the "
                        "scene votes, 3000 steps) or height-votes (heights voted as multiples of each pixel's own, "
                        "only the scene votes)")
    t.add_argument("--steps", type=int, default=None, help="optimiser steps (default: the recipe's, 1500 for plain)")
    t.add_argument("--seed", type=int, default=0, help="training seed (default 0; N > 0 adds -seed<N> to the "
                                                       "default checkpoint name)")
    t.add_argument("--demos", type=Path, help="demonstrations folder (default $UAD_LITE_HOME/robot/demos/<task>; "
                                              "10 are recorded there, --balanced, if it is empty)")
    t.add_argument("--checkpoint", type=Path, help="default $UAD_LITE_HOME/robot/policies/<task>-<obs>[-seed<N>].pt")
    t.add_argument("--bundle", type=Path, help="uad-lite bundle for affordance/dinov2 (default: the default bundle)")
    t.add_argument("--json", action="store_true", help="print the training summary as JSON")
    t.set_defaults(func=_train)

    e = rsub.add_parser("eval", help="success rate of a trained policy over seeded episodes")
    common(e)
    e.add_argument("--obs", required=True, help=obs_help)
    e.add_argument("--trials", type=int, default=15, help="episodes (default 15)")
    e.add_argument("--train-seed", type=int, default=0, help="evaluate the default checkpoint of this training seed")
    e.add_argument("--checkpoint", type=Path, help="default $UAD_LITE_HOME/robot/policies/<task>-<obs>[-seed<N>].pt")
    e.add_argument("--bundle", type=Path, help="the bundle the policy was trained with (default: the default bundle)")
    e.add_argument("--record", type=Path, help="JSON file of finished trials: a rerun continues from it")
    e.add_argument("--sheets", type=Path, help="folder for a PNG per trial of what the policy saw at each keyframe")
    e.add_argument("--json", action="store_true", help="print a JSON object with success_rate and outcomes")
    e.set_defaults(func=_eval)

    m = rsub.add_parser("maps", help="how well a bundle's affordance maps single out each step's part (no policy)")
    common(m)
    m.add_argument("--scenes", type=int, default=6, help="seeded scenes (the evaluation's episode seeds; default 6)")
    m.add_argument("--bundle", type=Path, help="uad-lite bundle (default: the default bundle)")
    m.add_argument("--sheet", type=Path, help="also save the first scene's images, part masks and maps here (PNG)")
    m.add_argument("--json", action="store_true", help="print the result as JSON")
    m.set_defaults(func=_maps)

    sh = rsub.add_parser("ship", help="write a finished policy into the package: what `robot eval` uses when none "
                                      "was trained")
    sh.add_argument("--task", required=True, help="pour, open or insert")
    sh.add_argument("--obs", default="affordance", help=obs_help + " (default affordance)")
    sh.add_argument("--checkpoint", type=Path, help="default $UAD_LITE_HOME/robot/policies/<task>-<obs>.pt")
    sh.add_argument("--note", required=True, help="how it was trained and whether it is final (kept in its JSON)")
    sh.add_argument("--records", type=Path, nargs="*", default=[],
                    help="evaluation records (`robot eval --record` files) whose success rates its JSON keeps")
    sh.add_argument("--out", type=Path, help="folder of the shipped policies (default: the package's robot/policies)")
    sh.add_argument("--head", type=Path, help="the head folder the policy's bundle was built from, pinned beside the "
                                              "policies (default: the package's default head)")
    sh.set_defaults(func=_ship)

    s = rsub.add_parser("study", help="train every policy and evaluate it in every setting; table and bar chart")
    s.add_argument("--tasks", nargs="+", default=None, help="default: pour open insert")
    s.add_argument("--obs", nargs="+", default=None, help="default: affordance rgb dinov2 oracle geometry")
    s.add_argument("--trials", type=int, default=15, help="episodes per (task, setting, observation) (default 15)")
    s.add_argument("--train-seeds", type=int, nargs="+", default=[0], metavar="N",
                   help="train and evaluate every policy once per training seed; cells pool the runs (default 0)")
    s.add_argument("--steps", type=int, default=None,
                   help="optimiser steps per policy (default: its task's recipe's; fewer only for a pilot run)")
    s.add_argument("--out", type=Path, help="results folder (default $UAD_LITE_HOME/robot/study)")
    s.add_argument("--chart", type=Path, help="also write the bar chart here (PNG)")
    s.add_argument("--table", type=Path, help="also write the Markdown table here")
    s.add_argument("--bundle", type=Path, help="uad-lite bundle (default: the default bundle)")
    s.add_argument("--report-only", action="store_true", help="only rebuild the table and chart from the records")
    s.set_defaults(func=_study)


def _check_obs(names) -> None:
    from .policy.observations import observation_kind

    for name in names:
        observation_kind(name)


def _train(args) -> int:
    from .tasks import get_task

    get_task(args.task)
    _check_obs([args.obs])
    if args.steps is not None and args.steps < 1:
        raise ConfigError(f"--steps must be at least 1, got {args.steps}")
    if args.seed < 0:
        raise ConfigError(f"--seed must be at least 0, got {args.seed}")
    from .policy.train import TASK_RECIPES, recipe, train_policy

    config, model_config = recipe(args.recipe or TASK_RECIPES[args.task], seed=args.seed,
                                  **({"steps": args.steps} if args.steps else {}))
    result = train_policy(args.task, args.obs, demos_dir=args.demos, checkpoint=args.checkpoint, bundle=args.bundle,
                          config=config, model_config=model_config, progress=not args.json)
    print_result(args.json, result, f"{args.task}-{args.obs}: {result['step']} steps on {result['samples']} keyframes "
                 f"of {result['episodes']} demos in {result['train_wall_s']:.0f} s; checkpoint {result['checkpoint']}")
    return 0


def _eval(args) -> int:
    _check(args)
    _check_obs([args.obs])
    if args.trials < 1:
        raise ConfigError(f"--trials must be at least 1, got {args.trials}")
    from .policy.evaluate import evaluate_policy

    result = evaluate_policy(args.task, args.setting, args.obs, trials=args.trials, seed=args.seed,
                             checkpoint=args.checkpoint, bundle=args.bundle, record=args.record,
                             progress=not args.json, sheets=args.sheets, train_seed=args.train_seed)
    print_result(args.json, result, f"{args.task}/{args.setting}/{args.obs}: policy success "
                 f"{result['success_rate']:.0%} over {_episodes(args)}")
    return 0


def _ship(args) -> int:
    from .tasks import get_task

    get_task(args.task)
    _check_obs([args.obs])
    from .policy import default_checkpoint
    from .policy.shipped import ship_policy

    result = ship_policy(args.checkpoint or default_checkpoint(args.task, args.obs), args.note, args.records,
                         root=args.out, head=args.head)
    print(f"{result['task']}-{result['obs']}: {result['bytes'] / 1e6:.1f} MB at {result['path']}")
    return 0


def _maps(args) -> int:
    from .policy.map_quality import format_table, map_quality

    result = map_quality(args.task, args.setting, scenes=args.scenes, seed=args.seed, bundle=args.bundle,
                         sheet=args.sheet, progress=not args.json)
    print_result(args.json, result, format_table(result).rstrip("\n"))
    return 0


def _study(args) -> int:
    from . import TASKS
    from .tasks import get_task

    tasks = args.tasks or list(TASKS)
    for task in tasks:
        get_task(task)
    _check_obs(args.obs or [])
    if args.trials < 1:
        raise ConfigError(f"--trials must be at least 1, got {args.trials}")
    if any(n < 0 for n in args.train_seeds) or len(set(args.train_seeds)) != len(args.train_seeds):
        raise ConfigError(f"--train-seeds must be distinct seeds >= 0, got {args.train_seeds}")
    if args.chart is not None and args.chart.suffix.lower() != ".png":
        raise ConfigError(f"the chart is written as a PNG: give a .png path, got {args.chart}")
    if args.steps is not None and args.steps < 1:
        raise ConfigError(f"--steps must be at least 1, got {args.steps}")
    from .policy.observations import OBSERVATION_KINDS
    from .policy.study import default_study_dir, run_study, write_report

    out = args.out or default_study_dir()
    if args.report_only:
        report = write_report(out, args.trials, chart=args.chart, table=args.table, tasks=tasks)
    else:
        report = run_study(tasks, args.obs or list(OBSERVATION_KINDS), trials=args.trials, out_dir=out,
                           bundle=args.bundle, chart=args.chart, table=args.table, train_seeds=args.train_seeds,
                           overrides={"steps": args.steps} if args.steps else None)
    print(report["table"], end="")
    print(f"results in {report['out']}")
    return 0


def _check(args) -> None:
    """Reject an unknown task or setting before any simulator is built."""
    from .tasks import get_task

    get_task(args.task).check_setting(args.setting)


def _demos(args) -> int:
    _check(args)
    if min(args.size) < 16:
        raise ConfigError(f"--size must be at least 16 x 16, got {args.size}")
    from .demos import record_demos

    paths = record_demos(args.task, args.out, args.n, setting=args.setting, seed=args.seed,
                         camera_size=tuple(args.size), balanced=args.balanced)
    print(f"{len(paths)} demonstrations of {args.task}/{args.setting} in {args.out}")
    return 0


def _expert(args) -> int:
    _check(args)
    from .demos import evaluate_expert

    result = evaluate_expert(args.task, args.setting, args.trials, seed=args.seed, progress=not args.json)
    print_result(args.json, result, f"{args.task}/{args.setting}: expert success {result['success_rate']:.0%} over "
                 f"{_episodes(args)}")
    return 0


def _episodes(args) -> str:
    return f"{args.trials} episodes (seeds {args.seed}..{args.seed + args.trials - 1})"


def _render(args) -> int:
    _check(args)
    from .demos import render_episode

    result = render_episode(args.task, args.setting, args.out, seed=args.seed)
    print(f"{result['frames']} frames written to {args.out} (success: {result['success']})")
    return 0
