"""Soak benchmark: many images through one process, and its resident memory over time (it must plateau).

    python bench/soak.py [--bundle DIR] [--images 200] [--threads 2]

Each image is a different size and shape (so the position-table cache sees many grids) and gets three
queries, one of them a string never seen before (so the text cache fills); a few are large photos. RSS is
read from /proc after every image. Prints RSS at checkpoints, the growth over the second half of the run,
and whether it plateaus (the second half grows by less than 2 % of the RSS and less than 20 MB).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from PIL import Image

QUERIES = ["handle of the cup -- region to grasp and lift", "rim of the cup -- region to drink from"]
CHECKPOINTS = (1, 10, 25, 50, 100, 150, 200, 300, 500)


def rss_mb() -> float:
    """This process's resident memory now (Linux)."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def images(count: int, seed: int = 0):
    """`count` images cut from the shipped photos at random sizes (every tenth a 12-megapixel one)."""
    from uad_lite.assets import EXAMPLES

    rng = np.random.default_rng(seed)
    photos = [Image.open(p).convert("RGB") for p in EXAMPLES]
    for i in range(count):
        w, h = ((4000, 3000) if i % 10 == 9 else (int(rng.integers(160, 1600)), int(rng.integers(120, 1200))))
        photo = photos[i % len(photos)]
        yield np.asarray(photo.resize((w, h), Image.BILINEAR))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", help="bundle folder (default: the default bundle)")
    ap.add_argument("--images", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()

    import uad_lite

    start = time.perf_counter()
    model = uad_lite.load(args.bundle, num_threads=args.threads)
    loaded = rss_mb()
    trace = []
    for i, rgb in enumerate(images(args.images), 1):
        maps = uad_lite.Affordance(rgb, model=model).query(QUERIES + [f"part number {i} -- region to touch"])
        assert len(maps) == 3
        trace.append(rss_mb())
        if i % 10 == 0:
            print(f"{i} images: RSS {trace[-1]:.0f} MB", flush=True)
    seconds = time.perf_counter() - start
    half = trace[len(trace) // 2 - 1]
    growth = trace[-1] - half
    plateau = growth < 0.02 * trace[-1] and growth < 20
    print(f"{args.images} images, 3 queries each, {args.threads} threads, {seconds:.0f} s; RSS after loading "
          f"the bundle {loaded:.0f} MB\n")
    print("| images done | RSS (MB) |")
    print("|---|---|")
    for n in (c for c in CHECKPOINTS if c <= args.images):
        print(f"| {n} | {trace[n - 1]:.0f} |")
    print(f"\nsecond half (images {len(trace) // 2} to {len(trace)}): {growth:+.1f} MB; "
          f"peak {max(trace):.0f} MB; plateau: {'yes' if plateau else 'NO'}")


if __name__ == "__main__":
    main()
