"""Training benchmark: an epoch read from the feature cache vs an epoch that recomputes the backbone.

    python bench/train.py --data DIR [--scenes 64] [--batch-size 8]

Both sides train the same head on the same synthesised scenes. Without the cache, every epoch must
load the views, compose the scenes and run DINOv2 on each (what building the cache does once); with
the cache, an epoch reads fp16 features from a memory map. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import torch


def main() -> None:
    from uad_lite.annotate.dataset import AnnotationDataset
    from uad_lite.nn.backbones import load_backbone
    from uad_lite.nn.text import load_text_encoder
    from uad_lite.train.cache import CacheConfig, build_cache
    from uad_lite.train.data import make_splits, training_views
    from uad_lite.train.trainer import TrainConfig, train

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="annotation folder")
    ap.add_argument("--scenes", type=int, default=64)
    ap.add_argument("--batch-size", type=int, default=8)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    dataset = AnnotationDataset(args.data)
    splits = make_splits(dataset)
    views, assignment = training_views(dataset, splits)
    rng = np.random.default_rng(0)
    views = [views[i] for i in rng.choice(len(views), size=min(args.scenes, len(views)), replace=False)]
    assignment = {v.object_id: "train" for v in views}
    config = TrainConfig(epochs=1, batch_size=args.batch_size)
    preprocess = config.model.preprocess
    grid = preprocess.grid(*config.cache.canvas)
    backbone = load_backbone(**config.model.backbone)
    text = load_text_encoder(**config.model.text_encoder)

    @torch.no_grad()
    def extract(rgb):
        return backbone(torch.from_numpy(preprocess(rgb)))[0].numpy()

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        cache = build_cache(f"{tmp}/cache", views, assignment, extract, lambda t: np.asarray(text.encode(t)), grid,
                            backbone.dim, CacheConfig(scenes_per_view=1.0), progress=False)
        build_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        train(cache, config, f"{tmp}/ck.pt", progress=False, log=lambda *_: None)
        cached_s = time.perf_counter() - t0
    n = cache.meta["scenes"]
    recompute_s = build_s + cached_s
    print(f"{n} scenes of {config.cache.canvas[1]}x{config.cache.canvas[0]} px ({grid[0]}x{grid[1]} patches), "
          f"batch {args.batch_size}, {args.threads} threads\n")
    print("| epoch | seconds | per scene | ratio |")
    print("|---|---|---|---|")
    print(f"| recomputing the backbone (load, compose, DINOv2, train step) | {recompute_s:.1f} | "
          f"{recompute_s / n * 1000:.0f} ms | 1.00x |")
    print(f"| from the feature cache (read fp16, train step) | {cached_s:.1f} | {cached_s / n * 1000:.0f} ms | "
          f"{recompute_s / cached_s:.1f}x faster |")


if __name__ == "__main__":
    main()
