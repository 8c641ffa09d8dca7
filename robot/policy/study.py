"""The generalisation study: every (task, observation kind) policy trained, then evaluated in every setting.

`run_study` trains what is not trained yet (resuming unfinished runs), once per training seed, evaluates every
(task, setting, observation kind, training seed) with one record file per combination
(``<out>/trials/<task>-<setting>-<kind>[-seed<N>].json``; finished trials are kept, so a killed study loses
none), and `write_report` turns the records into ``results.json``, a Markdown table (``table.md``) and a bar
chart (``chart.png``: average success per setting, one bar per observation). A cell pools the trials of every
training run it has records of: one run moves a cell by far more than 15 trials' noise.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ...atomic import atomic_path, write_atomic, write_json
from .. import TASKS
from . import STUDY_SETTINGS, robot_home, seed_suffix
from .evaluate import evaluate_policy
from .observations import OBSERVATION_KINDS
from .train import TrainConfig, load_checkpoint, summary, train_policy

NOVEL = ("instance", "category", "instruction")  # the settings the target averages over (with pose apart)


def default_study_dir() -> Path:
    return robot_home() / "study"


def trial_record(out_dir: Path, task: str, setting: str, kind: str, train_seed: int = 0) -> Path:
    return Path(out_dir) / "trials" / f"{task}-{setting}-{kind}{seed_suffix(train_seed)}.json"


def run_study(tasks=TASKS, kinds=tuple(OBSERVATION_KINDS), settings=STUDY_SETTINGS, trials: int = 15, seed: int = 0,
              out_dir: Path | None = None, bundle=None, train_config: TrainConfig | None = None,
              chart: Path | None = None, table: Path | None = None, progress: bool = True,
              train_seeds=(0,)) -> dict:
    """Train and evaluate everything missing (every policy once per training seed in `train_seeds`; each run
    is evaluated on the same episode seeds), then write the report; returns the report's summary."""
    from dataclasses import replace

    from ..tasks import get_task

    out_dir = Path(out_dir) if out_dir is not None else default_study_dir()
    for train_seed in train_seeds:
        config = replace(train_config or TrainConfig(), seed=train_seed)
        for task in tasks:
            for kind in kinds:
                train_policy(task, kind, bundle=bundle, config=config, progress=progress)
                for setting in settings:
                    if setting in get_task(task).settings:
                        evaluate_policy(task, setting, kind, trials=trials, seed=seed, bundle=bundle,
                                        progress=progress, train_seed=train_seed,
                                        record=trial_record(out_dir, task, setting, kind, train_seed))
    return write_report(out_dir, trials, chart=chart, table=table, tasks=tasks)


def _records(out_dir: Path) -> dict[tuple[str, str, str], list[dict]]:
    """The trial records by (task, setting, observation kind): one per training run."""
    found: dict[tuple[str, str, str], list[dict]] = {}
    for path in sorted((Path(out_dir) / "trials").glob("*.json")):
        r = json.loads(path.read_text())
        found.setdefault((r["task"], r["setting"], r["obs"]), []).append(r)
    return found


def _cell(runs: list[dict] | None, trials: int) -> str:
    if not runs:
        return "–"
    done = [o for r in runs for o in r["outcomes"][:trials]]
    k = sum(o["success"] for o in done)
    partial = "" if len(done) >= trials * len(runs) else f", {len(done)} of {trials * len(runs)} run"
    return f"{k / len(done):.0%} ({k}/{len(done)}{partial})"


