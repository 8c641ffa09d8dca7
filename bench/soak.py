"""Soak benchmark: many images through one process, and its resident memory over time (it must plateau).

    python bench/soak.py [--bundle DIR] [--images 200] [--threads 2]
    python bench/soak.py --uploads 8 [--images 200]     # the demo server, 8 clients uploading at once

Each image is a different size and shape (so the position-table cache sees many grids) and gets three
queries, one of them a string never seen before (so the text cache fills); a few are large photos. RSS is
read from /proc after every image. Prints RSS at checkpoints, the growth over the second half of the run,
and whether it plateaus (the second half grows by less than 2 % of the RSS and less than 20 MB).

With ``--uploads N`` the images go to ``uad-lite serve``'s server on 127.0.0.1 instead, as PNG uploads from N
clients at once (each then queried once), and RSS is sampled every 50 ms: the server's bounds (two decodes
at a time, the feature cache) must hold its peak however many clients upload.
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


def serve_uploads(model, count: int, clients: int) -> tuple[list[float], float]:
    """Upload `count` images from `clients` threads to a demo server in this process; (RSS samples, peak)."""
    import http.client
    import io
    import json
    import queue
    import threading

    from uad_lite.demo.server import Demo, DemoServer

    server = DemoServer(Demo(model), "127.0.0.1", 0)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    work: queue.Queue = queue.Queue()
    for rgb in images(count):
        buffer = io.BytesIO()
        Image.fromarray(rgb).save(buffer, "PNG", compress_level=1)
        work.put(buffer.getvalue())
    samples, done = [], threading.Event()

    def sample():
        while not done.is_set():
            samples.append(rss_mb())
            time.sleep(0.05)

    def client():
        connection = http.client.HTTPConnection(*server.server_address[:2], timeout=600)
        while True:
            try:
                data = work.get_nowait()
            except queue.Empty:
                return
            connection.request("POST", "/api/images", data, {"Content-Type": "image/png"})
            image = json.loads(connection.getresponse().read())["image"]
            connection.request("POST", f"/api/images/{image}/query", json.dumps({"instructions": QUERIES}),
                               {"Content-Type": "application/json"})
            assert connection.getresponse().read()
            trace.append(rss_mb())

    trace: list[float] = []
    sampler = threading.Thread(target=sample)
    sampler.start()
    threads = [threading.Thread(target=client) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    done.set()
    sampler.join()
    server.shutdown()
    server.server_close()
    return trace, max(samples)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", help="bundle folder (default: the default bundle)")
    ap.add_argument("--images", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--uploads", type=int, metavar="CLIENTS", help="upload to the demo server from this many clients")
    args = ap.parse_args()

    import uad_lite

    start = time.perf_counter()
    model = uad_lite.load(args.bundle, num_threads=args.threads)
    loaded = rss_mb()
    trace = []
    if args.uploads:
        trace, peak = serve_uploads(model, args.images, args.uploads)
        print(f"{args.uploads} clients uploading at once: peak RSS {peak:.0f} MB (sampled every 50 ms)")
    for i, rgb in enumerate(images(0 if args.uploads else args.images), 1):
        maps = uad_lite.Affordance(rgb, model=model).query(QUERIES + [f"part number {i} -- region to touch"])
        assert len(maps) == 3
        trace.append(rss_mb())
        if i % 10 == 0:
            print(f"{i} images: RSS {trace[-1]:.0f} MB", flush=True)
    seconds = time.perf_counter() - start
    half = trace[len(trace) // 2 - 1]
    growth = trace[-1] - half
    plateau = growth < 0.02 * trace[-1] and growth < 20
    print(f"{args.images} images, {len(QUERIES) if args.uploads else 3} queries each, {args.threads} threads, {seconds:.0f} s; RSS after loading "
          f"the bundle {loaded:.0f} MB\n")
    print("| images done | RSS (MB) |")
    print("|---|---|")
    for n in (c for c in CHECKPOINTS if c <= args.images):
        print(f"| {n} | {trace[n - 1]:.0f} |")
    print(f"\nsecond half (images {len(trace) // 2} to {len(trace)}): {growth:+.1f} MB; "
          f"peak {max(trace):.0f} MB; plateau: {'yes' if plateau else 'NO'}")


if __name__ == "__main__":
    main()
