"""What loading a bundle costs, and how much of it is verification, measured in one run.

    python bench/bundle_load.py [--bundle DIR] [--repeats 5] [--threads 2]

Times, as medians of `repeats` after a warm-up call (the page cache warm): opening the bundle (manifest checks,
confinement, file sizes), reading and hashing the files a model loads (sha256 of every byte onnxruntime
then parses), the whole load (`Model`: the above, the sessions, the tokenizer, the text encoder) as a
first start and as a later one (saved optimised graphs, hashes remembered: see docs/runtime.md), the
same sessions built
straight from the file paths without any check (the load before verification, as the baseline), and
`bundle verify` (every file, the int8 backbone too).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import tempfile

from runtime import timed as median_ms  # bench/runtime.py: median ms after one warm-up call


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", help="bundle folder (default: the default bundle)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()

    from uad_lite import Bundle
    from uad_lite.runtime import Model

    bundle = Bundle.open(args.bundle)
    cache = tempfile.mkdtemp(prefix="uad-lite-bench-")  # $UAD_LITE_HOME: saved graphs and remembered hashes
    os.environ["UAD_LITE_HOME"] = cache
    m = bundle.manifest
    loaded = [m["backbone"]["file"], m["backbone"]["pos_embed"], m["head"]["stem"], m["head"]["query"]]
    loaded += [m["text_encoder"][k] for k in ("file", "tokenizer") if k in m["text_encoder"]]
    megabytes = sum(m["files"][n]["bytes"] for n in loaded) / 1e6
    every = sum(f["bytes"] for f in m["files"].values()) / 1e6

    def hash_loaded():
        for name in loaded:
            hashlib.sha256(bundle.file(name).read_bytes()).hexdigest()

    def unverified_load():
        import numpy as np
        import onnxruntime as ort
        from tokenizers import Tokenizer

        options = ort.SessionOptions()
        options.intra_op_num_threads, options.inter_op_num_threads = args.threads, 1
        for name in loaded:
            path = str(bundle.path / name)
            if name.endswith(".onnx"):
                ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
            elif name.endswith(".npy"):
                np.load(path)
            else:
                Tokenizer.from_file(path)

    def whole_load(remembered: bool):
        """`Model` with its text encoder; unless `remembered`, with no saved graphs or hashes (a first start)."""
        if not remembered:
            shutil.rmtree(cache, ignore_errors=True)
            os.makedirs(cache)
        Model(Bundle.open(bundle.path), num_threads=args.threads).text_encoder

    rows = [
        ("open (manifest, confinement, sizes)", median_ms(lambda: Bundle.open(bundle.path), args.repeats)),
        (f"read + sha256 of the {len(loaded)} files a model loads ({megabytes:.0f} MB)",
         median_ms(hash_loaded, args.repeats)),
        ("whole load (`Model`: open, hash, sessions, tokenizer), a first start",
         median_ms(lambda: whole_load(remembered=False), args.repeats)),
        ("baseline: the same sessions from the paths, unchecked", median_ms(unverified_load, args.repeats)),
        ("whole load, a later start (saved optimised graphs, hashes remembered)",
         median_ms(lambda: whole_load(remembered=True), args.repeats)),
        (f"`bundle verify` (all {len(m['files'])} files, {every:.0f} MB)",
         median_ms(lambda: Bundle.open(bundle.path).verify(), args.repeats)),
    ]
    print(f"bundle {bundle.name}; medians of {args.repeats}, page cache warm\n")
    print("| step | ms | against the whole load |")
    print("|---|---|---|")
    shutil.rmtree(cache)
    total = rows[2][1]
    for label, ms in rows:
        print(f"| {label} | {ms:.0f} | {ms / total:.2f}x |")


if __name__ == "__main__":
    main()
