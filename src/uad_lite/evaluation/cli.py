"""``uad-lite eval``: score the model and its baselines on a benchmark, and write a report.

    uad-lite eval --dataset mask:PATH [--bundle BUNDLE|none] [--baseline NAME ...] [--text-field FIELD]
                  [--protocol mask|uad|locate] [--report DIR] [--json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import ConfigError, UADError
from ..runtime import PRECISIONS
from .baselines import BASELINES


def add_parser(sub) -> None:
    p = sub.add_parser("eval", help="score the model beside its baselines on a benchmark (needs the eval extra)")
    p.add_argument("--dataset", required=True, metavar="KIND:PATH",
                   help="mask:FOLDER (images, masks, annotations.jsonl) or agd20k:FOLDER (AGD20K, or its Seen/Unseen)")
    p.add_argument("--bundle", "--model", dest="model", metavar="BUNDLE",
                   help="bundle folder (default: the default bundle); 'none' runs the baselines alone "
                        "(--model is the earlier name)")
    p.add_argument("--baseline", action="append", metavar="NAME",
                   help=f"a baseline to run beside the model, repeatable: {', '.join(BASELINES)}, or none "
                        "(default: every one that applies)")
    p.add_argument("--text-field", metavar="FIELD",
                   help="mask datasets: the row field holding the text, e.g. question (default: instruction)")
    p.add_argument("--protocol", choices=("mask", "uad", "locate"),
                   help="mask datasets: mask; AGD20K: uad (the paper's, default) or locate (224 x 224, min-max)")
    p.add_argument("--report", type=Path, metavar="DIR",
                   help="write summary.md/.csv/.json, items.csv and figure PNGs here; reruns resume from it")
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
    from .report import markdown, summarize, write_report
    from .runner import evaluate, run_signature
    from .store import MemoryStore, ResultStore

    _check_options(args)
    dataset = open_dataset(args.dataset, args.text_field)
    protocol = protocol_for(dataset, args.protocol)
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
    if dataset.skipped:
        print(f"uad-lite: note: {len(dataset.skipped)} images have no ground truth and are left out "
              f"(first: {dataset.skipped[0]})", file=sys.stderr)
    if args.report:
        store = ResultStore(args.report, run_signature(dataset, protocol, model, methods), restart=args.restart)
    else:
        store = MemoryStore()
    evaluation = evaluate(dataset, protocol, methods, model, store, n_figures=args.figures if args.report else 0,
                          seed=args.seed, limit=args.limit)
    summary = summarize(evaluation, resamples=args.bootstrap, seed=args.seed)
    if args.report:
        written = write_report(evaluation, args.report, summary)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(markdown(summary))
        if args.report:
            print(f"report written to {args.report}: " + ", ".join(p.name for p in written))
    return 0
