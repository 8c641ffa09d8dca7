"""The generalisation study: every (task, observation kind) policy trained, then evaluated in every setting.

`run_study` trains what is not trained yet (resuming unfinished runs), once per training seed, evaluates every
(task, setting, observation kind, training seed) with one record file per combination
(``<out>/trials/<task>-<setting>-<kind>[-seed<N>].json``; finished trials are kept, so a killed study loses
none), and `write_report` turns the records into ``results.json``, a Markdown table (``table.md``) and a bar
chart (``chart.png``: average success per setting, one bar per observation). A cell pools the trials of every
training run it has records of: one run moves a cell by far more than 15 trials' noise. ``results.json`` gives
each cell's runs with their training seed, episode seeds and the two commands that redo them alone.

A training run whose trials are all recorded is skipped, checkpoint or not: the records folder alone carries a
study to another machine (where an unfinished run is trained again and keeps its trials if its weights come
out the same). One study at a time writes a results folder (a lock, released when its process ends however it
ends); each stage's wall time is printed as it ends and kept in ``stages.json``. Run it in the background and run
it again after a restart: it picks up where it stopped.
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ... import errors
from ...atomic import atomic_path, write_atomic, write_json
from .. import TASKS
from . import STUDY_SETTINGS, robot_home, seed_suffix
from .evaluate import evaluate_policy
from .observations import OBSERVATION_KINDS
from .train import TASK_RECIPES, load_checkpoint, recipe, summary, train_policy

NOVEL = ("instance", "category", "instruction")  # the settings the target averages over (with pose apart)


def default_study_dir() -> Path:
    return robot_home() / "study"


def trial_record(out_dir: Path, task: str, setting: str, kind: str, train_seed: int = 0) -> Path:
    return Path(out_dir) / "trials" / f"{task}-{setting}-{kind}{seed_suffix(train_seed)}.json"


def run_study(tasks=TASKS, kinds=tuple(OBSERVATION_KINDS), settings=STUDY_SETTINGS, trials: int = 15, seed: int = 0,
              out_dir: Path | None = None, bundle=None, overrides: dict | None = None,
              chart: Path | None = None, table: Path | None = None, progress: bool = True,
              train_seeds=(0,)) -> dict:
    """Train and evaluate everything missing (every policy once per training seed in `train_seeds`, with its
    task's recipe, `TASK_RECIPES`, and the `TrainConfig` fields of `overrides` on top, e.g. a pilot's ``steps``;
    each run is evaluated on the same episode seeds), then write the report; returns the report's summary."""
    from ..tasks import get_task

    out_dir = Path(out_dir) if out_dir is not None else default_study_dir()
    with study_lock(out_dir):
        stages = Stages(out_dir / "stages.json")
        for train_seed in train_seeds:
            for task in tasks:
                config, model_config = recipe(TASK_RECIPES[task], **{**(overrides or {}), "seed": train_seed})
                task_settings = [s for s in settings if s in get_task(task).settings]
                for kind in kinds:
                    run = f"{task}-{kind}{seed_suffix(train_seed)}"
                    if _run_recorded(out_dir, task, kind, train_seed, task_settings, trials, config.steps):
                        print(f"[study] {run}: every setting's trials are recorded", file=sys.stderr, flush=True)
                        continue  # on a fresh machine too: its checkpoint is not needed again
                    with stages.timed(f"train {run}"):
                        train_policy(task, kind, bundle=bundle, config=config, model_config=model_config,
                                     progress=progress)
                    for setting in task_settings:
                        with stages.timed(f"eval {task}/{setting}/{kind}{seed_suffix(train_seed)}"):
                            evaluate_policy(task, setting, kind, trials=trials, seed=seed, bundle=bundle,
                                            progress=progress, train_seed=train_seed,
                                            record=trial_record(out_dir, task, setting, kind, train_seed))
        return write_report(out_dir, trials, chart=chart, table=table, tasks=tasks)


def _run_recorded(out_dir: Path, task: str, kind: str, train_seed: int, settings, trials: int, steps: int) -> bool:
    """Whether each of `settings` (settings of `task`) has `trials` recorded trials of the training run (`kind`,
    `train_seed`) trained with the task's recipe for `steps` steps."""
    for setting in settings:
        path = trial_record(out_dir, task, setting, kind, train_seed)
        if not path.is_file():
            return False
        r = json.loads(path.read_text())
        if (r.get("recipe"), r.get("trained_steps")) != (TASK_RECIPES[task], steps) \
                or len(r.get("outcomes", ())) < trials:
            return False
    return True


