"""Training on a room dataset: the view cache (tasks, phrasings, negatives), held-out phrasings, the
shipped and the study presets, and the rendered held-out evaluation set."""

import json
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from tiny import DIM, LANG, tiny_backbone, tiny_text_encoder
from uad_lite.annotate.registry import registry
from uad_lite.annotate.room_dataset import RoomConfig, build_rooms
from uad_lite.nn.head import HeadConfig
from uad_lite.nn.model import ModelConfig
from uad_lite.preprocess import Preprocess
from uad_lite.calibration import Calibration
from uad_lite.nn.model import load_checkpoint
from uad_lite.train.cache import FeatureCache
from uad_lite.train.calibrate import calibrate_checkpoint, load_head, peak_outcomes
from uad_lite.train.data import SplitConfig, hold_out_phrasings
from uad_lite.train.recipe import run
from uad_lite.train.trainer import cache_batch, load_config, phrasing_table, same_part_negatives

TINY_MODEL = ModelConfig(head=HeadConfig(in_channels=DIM, lang_dim=LANG, filters=(16, 8, 1)),
                         preprocess=Preprocess(max_side=112))


@pytest.fixture(scope="module")
def rooms(tmp_path_factory):
    root = tmp_path_factory.mktemp("rooms")
    assets = registry().create("source", "procedural", {"count": 3, "folder": str(root / "objects"),
                                                        "categories": "mug,bowl,cabinet,bottle,pan,knife"}).assets()
    config = RoomConfig(rooms=8, views=3, size=(96, 128), objects=(3, 4), heldout_rooms=0.3, val_rooms=0.3,
                        novel_categories=0.2, min_pixels=4)
    return build_rooms(root / "rooms", assets, registry().create("vlm", "parts"), config, progress=False)


def test_phrasings_held_out_keep_every_task_two_and_its_template():
    tasks = {"mug": {"handle": ["t0", "a", "b", "c"], "inside": ["u0", "d", "e"]}, "pan": {"handle": ["p0", "f"]}}
    held = hold_out_phrasings(tasks, SplitConfig(novel_instruction=0.5))
    assert held and not {"t0", "u0", "p0", "f"} & set(held)
    for parts in tasks.values():
        for texts in parts.values():
            assert len(set(texts) - set(held)) >= 2


@pytest.mark.parametrize("preset", ["rooms", "rooms-study"])
def test_room_training_end_to_end(rooms, tmp_path, preset):
    config = replace(load_config(None, preset), epochs=4, batch_size=4, model=TINY_MODEL)
    out = tmp_path / "ck.pt"
    ck = run(rooms.folder, out, config, backbone=tiny_backbone(), text_encoder=tiny_text_encoder(tmp_path / "t"),
             log=lambda *_: None)
    cache = FeatureCache(tmp_path / "ck.pt.features")
    assert cache.complete and cache.meta["scenes"] == len(rooms)
    assert all(len(t) >= 1 for t in cache.tasks) and len(cache.instructions) == sum(len(t) for t in cache.tasks)
    filled = cache.slots >= 0
    assert filled.any(axis=1).all(), "every view asks at least its negatives"
    peaks = np.asarray(cache.targets, np.float32).max(axis=(2, 3))
    assert (peaks[filled] == 0).any() and (peaks[filled] > 0).any(), "positive and all-zero (absent) targets"
    splits = json.loads((tmp_path / "ck.pt.splits.json").read_text())
    held = set(splits["novel_instructions"])
    assert bool(held) == (preset == "rooms-study")
    usable = {cache.instructions[i] for t in phrasing_table(cache, held) for i in t}
    assert not usable & held, "training never draws a held-out phrasing"
    assert set(ck.meta["train_config"]["train_groups"]) == ({"train", "heldout"} if preset == "rooms" else {"train"})
    if preset == "rooms":  # the shipped kind of head is calibrated (here on every view: a tiny cache)
        record = calibrate_checkpoint(out, cache, groups=("train", "heldout", "val"))
        meta = load_checkpoint(out).meta
        assert meta["calibration"] == Calibration.from_dict(meta["calibration"]).to_dict()
        assert meta["calibration_fit"] == record
        assert record["queries"] == len(peak_outcomes(load_head(out), cache, ("train", "heldout", "val"))["hit"])
        assert 0 <= record["ece"] <= 1 and record["absent"] > 0 and 0 <= record["absent_below"]["share"] <= 1
    rows = [json.loads(r) for r in (tmp_path / "ck.pt.heldout" / "annotations.jsonl").read_text().splitlines()]
    assert rows and {r["split"] for r in rows} <= {"train", "novel_instance", "novel_category", "novel_instruction"}
    for r in rows:
        assert (tmp_path / "ck.pt.heldout" / r["mask"]).exists()
        if r["split"] == "novel_instruction":
            assert r["instruction"] in held
        else:
            assert r["instruction"] not in held


