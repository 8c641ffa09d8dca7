"""Pilot: do a larger input and sharper renders help small parts? A small room dataset rendered at 3/4 SIDE x SIDE
and cached with the `rooms` preset's preprocessing capped at SIDE pixels (448 is the shipped input).

    python docs/experiments/scripts/resolution_pilot.py OBJECTS WORK SIDE [ROOMS]
    python docs/experiments/scripts/head_sweep.py WORK/features NAME '{"epochs": 4, "train_groups": ["train"]}' \\
        --photos ../shared/eval/roboafford-dev --out RUNS/sweep

OBJECTS is a procedural object folder (`make_model`'s WORK/objects); ROOMS defaults to 150. Prints the stages' times.
"""
import sys, time
from dataclasses import replace
from pathlib import Path
from uad_lite.annotate.registry import registry
from uad_lite.annotate.room_dataset import RoomConfig, RoomDataset, build_rooms
from uad_lite.annotate.rooms import surface_textures
from uad_lite.train.recipe import room_cache
from uad_lite.train.trainer import load_config

objects, work, side = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
rooms = int(sys.argv[4]) if len(sys.argv) > 4 else 150
reg = registry()
assets = reg.create("source", "procedural", {"folder": str(objects)}).assets()
t = time.time()
data = build_rooms(work / "rooms", assets, reg.create("vlm", "parts"),
                   RoomConfig(rooms=rooms, size=(side * 3 // 4, side)), surfaces=list(surface_textures()), progress=False)
print(f"rooms: {len(data)} views in {time.time() - t:.0f} s", flush=True)
config = load_config(None, "rooms")
config = replace(config, model=replace(config.model, preprocess=replace(config.model.preprocess, max_side=side)))
t = time.time()
room_cache(RoomDataset(work / "rooms"), config, work / "features")
print(f"cache: {time.time() - t:.0f} s", flush=True)
