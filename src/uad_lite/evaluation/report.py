"""Summaries and the report: mean and bootstrap interval per metric, per split, and figure grids.

:func:`summarize` turns an :class:`~.runner.Evaluation` into a JSON-ready dict; :func:`write_report`
writes ``summary.md``, ``summary.json``, ``summary.csv`` (one row per split, method and metric),
``comparisons.csv`` (model minus each baseline), ``items.csv`` (every item's scores) and
``figures-NN.png`` (image | ground truth | model | baselines, one row per drawn item).
"""

from __future__ import annotations

import csv
import io
import json
import textwrap
import zlib
from pathlib import Path

import numpy as np

from ..atomic import atomic_path, write_atomic
from ..calibration import expected_calibration_error, reliability
from ..maps import heat_overlay
from ..metrics import HIGHER_IS_BETTER
from .baselines import MODEL

LABELS = {"kld": "KLD", "sim": "SIM", "nss": "NSS", "nss_0.5": "NSS-0.5", "auc": "AUC", "auc_judd": "AUC-Judd",
          "peak_hit": "peak hit", "top_precision": "top-1% precision"}
OVERALL = "overall"
ROWS_PER_FIGURE = 12


def _groups(records: list[dict]) -> list[tuple[str, list[dict]]]:
    splits = sorted({r["split"] for r in records})
    groups = [(s, [r for r in records if r["split"] == s]) for s in splits]
    return groups + [(OVERALL, records)] if len(splits) > 1 else groups


def _interval(samples: np.ndarray, level: float) -> tuple[float, float]:
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(samples, [tail, 100 - tail], axis=0)
    return float(lo), float(hi)


def summarize(evaluation, resamples: int = 2000, seed: int = 0, level: float = 0.95) -> dict:
    """Mean and `level` percentile-bootstrap interval of every metric, per method and per split.

    Items are resampled with replacement, the same draws for every method and metric, so the model's
    difference to each baseline gets a paired interval; ``better`` says the interval excludes zero on
    the model's side. Each split's draws are seeded from `seed` and the split's name.
    """
    metrics, methods = list(evaluation.protocol.metrics), evaluation.methods
    groups = []
    for name, records in _groups(evaluation.scored):
        rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
        draws = rng.integers(0, len(records), size=(resamples, len(records)))
        values = {m: np.array([[r["scores"][m][k] for k in metrics] for r in records]) for m in methods}
        boot = {m: values[m][draws].mean(axis=1) for m in methods}  # resamples x metrics
        scores = {m: {k: dict(zip(("mean", "low", "high"), (float(values[m][:, j].mean()),
                                                          *_interval(boot[m][:, j], level))))
                      for j, k in enumerate(metrics)} for m in methods}
        vs = {}
        if MODEL in methods:
            for b in (m for m in methods if m != MODEL):
                vs[b] = {}
                for j, k in enumerate(metrics):
                    low, high = _interval(boot[MODEL][:, j] - boot[b][:, j], level)
                    vs[b][k] = {"diff": float(values[MODEL][:, j].mean() - values[b][:, j].mean()),
                                "low": low, "high": high, "better": low > 0 if HIGHER_IS_BETTER[k] else high < 0}
        groups.append({"split": name, "n": len(records), "scores": scores, "vs": vs,
                       "calibration": _calibration(records, metrics)})
    return {"run": evaluation.run, "metrics": metrics, "methods": methods,
            "bootstrap": {"resamples": resamples, "seed": seed, "level": level},
            "items": len(evaluation.records), "scored": len(evaluation.scored),
            "skipped": [{"id": r["id"], "reason": r["skipped"]} for r in evaluation.skipped],
            "groups": groups}


def _calibration(records: list[dict], metrics: list[str]) -> dict | None:
    """The model's map maximum read as the probability of a peak hit: ECE and reliability bins (None where
    the protocol has no peak hit or the records carry no maximum)."""
    if "peak_hit" not in metrics or not records or any("model_max" not in r for r in records):
        return None
    values = [r["model_max"] for r in records]
    hits = [r["scores"][MODEL]["peak_hit"] for r in records]
    return {"ece": expected_calibration_error(values, hits), "mean_max": float(np.mean(values)),
            "reliability": reliability(values, hits)}


def _number(value: float, sign: bool = False) -> str:
    """Three decimals, or two significant digits for values too small to show in three."""
    if value != 0 and abs(value) < 0.0005:
        return f"{value:+.1e}" if sign else f"{value:.1e}"
    return f"{value:+.3f}" if sign else f"{value:.3f}"


def _method_label(method: str, run: dict) -> str:
    return f"model ({run['model']['name']})" if method == MODEL and run.get("model") else method


