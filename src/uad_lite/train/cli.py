"""``uad-lite train``: train the head on an annotation folder."""

from __future__ import annotations

from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the FiLM head on an annotation dataset (needs the train extra)")
    p.add_argument("--data", type=Path, required=True,
                   help="annotation folder (`uad-lite annotate`) or room dataset (`uad-lite annotate rooms`)")
    p.add_argument("--out", type=Path, required=True, help="checkpoint file to write (CKPT)")
    p.add_argument("--config", type=Path, help="JSON or TOML file overriding the preset's settings")
    p.add_argument("--preset", default="default",
                   help="default, released (the authors' code), paper; for room datasets rooms (the shipped "
                        "model) or rooms-study (the held-out study)")
    p.add_argument("--resume", action="store_true", help="continue CKPT from its last finished epoch")
    p.add_argument("--cache", type=Path, help="feature cache folder (default: CKPT.features)")
    p.set_defaults(func=_train)


def _train(args) -> int:
    from .recipe import run
    from .trainer import load_config

    config = load_config(args.config, args.preset)
    checkpoint = run(args.data, args.out, config, resume=args.resume, cache_dir=args.cache)
    print(f"checkpoint written to {args.out}: {checkpoint.meta['summary']}")
    return 0
