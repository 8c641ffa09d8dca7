"""``uad-lite eval``: score the model and its baselines on a benchmark, and write a report.

    uad-lite eval --dataset mask:PATH [--bundle BUNDLE|none] [--baseline NAME ...] [--text-field FIELD]
                  [--protocol mask|uad|locate] [--report DIR] [--json]

``--dataset`` and ``--text-field`` repeat: every dataset is scored with every text field (one backbone load),
and one overview table follows, e.g. both dev sets with both wordings beside the saliency baseline.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

from ..errors import ConfigError, UADError
from ..runtime import PRECISIONS
from .baselines import BASELINES

POOLED = "pooled"


def add_parser(sub) -> None:
    p = sub.add_parser("eval", help="score the model beside its baselines on a benchmark (needs the eval extra)")
    p.add_argument("--dataset", required=True, action="append", metavar="KIND:PATH",
                   help="mask:FOLDER (images, masks, annotations.jsonl) or agd20k:FOLDER (AGD20K, or its Seen/Unseen); "
                        "repeatable")
    p.add_argument("--bundle", "--model", dest="model", metavar="BUNDLE",
                   help="bundle folder (default: the default bundle); 'none' runs the baselines alone "
                        "(--model is the earlier name)")
    p.add_argument("--baseline", action="append", metavar="NAME",
                   help=f"a baseline to run beside the model, repeatable: {', '.join(BASELINES)}, bundle:PATH "
                        "(another bundle, e.g. the previous model), or none (default: every one that applies)")
    p.add_argument("--text-field", action="append", metavar="FIELD",
                   help="mask datasets: the row field holding the text, e.g. question (default: instruction); "
                        "repeatable")
    p.add_argument("--protocol", choices=("mask", "uad", "locate"),
                   help="mask datasets: mask; AGD20K: uad (the paper's, default) or locate (224 x 224, min-max)")
    p.add_argument("--report", type=Path, metavar="DIR",
                   help="write summary.md/.csv/.json, items.csv and figure PNGs here (one subfolder per dataset "
                        "and field when there are several); reruns resume from it")
    p.add_argument("--restart", action="store_true", help="discard the results already in --report")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--limit", type=int, metavar="N", help="evaluate only the first N items")
    p.add_argument("--figures", type=int, default=24, metavar="N",
                   help="figure rows: a seeded sample of N items, all if fewer (default 24, 0 for none)")
    p.add_argument("--bootstrap", type=int, default=2000, metavar="N", help="bootstrap resamples (default 2000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap and the figure sample (default 0)")
    p.add_argument("--threads", type=int, help="onnxruntime threads (default: all CPUs)")
    p.add_argument("--precision", choices=PRECISIONS, help="the model's backbone precision (default: fp32)")
    p.add_argument("--max-side", type=int, metavar="PX", help="the model's cap on the longest side (default: the bundle's)")
    p.set_defaults(func=_eval)


def _check_options(args) -> None:
    for name, low in (("limit", 1), ("figures", 0), ("bootstrap", 1), ("threads", 1)):
        value = getattr(args, name)
        if value is not None and value < low:
            raise ConfigError(f"--{name} must be at least {low}, got {value}")
    if args.restart and not args.report:
        raise ConfigError("--restart needs --report")


def _eval(args) -> int:
    try:
        import matplotlib  # noqa: F401  (the figures)
        import tqdm  # noqa: F401  (the progress bar)
    except ImportError as e:
        raise UADError(f"uad-lite eval needs the eval extra (pip install 'uad-lite[eval]'): {e}") from None
    from ..runtime import load
    from .baselines import build_methods
    from .datasets import open_dataset
    from .protocols import protocol_for
    from .report import markdown, overview, summarize

    _check_options(args)
    fields = args.text_field or [None]
    runs = []
    for spec, field in itertools.product(args.dataset, fields):
        dataset = open_dataset(spec, field)
        runs.append((spec, field, dataset, protocol_for(dataset, args.protocol)))
    names = [run_name(spec, field) for spec, field, _, _ in runs]
    if args.report and len(set(names)) < len(names):
        raise ConfigError(f"--report needs one subfolder per dataset and field, but {names} names one twice")
    model = None if args.model == "none" else load(args.model, num_threads=args.threads, precision=args.precision,
                                                   max_side=args.max_side)
    baselines = args.baseline
    if baselines is not None and "none" in baselines:
        if baselines != ["none"]:
            raise ConfigError("--baseline none cannot be combined with named baselines")
        baselines = []
    methods = build_methods(model, baselines, num_threads=args.threads)
    if not methods:
        raise ConfigError("nothing to evaluate: --model none and --baseline none")
    summaries, evaluations = [], []
    for spec, field, dataset, protocol in runs:
        report = args.report / run_name(spec, field) if args.report and len(runs) > 1 else args.report
        evaluation, summary, written = _evaluate_one(args, dataset, protocol, model, methods, report)
        summaries.append(summary)
        evaluations.append(evaluation)
        if args.json:
            continue
        if len(runs) == 1:
            print(markdown(summary))
        if report:
            print(f"report written to {report}: " + ", ".join(p.name for p in written))
    if len(runs) > 1 and len({r[3].name for r in runs}) == 1:
        summaries.append(summarize(pooled(evaluations), resamples=args.bootstrap, seed=args.seed))
    if args.json:
        print(json.dumps(summaries[0] if len(runs) == 1 else summaries, indent=2))
    elif len(runs) > 1:
        print(overview(summaries))
    return 0


def pooled(evaluations: list) -> "Evaluation":
    """Every scored item of several runs of one protocol as one split, ``pooled``: the decision row."""
    from .runner import Evaluation

    first = evaluations[0]
    records = [dict(r, split=POOLED) for e in evaluations for r in e.scored]
    run = dict(first.run, dataset={"kind": "all", "text_field": "all", "items": len(records)})
    return Evaluation(None, first.protocol, first.methods, records, [], run)


def run_name(spec: str, field: str | None) -> str:
    """A report subfolder's name for one dataset and text field: ``umd-i-question``."""
    name = Path(spec.partition(":")[2]).resolve().name or "dataset"
    return f"{name}-{field}" if field else name


def _evaluate_one(args, dataset, protocol, model, methods, report: Path | None) -> tuple:
    from .runner import evaluate_into

    return evaluate_into(dataset, protocol, model, methods, report, restart=args.restart, figures=args.figures,
                         seed=args.seed, limit=args.limit, bootstrap=args.bootstrap)