def markdown(summary: dict, figures: list[str] = ()) -> str:
    """The summary as a markdown document (tables per split, then the figures and skipped items)."""
    run, metrics = summary["run"], summary["metrics"]
    boot = summary["bootstrap"]
    data = run["dataset"]
    model = run["model"]["name"] if run.get("model") else "baselines only"
    lines = [f"# Evaluation: {model} on {data['kind']} ({data['path']}), protocol `{run['protocol']}`", "",
             f"{summary['scored']} items scored ({len(summary['skipped'])} skipped). Mean and "
             f"{boot['level']:.0%} bootstrap interval over items ({boot['resamples']} resamples, seed "
             f"{boot['seed']}). Higher is better, except KLD.", ""]
    header = "| method | " + " | ".join(LABELS[k] for k in metrics) + " |"
    rule = "|---" * (len(metrics) + 1) + "|"
    for group in summary["groups"]:
        lines += [f"## Split `{group['split']}` ({group['n']} items)", "", header, rule]
        for method, scores in group["scores"].items():
            cells = [f"{_number(s['mean'])} [{_number(s['low'])}, {_number(s['high'])}]" for s in scores.values()]
            lines.append(f"| {_method_label(method, run)} | " + " | ".join(cells) + " |")
        if group.get("calibration"):
            c = group["calibration"]
            lines += ["", f"Calibration: the model's maximum (mean {_number(c['mean_max'])}) read as the chance that "
                      f"its peak is on the part has an expected calibration error of {_number(c['ece'])}."]
        if group["vs"]:
            lines += ["", "Model minus baseline, paired bootstrap interval (✓ where it excludes 0 on the "
                      "model's side):", "", header.replace("| method |", "| baseline |"), rule]
            for baseline, diffs in group["vs"].items():
                cells = [f"{_number(d['diff'], True)} [{_number(d['low'], True)}, {_number(d['high'], True)}]"
                         f"{' ✓' if d['better'] else ''}"
                         for d in diffs.values()]
                lines.append(f"| {baseline} | " + " | ".join(cells) + " |")
        lines.append("")
    if figures:
        lines += ["## Figures", "", "Image | ground truth | model | baselines; maps min-max normalised per panel.", ""]
        lines += [f"![{name}]({name})" for name in figures] + [""]
    if summary["skipped"]:
        lines += ["## Skipped items", ""] + [f"- `{s['id']}`: {s['reason']}" for s in summary["skipped"]] + [""]
    return "\n".join(lines)


OVERVIEW_METRICS = ("peak_hit", "auc")  # the overview's columns where a protocol has them


