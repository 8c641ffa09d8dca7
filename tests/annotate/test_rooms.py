"""Rooms: objects staged together and rendered with exact part masks; the resumable room dataset."""

import json

import numpy as np
import pytest

from uad_lite.annotate.registry import registry
from uad_lite.annotate.room_dataset import RoomConfig, RoomDataset, assign_splits, build_rooms, plan_rooms
from uad_lite.annotate.rooms import (CLOSE_UP_SPAN, RoomRenderer, load_pieces, sample_camera, small_objects, stage,
                                     _inside_anything)
from uad_lite.errors import ConfigError
from uad_lite.plugins.parts import phrasings

CATEGORIES = "mug,bowl,cabinet,knife,bottle,plate"


@pytest.fixture(scope="module")
def assets(tmp_path_factory):
    folder = tmp_path_factory.mktemp("objects")
    return registry().create("source", "procedural", {"count": 3, "folder": str(folder), "categories": CATEGORIES}).assets()


def test_a_rendered_room_labels_every_object_pixel_with_its_part(assets):
    rng = np.random.default_rng(0)
    objects = [load_pieces(a) for a in assets[::3]]
    room = stage(objects, rng, [], support="table")
    assert room.placed, "the objects fit on the table"
    with RoomRenderer(room, (120, 160), shadows=256) as renderer:
        eye, target, fovy = sample_camera(room, rng, anchor=0)
        assert not _inside_anything(room, eye)
        view = renderer.render(eye, target, fovy)
    assert view.rgb.shape == (120, 160, 3) and view.label.shape == (120, 160)
    assert view.label.max() < len(view.pieces) and (view.label >= 0).any() and (view.label < 0).any()
    shown = {room.placed[view.pieces[k][0]].obj.category for k in np.unique(view.label) if k >= 0}
    anchor = room.placed[0].obj
    assert anchor.category in shown, "the camera aimed at an object sees it"
    for part in anchor.parts:
        mask = view.mask(room, anchor.category, part)
        assert mask.dtype == bool and mask.shape == view.label.shape


def test_close_ups_show_a_small_object_larger_than_the_other_anchored_views(assets):
    rng = np.random.default_rng(1)
    objects = [load_pieces(a) for a in assets if a.category in ("mug", "knife", "bowl")][:3]
    room = stage(objects, rng, [], support="table")
    small = small_objects(room)
    assert small and all(room.placed[i].obj.category != "cabinet" for i in small)

    def pixels(span=None):
        with RoomRenderer(room, (120, 160), shadows=256) as renderer:
            shares = []
            for _ in range(12):
                camera = sample_camera(room, rng, small[0], *([span] if span else []))
                label = renderer.render(*camera).label
                shown = [k for k, (o, _) in enumerate(renderer.pieces) if o == small[0]]
                shares.append(np.isin(label, shown).mean())
        return np.median(shares)

    assert pixels(CLOSE_UP_SPAN) > 2 * pixels()


def test_splits_hold_out_whole_categories_and_some_instances(assets):
    splits = assign_splits(assets, RoomConfig(novel_categories=0.2, novel_instances=0.34))
    by = {}
    for a in assets:
        by.setdefault(a.category, set()).add(splits[a.id])
    novel = [c for c, s in by.items() if s == {"novel_category"}]
    assert len(novel) == 1, "one of six categories is held out whole"
    assert any("novel_instance" in s for c, s in by.items() if c not in novel)
    plans = plan_rooms(assets, splits, RoomConfig(rooms=40, heldout_rooms=0.3, val_rooms=0.2))
    assert {p["group"] for p in plans} == {"train", "heldout", "val"}
    for p in plans:
        members = [splits[o] for o in p["objects"]]
        if p["group"] == "heldout":
            assert members[0] != "train" and p["anchor"] == p["objects"][0]
        else:
            assert set(members) == {"train"}, "training and validation rooms show training objects only"
    assert plan_rooms(assets, splits, RoomConfig(rooms=10, heldout_rooms=0.3, val_rooms=0.2)) == plans[:10]
    # Zero shares hold nothing out: every category comes up in training rooms (the shipped model's data).
    everything = RoomConfig(novel_categories=0.0, novel_instances=0.0, heldout_rooms=0.0, rooms=40)
    assert set(assign_splits(assets, everything).values()) == {"train"}
    assert {p["group"] for p in plan_rooms(assets, assign_splits(assets, everything), everything)} == {"train", "val"}


def test_room_dataset_is_written_resumed_and_extended(assets, tmp_path):
    provider = registry().create("vlm", "parts")
    config = RoomConfig(rooms=2, views=2, size=(96, 128), objects=(2, 3))
    out = tmp_path / "rooms"
    first = build_rooms(out, assets, provider, config, progress=False)
    assert first.complete and len(first) == 4 and first.meta["done"] == 2
    rgb, label, row = first.load(0)
    assert rgb.shape == (96, 128, 3) and label.min() >= -1 and row["group"] in ("train", "heldout", "val")
    masks = first.part_masks(label, row)
    assert all(m.shape == label.shape for m in masks.values())
    category, parts = next(iter(first.tasks.items()))
    assert all(texts == list(phrasings(part, category)) for part, texts in parts.items())
    # a killed run: the resume point says 1 room, the rows of the second are stale
    meta = json.loads((out / "meta.json").read_text())
    meta["done"] = 1
    (out / "meta.json").write_text(json.dumps(meta))
    (out / "views" / "00001_00.png").unlink()
    again = build_rooms(out, assets, provider, config, progress=False)
    assert again.views == first.views and (out / "views" / "00001_00.png").is_file()
    bigger = build_rooms(out, assets, provider, RoomConfig(**{**config.__dict__, "rooms": 3}), progress=False)
    assert len(bigger) == 6 and bigger.views[:4] == first.views
    with pytest.raises(ConfigError, match="other settings"):
        build_rooms(out, assets, provider, RoomConfig(**{**config.__dict__, "views": 3}), progress=False)
    with pytest.raises(ConfigError, match="phrases"):
        build_rooms(tmp_path / "x", assets, object(), config, progress=False)
    assert RoomDataset(out).complete
