"""Write a training checkpoint's head as the released folder the repository ships.

    python -m uad_lite.export.release CKPT OUT_DIR

OUT_DIR gets ``config.json`` (model config and training metadata) and ``head.safetensors``; the optimiser
state stays behind. ``uad-lite bundle build --checkpoint OUT_DIR`` exports it.
"""

from __future__ import annotations

import argparse
import sys

from uad_lite.errors import UADError
from uad_lite.nn.model import load_checkpoint, save_head_folder


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m uad_lite.export.release", description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", help="training checkpoint (.pt) written by `uad-lite train`")
    ap.add_argument("out", help="folder to write config.json and head.safetensors into")
    args = ap.parse_args(argv)
    try:
        folder = save_head_folder(args.out, load_checkpoint(args.checkpoint))
    except UADError as e:
        print(f"release: error: {e}", file=sys.stderr)
        return 2
    print(f"head written to {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