def overview(summaries: list[dict]) -> str:
    """One table over several runs (datasets x text fields): per split, each method's mean and interval of
    the key metrics, and the model's paired difference to each baseline (✓ where it excludes 0)."""
    metrics = [k for k in OVERVIEW_METRICS if k in summaries[0]["metrics"]] or summaries[0]["metrics"]
    methods = summaries[0]["methods"]
    baselines = [m for m in methods if m != MODEL] if MODEL in methods else []
    boot, run = summaries[0]["bootstrap"], summaries[0]["run"]
    columns = [f"{m} {LABELS[k]}" for m in methods for k in metrics]
    columns += [f"model - {b} {LABELS[k]}" for b in baselines for k in metrics]
    calibrated = MODEL in methods and all(g.get("calibration") for s in summaries for g in s["groups"])
    columns += ["model ECE"] if calibrated else []
    lines = [f"{_method_label(MODEL, run) if run.get('model') else 'baselines only'}: mean [{boot['level']:.0%} "
             f"bootstrap interval] over items ({boot['resamples']} resamples, seed {boot['seed']}); model minus "
             "baseline intervals are paired, ✓ where they exclude 0 on the model's side.",
             "", "| dataset | text | split | n | " + " | ".join(columns) + " |", "|---" * (len(columns) + 4) + "|"]
    for summary in summaries:
        data = summary["run"]["dataset"]
        name = Path(data["path"]).name if data.get("path") else data["kind"]
        for group in summary["groups"]:
            cells = [f"{_number(group['scores'][m][k]['mean'])} [{_number(group['scores'][m][k]['low'])}, "
                     f"{_number(group['scores'][m][k]['high'])}]" for m in methods for k in metrics]
            for b in baselines:
                for k in metrics:
                    d = group["vs"][b][k]
                    cells.append(f"{_number(d['diff'], True)} [{_number(d['low'], True)}, {_number(d['high'], True)}]"
                                 f"{' ✓' if d['better'] else ''}")
            if calibrated:
                cells.append(_number(group["calibration"]["ece"]))
            lines.append(f"| {name} | {data.get('text_field', '')} | {group['split']} | {group['n']} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _csv(rows: list[list]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    return buffer.getvalue()


def summary_rows(summary: dict) -> list[list]:
    rows = [["split", "n", "method", "metric", "mean", "ci_low", "ci_high"]]
    for g in summary["groups"]:
        for method, scores in g["scores"].items():
            rows += [[g["split"], g["n"], method, k, s["mean"], s["low"], s["high"]] for k, s in scores.items()]
    return rows


def comparison_rows(summary: dict) -> list[list]:
    rows = [["split", "n", "baseline", "metric", "model_minus_baseline", "ci_low", "ci_high", "model_better"]]
    for g in summary["groups"]:
        for baseline, diffs in g["vs"].items():
            rows += [[g["split"], g["n"], baseline, k, d["diff"], d["low"], d["high"], d["better"]]
                     for k, d in diffs.items()]
    return rows


def item_rows(evaluation) -> list[list]:
    metrics, methods = evaluation.protocol.metrics, evaluation.methods
    rows = [["id", "split", "image", "text"] + [f"{m}:{k}" for m in methods for k in metrics]]
    for r in evaluation.scored:
        scores = [r["scores"][m][k] for m in methods for k in metrics]
        rows.append([r["id"], r["split"], r["image"], r["text"]] + scores)
    return rows


def _normalised(values: np.ndarray) -> np.ndarray:
    lo, hi = float(values.min()), float(values.max())
    return (values - lo) / (hi - lo) if hi > lo else np.zeros_like(values)


def figure_grid(evaluation, entries: list, path: Path) -> None:
    """One PNG: a row per entry (record, arrays), columns image | ground truth | model | baselines.

    Maps are min-max normalised per panel; the ground truth's outline (half its maximum) is drawn on every
    panel, and each map's peak is marked with a white cross.
    """
    from matplotlib.figure import Figure

    methods = evaluation.methods
    key = ("auc", "peak_hit") if evaluation.protocol.name == "mask" else ("kld", "sim")
    columns = ["image", "ground truth"] + [_method_label(m, evaluation.run) for m in methods]
    fig = Figure(figsize=(2.4 * len(columns), 2.45 * len(entries) + 0.3), dpi=100)
    axes = fig.subplots(len(entries), len(columns), squeeze=False)
    for row, (record, arrays) in enumerate(entries):
        image, target = arrays["image"], _normalised(arrays["target"])
        maps = [None, target] + [_normalised(arrays[f"map_{m}"]) for m in methods]
        for col, (ax, values) in enumerate(zip(axes[row], maps)):
            ax.imshow(image if values is None else heat_overlay(image, values))
            ax.contour(target, levels=[0.5], colors="lime", linewidths=0.8)
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(columns[col], fontsize=9, fontweight="bold")
            if col >= 2:
                if values.max() > values.min():
                    y, x = np.unravel_index(int(np.argmax(values)), values.shape)
                    ax.plot([x], [y], marker="x", color="white", markersize=7, markeredgewidth=2)
                s = record["scores"][methods[col - 2]]
                ax.text(0.02, 0.03, "  ".join(f"{LABELS[k]} {s[k]:.2f}" for k in key), transform=ax.transAxes,
                        fontsize=7, color="white", backgroundcolor=(0, 0, 0, 0.55))
        where = record["id"] if record["id"].startswith(record["split"]) else f"{record['split']} · {record['id']}"
        caption = [where[:48]] + textwrap.wrap(record["text"], 44)[:2]
        axes[row][0].set_xlabel("\n".join(caption), fontsize=6.5)
    fig.tight_layout()
    fig.savefig(path, format="png")


def reliability_figure(group: dict, path: Path) -> None:
    """The reliability diagram of one split's calibration: observed peak-hit rate against the map's maximum,
    per bin (marker area by count), beside the diagonal of perfect calibration."""
    from matplotlib.figure import Figure

    rows = group["calibration"]["reliability"]
    fig = Figure(figsize=(3.6, 3.4), dpi=110)
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], color="grey", linewidth=0.8, linestyle="--")
    ax.scatter([r["predicted"] for r in rows], [r["observed"] for r in rows], s=[12 + 4 * r["n"] for r in rows],
               alpha=0.7)
    ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="map maximum (bin mean)", ylabel="peak on the part (rate)",
           title=f"{group['split']}: ECE {group['calibration']['ece']:.3f}, {group['n']} items")
    ax.title.set_fontsize(9)
    fig.tight_layout()
    fig.savefig(path, format="png")


def write_report(evaluation, folder: str | Path, summary: dict) -> list[Path]:
    """Write the tables and figure grids into `folder` (each file atomically); return their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figures = []
    for page, start in enumerate(range(0, len(evaluation.figures), ROWS_PER_FIGURE), 1):
        name = f"figures-{page:02d}.png"
        with atomic_path(folder / name) as tmp:
            figure_grid(evaluation, evaluation.figures[start:start + ROWS_PER_FIGURE], tmp)
        figures.append(name)
    for stale in folder.glob("figures-*.png"):  # pages left by an earlier run with more figures
        if stale.name not in figures:
            stale.unlink()
    if summary["groups"] and summary["groups"][-1].get("calibration"):
        with atomic_path(folder / "reliability.png") as tmp:
            reliability_figure(summary["groups"][-1], tmp)
        figures.append("reliability.png")
    outputs = {"summary.md": markdown(summary, figures), "summary.json": json.dumps(summary, indent=2) + "\n",
               "summary.csv": _csv(summary_rows(summary)), "comparisons.csv": _csv(comparison_rows(summary)),
               "items.csv": _csv(item_rows(evaluation))}
    for name, text in outputs.items():
        write_atomic(folder / name, text)
    return [folder / n for n in outputs] + [folder / n for n in figures]