def test_hard_negatives_ask_for_a_part_in_view_on_an_absent_category(rooms, tmp_path):
    config = replace(load_config(None, "rooms"), epochs=1, batch_size=4, model=TINY_MODEL)
    run(rooms.folder, tmp_path / "ck.pt", config, backbone=tiny_backbone(), text_encoder=tiny_text_encoder(tmp_path / "t"),
        log=lambda *_: None)
    cache = FeatureCache(tmp_path / "ck.pt.features")
    assert config.hard_negatives > 0 and len(cache.task_keys) == len(cache.tasks)
    candidates = same_part_negatives(cache)
    same_part = 0
    for i, scene in enumerate(cache.scenes):
        in_view = {cache.task_keys[t] for t in cache.slots[i] if t >= 0 and cache.task_keys[t][0] in scene["shown"]}
        assert scene["shown"] and len(candidates[i])
        for t in candidates[i]:
            category, part = cache.task_keys[t]
            assert category not in scene["shown"], "never an object the view shows"
            same_part += part in {p for _, p in in_view}
    assert same_part > 0, "some views have a part in view on another category (a handle: mug, pan, cabinet)"
    phrasings = phrasing_table(cache)
    scenes = np.arange(4)
    plain = cache_batch(cache, scenes, phrasings, np.random.default_rng(0))
    feats, owner, lang, targets = cache_batch(cache, scenes, phrasings, np.random.default_rng(0), None, (candidates, 2))
    added = len(owner) - len(plain[1])
    assert added == sum(min(2, len(candidates[i])) for i in scenes)
    assert len(lang) == len(targets) == len(owner) and (targets[-added:] == 0).all()
    assert np.bincount(owner[-added:].numpy(), minlength=4).max() <= 2


HELDOUT_SCRIPT = """
import sys
from uad_lite.annotate.room_dataset import RoomDataset
from uad_lite.train.data import SplitConfig, Splits, hold_out_phrasings, write_room_heldout
rooms = RoomDataset(sys.argv[1])
objects = rooms.objects.items()
splits = Splits(sorted(o for o, m in objects if m["split"] == "train"), [],
                sorted(o for o, m in objects if m["split"] == "novel_instance"),
                sorted({m["category"] for _, m in objects if m["split"] == "novel_category"}),
                hold_out_phrasings(rooms.tasks, SplitConfig(novel_instruction=0.3)))
write_room_heldout(rooms, splits, sys.argv[2])
"""


def test_the_rendered_heldout_set_is_the_same_in_every_process(rooms, tmp_path):
    """Runs compared on their held-out sets must see the same items: no draw may follow string hashing."""
    written = []
    for hash_seed in ("1", "2"):
        out = tmp_path / f"heldout-{hash_seed}"
        subprocess.run([sys.executable, "-c", HELDOUT_SCRIPT, str(rooms.folder), str(out)], check=True,
                       env={**os.environ, "PYTHONHASHSEED": hash_seed})
        written.append((out / "annotations.jsonl").read_text())
    assert written[0] and written[0] == written[1]
