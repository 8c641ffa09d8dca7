"""The preprocessing cap (longest side): speed and map quality for several caps, in one run.

    python bench/cap.py --dataset mask:../shared/eval/roboafford-dev [--bundle DIR] [--caps 224 336 448 672 896]

For every cap: the time to compute an image's features (preprocess + backbone + head stem, median of
`--repeats`) on the shipped coffee photo at 640x480 and at 4000x3000, and the model's mean AUC, peak hit
and top-1% precision on the dataset (protocol `mask`, the bundle's default text field). Ratios are
against the bundle's own cap. Prints a markdown table.
"""

from __future__ import annotations

import argparse

from PIL import Image

from runtime import timed  # bench/runtime.py: median wall time in ms after a warm-up


def main() -> None:
    import uad_lite
    from uad_lite.assets import COFFEE
    from uad_lite.evaluation.baselines import build_methods
    from uad_lite.evaluation.datasets import open_dataset
    from uad_lite.evaluation.protocols import protocol_for
    from uad_lite.evaluation.report import summarize
    from uad_lite.evaluation.runner import evaluate
    from uad_lite.evaluation.store import MemoryStore

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True, help="KIND:PATH, as uad-lite eval")
    ap.add_argument("--bundle", help="bundle folder (default: the default bundle)")
    ap.add_argument("--caps", type=int, nargs="+", default=[224, 336, 448, 672, 896])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    dataset = open_dataset(args.dataset)
    protocol = protocol_for(dataset)
    vga = Image.open(COFFEE).convert("RGB").resize((640, 480), Image.BICUBIC)
    photo = vga.resize((4000, 3000), Image.BICUBIC)
    default_cap = uad_lite.load(args.bundle).preprocess.max_side
    rows = []
    for cap in args.caps:
        model = uad_lite.load(args.bundle, num_threads=args.threads, max_side=cap)
        methods = build_methods(model, [], num_threads=args.threads)
        evaluation = evaluate(dataset, protocol, methods, model, MemoryStore(), n_figures=0, progress=False)
        group = summarize(evaluation, resamples=1)["groups"][0]
        means = {k: v["mean"] for k, v in group["scores"]["model"].items()}
        rows.append((cap, model.preprocess.grid(480, 640), timed(lambda: model.features(vga), args.repeats),
                     timed(lambda: model.features(photo), args.repeats), means))
    base = next((r for r in rows if r[0] == default_cap), rows[0])
    print(f"{group['n']} items of {args.dataset}; {args.threads} threads; ratios against the cap {base[0]}\n")
    print("| cap (px) | patches at 640x480 | features 640x480 | features 4000x3000 | time ratio | AUC | peak hit | "
          "top-1% precision |")
    print("|---|---|---|---|---|---|---|---|")
    for cap, grid, vga_ms, photo_ms, m in rows:
        print(f"| {cap} | {grid[0]}x{grid[1]} | {vga_ms:.0f} ms | {photo_ms:.0f} ms | {vga_ms / base[2]:.2f}x | "
              f"{m['auc']:.3f} | {m['peak_hit']:.3f} | {m['top_precision']:.3f} |")


if __name__ == "__main__":
    main()
