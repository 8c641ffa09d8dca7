"""Runtime benchmark: onnxruntime bundle vs the torch model, on this machine, in one run.

    python bench/runtime.py [--bundle DIR] [--checkpoint PATH] [--threads N] [--repeats N]

Prints a markdown table: backbone latency, one cached query, 10 queries on one image against a torch
path that recomputes the backbone for every query (the authors' `predict`), one query end to end
against torch eager, and the peak RSS of a process that runs only the runtime. The runtime half runs
in a subprocess that never imports torch, so its RSS is the runtime's own.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from PIL import Image

INSTRUCTIONS = [
    "handle of the cup -- region to grasp and lift", "rim of the cup -- region to drink from",
    "inside of the cup -- region that holds the coffee", "saucer -- region to place the cup on",
    "spoon handle -- region to grasp the spoon", "bowl of the spoon -- region to stir with",
    "outer wall of the cup -- region to hold it", "bottom of the cup -- region to set it down",
    "edge of the saucer -- region to carry it", "table surface -- region to put things on",
]


def vga_image() -> Image.Image:
    """The shipped coffee photo at 640x480, the usual robot camera size."""
    from uad_lite.assets import COFFEE

    return Image.open(COFFEE).convert("RGB").resize((640, 480), Image.BICUBIC)


def timed(fn, repeats: int) -> float:
    """Median wall time of `fn()` in milliseconds, after one warm-up call."""
    fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1000)
    return statistics.median(samples)


def runtime_part(bundle: str | None, threads: int, repeats: int) -> dict:
    import resource

    import uad_lite

    image = vga_image()
    model = uad_lite.load(bundle, num_threads=threads)
    a = uad_lite.Affordance(image, model=model)
    grid = a.features.grid
    pixels, positions = model.preprocess(a.image), model._positions(*grid)
    fresh = iter(range(10**9))
    out = {
        "grid": list(grid),
        "backbone_ms": timed(lambda: model._backbone.run(None, {"pixel_values": pixels, "pos_embed": positions}),
                             repeats),
        "features_ms": timed(lambda: model.features(image), repeats),
        "cached_query_ms": timed(lambda: a.query(INSTRUCTIONS[0]), repeats * 5),
        "new_text_query_ms": timed(lambda: a.query(f"{INSTRUCTIONS[1]} {next(fresh)}"), repeats * 5),
    }

    def ten_queries():
        a = uad_lite.Affordance(image, model=model)
        for text in INSTRUCTIONS:
            a.query(text)

    def one_query_end_to_end():
        model._text_cache.clear()
        uad_lite.Affordance(image, model=model).query(INSTRUCTIONS[0])

    out["ten_queries_ms"] = timed(lambda: (model._text_cache.clear(), ten_queries()), repeats)
    out["single_query_ms"] = timed(one_query_end_to_end, repeats)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out["torch_imported"] = "torch" in sys.modules
    return out


def torch_part(checkpoint: str | None, threads: int, repeats: int) -> dict:
    import torch

    from uad_lite.export.bundle import DEFAULT_CHECKPOINT
    from uad_lite.nn.model import TorchAffordanceModel

    torch.set_num_threads(threads)
    model = TorchAffordanceModel.from_checkpoint(checkpoint or DEFAULT_CHECKPOINT)
    image = vga_image()
    x = torch.from_numpy(model.preprocess(__import__("numpy").asarray(image)))
    with torch.no_grad():
        backbone_ms = timed(lambda: model.backbone(x), repeats)
    single_ms = timed(lambda: model.predict(image, INSTRUCTIONS[0]), repeats)
    ten_ms = timed(lambda: [model.predict(image, t) for t in INSTRUCTIONS], max(2, repeats // 2))
    return {"backbone_ms": backbone_ms, "single_query_ms": single_ms, "ten_queries_ms": ten_ms}


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", help="bundle folder (default: the default bundle)")
    ap.add_argument("--checkpoint", help="checkpoint the bundle was built from (default: the shipped head)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--part", choices=["runtime"], help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.part == "runtime":
        print(json.dumps(runtime_part(args.bundle, args.threads, args.repeats)))
        return
    cmd = [sys.executable, __file__, "--part", "runtime", "--threads", str(args.threads),
           "--repeats", str(args.repeats)] + (["--bundle", args.bundle] if args.bundle else [])
    rt = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1])
    tc = torch_part(args.checkpoint, args.threads, args.repeats)
    rows, cols = rt["grid"]
    print(f"machine: {cpu_name()}, {args.threads} threads; image 640x480 -> {cols * 14}x{rows * 14} px "
          f"({rows}x{cols} patches); medians of {args.repeats} runs\n")
    print("| measure | runtime (onnxruntime) | torch eager | ratio |")
    print("|---|---|---|---|")
    print(f"| backbone forward | {rt['backbone_ms']:.0f} ms | {tc['backbone_ms']:.0f} ms | "
          f"{tc['backbone_ms'] / rt['backbone_ms']:.2f}x |")
    print(f"| image features (preprocess + backbone + head stem) | {rt['features_ms']:.0f} ms | | |")
    print(f"| one query, features and text cached | {rt['cached_query_ms']:.1f} ms | | |")
    print(f"| one query, features cached, new text | {rt['new_text_query_ms']:.1f} ms | | |")
    print(f"| one query end to end (new image, new text) | {rt['single_query_ms']:.0f} ms | "
          f"{tc['single_query_ms']:.0f} ms | {tc['single_query_ms'] / rt['single_query_ms']:.2f}x |")
    print(f"| 10 queries on one image (torch recomputes the backbone) | {rt['ten_queries_ms']:.0f} ms | "
          f"{tc['ten_queries_ms']:.0f} ms | {tc['ten_queries_ms'] / rt['ten_queries_ms']:.2f}x |")
    print(f"| peak RSS of the runtime process | {rt['peak_rss_mb']:.0f} MB | | |")
    print(f"\ntorch imported by the runtime process: {rt['torch_imported']}")


if __name__ == "__main__":
    main()