def write_report(out_dir: Path, trials: int = 15, chart: Path | None = None, table: Path | None = None,
                 tasks=TASKS) -> dict:
    """Summarise the study's records of `tasks`: ``results.json``, ``table.md``, ``chart.png`` in `out_dir` (and
    copies of the table and chart at `table` / `chart`); a cell pools its training runs' first `trials` trials
    each, and the means are over `tasks`."""
    from ..tasks import get_task

    out_dir = Path(out_dir)
    records = _records(out_dir)
    rate = {key: float(np.mean([o["success"] for r in runs for o in r["outcomes"][:trials]]))
            for key, runs in records.items() if all(len(r["outcomes"]) >= trials for r in runs)}
    observations = [o for o in OBSERVATION_KINDS if any(k[2] == o for k in records)] or list(OBSERVATION_KINDS)
    lines = ["| task | setting | " + " | ".join(observations) + " |", "|---|---|" + "---|" * len(observations)]
    for task in tasks:
        for setting in STUDY_SETTINGS:
            if setting in get_task(task).settings:
                cells = [_cell(records.get((task, setting, o)), trials) for o in observations]
                lines.append(f"| {task} | {setting} | " + " | ".join(cells) + " |")
    means: dict[str, dict[str, float | None]] = {}
    for setting in STUDY_SETTINGS:
        means[setting] = {}
        for o in observations:
            having = [t for t in tasks if setting in get_task(t).settings]
            vals = [rate.get((t, setting, o)) for t in having]
            means[setting][o] = float(np.mean(vals)) if vals and all(v is not None for v in vals) else None
        cells = ["–" if means[setting][o] is None else f"**{means[setting][o]:.0%}**" for o in observations]
        lines.append(f"| **mean** | {setting} | " + " | ".join(cells) + " |")
    novel = {}
    for o in observations:
        vals = [means[s][o] for s in NOVEL]
        novel[o] = float(np.mean(vals)) if all(v is not None for v in vals) else None
    lines.append("| **mean** | instance, category, instruction | "
                 + " | ".join("–" if novel[o] is None else f"**{novel[o]:.0%}**" for o in observations) + " |")

    trainings = {}
    for runs in records.values():
        for r in runs:
            path = Path(r["checkpoint"])
            if path.stem not in trainings and path.is_file():
                s = summary(load_checkpoint(path), path)
                trainings[path.stem] = {k: s[k] for k in ("complete", "step", "steps", "samples", "train_wall_s",
                                                          "feature_s", "bundle")}
    result = {"trials": trials, "success": {f"{t}/{s}/{o}": v for (t, s, o), v in rate.items()},
              "training_runs": {f"{t}/{s}/{o}": len(runs) for (t, s, o), runs in records.items()},
              "mean_per_setting": means, "mean_novel": novel, "trainings": trainings}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "results.json", result)
    text = "\n".join(lines) + "\n"
    for path in [out_dir / "table.md"] + ([Path(table)] if table else []):
        write_atomic(path, text)
    runs = sorted(set(result["training_runs"].values())) or [1]
    if runs == [1]:
        per_cell = f"{trials} trials each"
    else:
        per_cell = f"{trials} trials x {runs[0] if len(runs) == 1 else f'{runs[0]}-{runs[-1]}'} training runs"
    for path in [out_dir / "chart.png"] + ([Path(chart)] if chart else []):
        bar_chart(means, observations, per_cell, path)
    return {**result, "table": text, "out": str(out_dir)}


def bar_chart(means: dict, observations: list[str], per_cell: str, path: Path) -> None:
    """Average success per setting (over the tasks that have it), one bar per observation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"affordance": "#d62728", "rgb": "#7f7f7f", "dinov2": "#1f77b4", "oracle": "#2ca02c",
               "geometry": "#bcbd22"}
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=120)
    width = 0.8 / len(observations)
    x = np.arange(len(STUDY_SETTINGS))
    for i, o in enumerate(observations):
        vals = [means[s][o] for s in STUDY_SETTINGS]
        heights = [0 if v is None else 100 * v for v in vals]
        bars = ax.bar(x + (i - (len(observations) - 1) / 2) * width, heights, width, label=o,
                      color=colours.get(o), edgecolor="black", linewidth=0.5)
        for bar, v in zip(bars, vals):
            ax.text(bar.get_x() + bar.get_width() / 2, bar.get_height() + 1, "n/a" if v is None else f"{100 * v:.0f}",
                    ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, [f"novel {s}" if s != "pose" else "novel pose" for s in STUDY_SETTINGS])
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 110)
    ax.set_title(f"Keyframe policies from 10 demos: mean success over tasks ({per_cell})", fontsize=10)
    ax.legend(ncol=len(observations), fontsize=8, loc="upper right", frameon=False)
    ax.spines[["top", "right"]].set_visible(False)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
