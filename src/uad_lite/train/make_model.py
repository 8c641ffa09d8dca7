"""The default model's whole recipe as one resumable command (``make model``, ``make study``):

    python -m uad_lite.train.make_model --work RUNS/model [--release export/default_model] [--heads model,study]

Stages, each resumable and timed (printed, and kept in ``WORK/stages.json``):

1. ``generate``: the procedural factory's objects (``--count`` per category), written once as GLBs;
2. ``rooms``: rooms staged from them and rendered from several viewpoints, with part masks;
3. ``cache``: every view once through the backbone, with its targets;
4. ``train NAME``: a head on the cache: ``model`` (the ``rooms`` preset, every category in its training
   rooms: the shipped head) and/or ``study`` (the ``rooms-study`` preset: the held-out study, on rooms of
   its own that hold categories and instances out, stages ``study-rooms`` and ``study-cache``);
   ``calibrate NAME``: its map values fitted on the val rooms (:mod:`uad_lite.train.calibrate`);
5. ``release``: the model's head as ``config.json`` + ``head.safetensors`` (into ``--release``);
6. ``evaluate NAME``: the head exported as a bundle and scored on its rendered held-out set, beside the
   baselines (``WORK/NAME.report``).

A rerun skips what is done; a killed stage resumes where it stopped.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from ..atomic import write_json
from ..errors import ConfigError, UADError

# Each head's training preset, and how its rooms split the objects. The shipped model has every category in
# training rooms: a held-out category comes up only in the few rooms built around a held-out object.
HEADS = {"model": ("rooms", {"novel_categories": 0.0, "novel_instances": 0.0, "heldout_rooms": 0.0}),
         "study": ("rooms-study", {})}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m uad_lite.train.make_model", description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True, help="working folder (objects, rooms, cache, checkpoints)")
    ap.add_argument("--release", type=Path, help="write the model's head here (e.g. export/default_model)")
    ap.add_argument("--heads", default="model", help="heads to train, comma-separated: model, study (default: model)")
    ap.add_argument("--count", type=int, default=30, help="objects per category (default 30)")
    ap.add_argument("--rooms", type=int, default=700, help="rooms (default 700)")
    ap.add_argument("--views", type=int, default=6, help="views per room (default 6)")
    ap.add_argument("--epochs", type=int, help="override the presets' epochs")
    ap.add_argument("--data-only", action="store_true", help="stop after the feature cache")
    ap.add_argument("--no-evaluate", action="store_true", help="skip the held-out evaluation")
    args = ap.parse_args(argv)
    try:
        heads = [h.strip() for h in args.heads.split(",") if h.strip()]
        unknown = [h for h in heads if h not in HEADS]
        if unknown or not heads:
            raise ConfigError(f"--heads takes {', '.join(HEADS)}, got {args.heads!r}")
        run(args.work, heads, args.release, args.count, args.rooms, args.views, args.epochs, args.data_only,
            not args.no_evaluate)
    except UADError as e:
        print(f"make_model: error: {e}", file=sys.stderr)
        return 2
    return 0


class Stages:
    """Times each stage, prints it, and keeps the record in ``stages.json`` (atomically)."""

    def __init__(self, work: Path):
        self.path = work / "stages.json"
        self.record = json.loads(self.path.read_text()) if self.path.exists() else {}

    def run(self, name: str, fn):
        print(f"[{name}] ...", flush=True)
        t0 = time.time()
        result = fn()
        seconds = round(time.time() - t0, 1)
        self.record.setdefault(name, []).append(seconds)
        write_json(self.path, self.record)
        print(f"[{name}] {seconds:.0f} s", flush=True)
        return result


def run(work: Path, heads: list[str], release: Path | None = None, count: int = 30, rooms: int = 700,
        views: int = 6, epochs: int | None = None, data_only: bool = False, evaluate: bool = True) -> None:
    from ..annotate.registry import registry
    from ..annotate.room_dataset import RoomConfig, RoomDataset, build_rooms
    from ..annotate.rooms import surface_textures
    from ..nn.model import load_checkpoint, save_head_folder
    from .cache import FeatureCache
    from .recipe import room_cache, run_rooms
    from .trainer import load_config

    work.mkdir(parents=True, exist_ok=True)
    stages = Stages(work)
    reg = registry()
    source = reg.create("source", "procedural", {"count": count, "folder": str(work / "objects")})
    assets = stages.run("generate", source.assets)
    folders = {}
    for name in heads:
        prefix = "" if name == "model" else f"{name}-"      # the model's folders keep their plain names
        data, cache = work / f"{prefix}rooms", work / f"{prefix}features"
        config = RoomConfig(rooms=rooms, views=views, **HEADS[name][1])
        stages.run(f"{prefix}rooms", lambda: build_rooms(data, assets, reg.create("vlm", "parts"), config,
                                                         surfaces=list(surface_textures())))
        stages.run(f"{prefix}cache", lambda: room_cache(RoomDataset(data), load_config(None, "rooms"), cache))
        folders[name] = data, cache
    if data_only:
        return
    for name in heads:
        data, cache = folders[name]
        config = load_config(None, HEADS[name][0])
        if epochs:
            config = replace(config, epochs=epochs)
        checkpoint = work / f"{name}.pt"
        if not (checkpoint.exists() and _epochs_done(checkpoint) >= config.epochs):
            stages.run(f"train {name}", lambda: run_rooms(data, checkpoint, config, resume=checkpoint.exists(),
                                                          cache_dir=cache))
        if "calibration" not in load_checkpoint(checkpoint).meta:
            _calibrate(stages, name, checkpoint, FeatureCache(cache))
        if name == "model" and release:
            stages.run("release", lambda: save_head_folder(release, load_checkpoint(checkpoint)))
        if evaluate:
            stages.run(f"evaluate {name}", lambda: _evaluate(work, name, checkpoint))
    print(f"stage times (s): {json.dumps(stages.record)}")


def _calibrate(stages: Stages, name: str, checkpoint: Path, cache) -> None:
    """The `calibrate NAME` stage; a cache too small to fit on (no val rooms: tiny runs) leaves the head
    uncalibrated, and says so."""
    from .calibrate import calibrate_checkpoint

    try:
        record = stages.run(f"calibrate {name}", lambda: calibrate_checkpoint(checkpoint, cache))
    except ConfigError as e:
        print(f"[calibrate {name}] skipped, the head stays uncalibrated: {e}", flush=True)
        return
    print(f"calibration on the val rooms: ECE {record['ece_before']} -> {record['ece']}; absent objects below "
          f"{record['absent_below']['score']}: {record['absent_below']['share']:.0%}", flush=True)


def _epochs_done(checkpoint: Path) -> int:
    from ..nn.model import load_checkpoint

    history = load_checkpoint(checkpoint).meta.get("history", [])
    return history[-1]["epoch"] if history else 0


def _evaluate(work: Path, name: str, checkpoint: Path) -> None:
    """Export the head as a bundle and score it on its rendered held-out set beside the saliency baseline
    (resumable report), as ``uad-lite bundle build`` and ``uad-lite eval`` would."""
    from ..evaluation.baselines import build_methods
    from ..evaluation.datasets import open_dataset
    from ..evaluation.protocols import protocol_for
    from ..evaluation.report import markdown
    from ..evaluation.runner import evaluate_into
    from ..export import build_bundle
    from ..runtime import load

    bundle = build_bundle(checkpoint, work / f"{name}.bundle", int8=False, force=True)
    model = load(bundle.path)
    dataset = open_dataset(f"mask:{checkpoint}.heldout", None)
    report = work / f"{name}.report"
    _, summary, _ = evaluate_into(dataset, protocol_for(dataset, None), model, build_methods(model, ["saliency"]),
                                  report, figures=12)
    print(markdown(summary))
    print(f"report written to {report}")


if __name__ == "__main__":
    sys.exit(main())
