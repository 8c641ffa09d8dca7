"""Runtime benchmark: onnxruntime bundle vs the torch model, on this machine, in one run.

    python bench/runtime.py [--bundle DIR] [--checkpoint PATH] [--threads N] [--repeats N] [--starts N] [--no-torch]

Prints a markdown table: backbone latency, one cached query, 10 queries on one image against a torch
path that recomputes the backbone for every query (the authors' `predict`), one query end to end
against torch eager, and the peak RSS of a process that runs only the runtime. The runtime half runs
in a subprocess that never imports torch, so its RSS is the runtime's own.

Then the start-up: fresh processes that import uad_lite, load the bundle and make one map, first with an
empty session cache (the first start after `bundle build`) and then with its saved optimised graphs
(every later start), each against the warm image pass that the same process measures afterwards.
Without torch installed (or with --no-torch), the torch column is left out.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

START_KINDS = {
    "first": "first (no saved optimised graphs yet, every file hashed: a new bundle or onnxruntime)",
    "later": "later (saved optimised graphs, hashes remembered)",
    "rehashed": "later, hashes forgotten (saved graphs, every file read and hashed again)",
}
INSTRUCTIONS = [
    "handle of the cup -- region to grasp and lift", "rim of the cup -- region to drink from",
    "inside of the cup -- region that holds the coffee", "saucer -- region to place the cup on",
    "spoon handle -- region to grasp the spoon", "bowl of the spoon -- region to stir with",
    "outer wall of the cup -- region to hold it", "bottom of the cup -- region to set it down",
    "edge of the saucer -- region to carry it", "table surface -- region to put things on",
]


def vga_image():
    """The shipped coffee photo at 640x480, the usual robot camera size."""
    from PIL import Image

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


def start_part(bundle: str | None, threads: int, repeats: int) -> dict:
    """Run in a fresh process: import + load + first map, then the warm image pass (median of `repeats`);
    wall times, and the process's CPU time (all threads) beside them."""
    t0, c0 = time.perf_counter(), time.process_time()
    import uad_lite

    t1 = time.perf_counter()
    model = uad_lite.load(bundle, num_threads=threads)
    t2 = time.perf_counter()
    image = vga_image()
    t3 = time.perf_counter()
    uad_lite.Affordance(image, model=model).query(INSTRUCTIONS[0])
    t4, c4 = time.perf_counter(), time.process_time()

    def warm_pass():
        uad_lite.Affordance(image, model=model).query(INSTRUCTIONS[0])

    warm = timed(warm_pass, repeats)
    c5 = time.process_time()
    for _ in range(repeats):
        warm_pass()
    warm_cpu = (time.process_time() - c5) / repeats
    return {"import_ms": (t1 - t0) * 1000, "load_ms": (t2 - t1) * 1000, "first_map_ms": (t4 - t3) * 1000,
            "start_ms": (t4 - t3 + t2 - t0) * 1000, "warm_pass_ms": warm,
            "start_cpu_ms": (c4 - c0) * 1000, "warm_pass_cpu_ms": warm_cpu * 1000}


def starts(bundle: str | None, threads: int, repeats: int, runs: int) -> dict:
    """Fresh processes, `runs` of each kind, each series in an empty ``$UAD_LITE_HOME``: the first start
    (no saved optimised graphs, every file hashed), later starts (saved graphs, the files' hashes
    remembered), and a later start whose remembered hashes were removed (the files read and hashed again:
    the cost of verification in a start)."""
    from uad_lite.bundle import default_bundle_path

    bundle = str(Path(bundle).resolve() if bundle else default_bundle_path())
    results = {kind: [] for kind in START_KINDS}
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as home:
            env = {**os.environ, "UAD_LITE_HOME": home}
            cmd = [sys.executable, __file__, "--part", "start", "--bundle", bundle, "--threads", str(threads),
                   "--repeats", str(repeats)]
            for kind in START_KINDS:
                if kind == "rehashed":
                    shutil.rmtree(Path(home) / "verified")
                done = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
                results[kind].append(json.loads(done.stdout.strip().splitlines()[-1]))
    return {kind: {k: statistics.median(r[k] for r in rows) for k in rows[0]} for kind, rows in results.items()}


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
    ap.add_argument("--starts", type=int, default=3, help="fresh processes per start-up measure (medians)")
    ap.add_argument("--no-torch", action="store_true", help="leave out the torch eager baseline")
    ap.add_argument("--part", choices=["runtime", "start"], help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.part:
        part = {"runtime": runtime_part, "start": start_part}[args.part]
        print(json.dumps(part(args.bundle, args.threads, args.repeats)))
        return
    cmd = [sys.executable, __file__, "--part", "runtime", "--threads", str(args.threads),
           "--repeats", str(args.repeats)] + (["--bundle", args.bundle] if args.bundle else [])
    rt = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1])
    try:
        tc = None if args.no_torch else torch_part(args.checkpoint, args.threads, args.repeats)
    except ImportError:
        tc = None
    rows, cols = rt["grid"]
    print(f"machine: {cpu_name()}, {args.threads} threads; image 640x480 -> {cols * 14}x{rows * 14} px "
          f"({rows}x{cols} patches); medians of {args.repeats} runs\n")
    print("| measure | runtime (onnxruntime) | torch eager | ratio |")
    print("|---|---|---|---|")
    for label, key, digits in (("backbone forward", "backbone_ms", 0),
                               ("image features (preprocess + backbone + head stem)", "features_ms", 0),
                               ("one query, features and text cached", "cached_query_ms", 1),
                               ("one query, features cached, new text", "new_text_query_ms", 1),
                               ("one query end to end (new image, new text)", "single_query_ms", 0),
                               ("10 queries on one image (torch recomputes the backbone)", "ten_queries_ms", 0)):
        theirs = tc.get(key) if tc else None
        print(f"| {label} | {rt[key]:.{digits}f} ms | " + (f"{theirs:.0f} ms | {theirs / rt[key]:.2f}x |"
                                                            if theirs else "| |"))
    print(f"| peak RSS of the runtime process | {rt['peak_rss_mb']:.0f} MB | | |")
    print(f"\ntorch imported by the runtime process: {rt['torch_imported']}\n")

    st = starts(args.bundle, args.threads, args.repeats, args.starts)
    print(f"start-up of a fresh process (medians of {args.starts} processes each): import + load + first map, "
          "against the warm image pass (Affordance + one query, text cached) of the same process\n")
    print("| start | import | load | first map | import + load + first map | warm pass | overhead "
          "(start - warm pass) | overhead / warm pass | CPU time: start, warm pass, overhead / warm pass |")
    print("|---|---|---|---|---|---|---|---|---|")
    for kind, label in START_KINDS.items():
        r = st[kind]
        overhead = r["start_ms"] - r["warm_pass_ms"]
        cpu_ratio = (r["start_cpu_ms"] - r["warm_pass_cpu_ms"]) / r["warm_pass_cpu_ms"]
        print(f"| {label} | {r['import_ms']:.0f} ms | {r['load_ms']:.0f} ms | {r['first_map_ms']:.0f} ms | "
              f"{r['start_ms']:.0f} ms | {r['warm_pass_ms']:.0f} ms | {overhead:.0f} ms | "
              f"{overhead / r['warm_pass_ms']:.2f}x | {r['start_cpu_ms']:.0f} ms, {r['warm_pass_cpu_ms']:.0f} ms, "
              f"{cpu_ratio:.2f}x |")


if __name__ == "__main__":
    main()