@contextmanager
def study_lock(out_dir: Path):
    """Hold ``<out_dir>/study.lock`` (with this process's id) for the block; `ConfigError` if another process
    holds it. The operating system releases it when the process ends, killed or not."""
    import fcntl

    out_dir.mkdir(parents=True, exist_ok=True)
    f = open(out_dir / "study.lock", "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "?"
        f.close()
        raise errors.ConfigError(f"a study is already running on {out_dir} (pid {holder}): let it finish or stop "
                                 "it, then run again to continue") from None
    try:
        f.seek(0)
        f.truncate()
        f.write(f"{os.getpid()}\n")
        f.flush()
        yield
    finally:
        f.close()


class Stages:
    """Wall time of each stage of a study: printed when it ends, kept in a JSON file (per stage its longest run:
    the one that did the work, not a resumed run's check that it is done)."""

    def __init__(self, path: Path):
        self.path = path
        self.times = json.loads(path.read_text()) if path.is_file() else {}

    @contextmanager
    def timed(self, name: str):
        t0 = time.perf_counter()
        yield
        seconds = round(time.perf_counter() - t0, 1)
        self.times[name] = max(seconds, self.times.get(name, 0.0))
        write_json(self.path, self.times)
        print(f"[study] {name}: {seconds:.0f} s", file=sys.stderr, flush=True)


def _records(out_dir: Path) -> dict[tuple[str, str, str], list[dict]]:
    """The trial records by (task, setting, observation kind): one per training run, with its ``train_seed``
    (from the record's name, `trial_record`) and ``path``."""
    found: dict[tuple[str, str, str], list[dict]] = {}
    for path in sorted((Path(out_dir) / "trials").glob("*.json")):
        r = json.loads(path.read_text())
        seed = re.search(r"-seed(\d+)$", path.stem)
        r.update(train_seed=int(seed.group(1)) if seed else 0, path=str(path))
        found.setdefault((r["task"], r["setting"], r["obs"]), []).append(r)
    return found


def _cell_runs(runs: list[dict], trials: int) -> list[dict]:
    """Each run of a cell: its training seed, episode seeds, successes, and the commands that redo it."""
    out = []
    for r in runs:
        done = r["outcomes"][:trials]
        seeds = [o["seed"] for o in done]
        first = min(seeds, default=0)
        out.append({"train_seed": r["train_seed"], "episode_seeds": [first, first + trials - 1],
                    "trials_done": len(done), "successes": sum(o["success"] for o in done),
                    "train": _train_command(r),
                    "eval": f"uad-lite robot eval --task {r['task']} --setting {r['setting']} --obs {r['obs']} "
                            f"--train-seed {r['train_seed']} --seed {first} --trials {trials} --record {r['path']}"})
    return out


def _train_command(r: dict) -> str:
    """The `robot train` command of a record's run: the recipe and steps named where they are not the task's."""
    command = f"uad-lite robot train --task {r['task']} --obs {r['obs']} --seed {r['train_seed']}"
    name = r.get("recipe") or TASK_RECIPES[r["task"]]
    if name != TASK_RECIPES[r["task"]]:
        command += f" --recipe {name}"
    if r.get("trained_steps") != recipe(name)[0].steps:
        command += f" --steps {r['trained_steps']}"
    return command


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

    previous = out_dir / "results.json"     # keeps the trainings whose checkpoints another machine held
    trainings = json.loads(previous.read_text()).get("trainings", {}) if previous.is_file() else {}
    for runs in records.values():
        for r in runs:
            path = robot_home() / "policies" / r["policy"]
            if path.is_file():
                s = summary(load_checkpoint(path), path)
                trainings[path.stem] = {k: s[k] for k in ("complete", "step", "steps", "samples", "train_wall_s",
                                                          "feature_s", "bundle")}
    result = {"trials": trials, "success": {f"{t}/{s}/{o}": v for (t, s, o), v in rate.items()},
              "training_runs": {f"{t}/{s}/{o}": len(runs) for (t, s, o), runs in records.items()},
              "mean_per_setting": means, "mean_novel": novel, "trainings": trainings,
              "cells": {f"{t}/{s}/{o}": _cell_runs(runs, trials) for (t, s, o), runs in records.items()}}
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
