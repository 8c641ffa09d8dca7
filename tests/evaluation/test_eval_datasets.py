"""Dataset adapters: the mask layout (with splits and a chosen text field) and AGD20K as distributed."""

import json

import numpy as np
import pytest
from evalsets import DEV_SET, make_mask_dataset

from uad_lite.errors import ConfigError, DatasetError
from uad_lite.evaluation.datasets import AGD20K, MaskDataset, agd20k_prompt, open_dataset


def test_mask_dataset_reads_rows_splits_and_the_chosen_text_field(mask_dataset):
    ds = MaskDataset(mask_dataset)
    assert [i.split for i in ds.items] == ["novel_instance"] * 2 + ["novel_category"] * 2
    assert ds.items[0].text == "yellow box -- region to grasp"
    assert ds.items[0].image == ds.items[1].image == mask_dataset / "images" / "a.png"
    assert len({i.id for i in ds.items}) == 4
    mask = ds.load_target(ds.items[0])
    assert mask.dtype == bool and mask.shape == (48, 56) and mask.sum() == 16 * 12
    assert MaskDataset(mask_dataset, text_field="question").items[2].text == "Which part can be lifted?"


def test_rows_without_split_fall_in_one_group(tmp_path):
    root = make_mask_dataset(tmp_path / "d", rows=[{"image": "images/a.png", "mask": "masks/a.png",
                                                    "instruction": "box"}])
    assert [i.split for i in MaskDataset(root).items] == ["all"]


def test_the_fingerprint_follows_the_annotations_and_the_text_field(mask_dataset):
    a, b = MaskDataset(mask_dataset), MaskDataset(mask_dataset, "question")
    assert a.fingerprint() == MaskDataset(mask_dataset).fingerprint() != b.fingerprint()


@pytest.mark.parametrize("line, message", [
    ("not json", "line 1: not JSON"),
    ("[1, 2]", "JSON object"),
    ('{"image": "images/a.png", "mask": "masks/a.png"}', "'instruction'"),
    ('{"image": "images/a.png", "mask": "masks/a.png", "instruction": "  "}', "'instruction'"),
    ('{"image": "images/zz.png", "mask": "masks/a.png", "instruction": "x"}', "file not found"),
    ('{"image": "images/a.png", "mask": "masks/a.png", "instruction": "x", "split": 3}', "split"),
])
def test_malformed_rows_are_typed_errors_naming_the_line(mask_dataset, line, message):
    (mask_dataset / "annotations.jsonl").write_text(line + "\n")
    with pytest.raises(DatasetError, match=message):
        MaskDataset(mask_dataset)


def test_missing_folder_annotations_and_empty_file(tmp_path, mask_dataset):
    with pytest.raises(DatasetError, match="not found"):
        MaskDataset(tmp_path / "nope")
    with pytest.raises(DatasetError, match="annotations.jsonl is missing"):
        MaskDataset(tmp_path)
    (mask_dataset / "annotations.jsonl").write_text("\n\n")
    with pytest.raises(DatasetError, match="no rows"):
        MaskDataset(mask_dataset)


def test_agd20k_finds_both_test_splits_builds_prompts_and_skips_images_without_gt(agd20k_root):
    ds = AGD20K(agd20k_root)
    assert [i.id for i in ds.items] == [
        "Seen/hold/cup/cup_001", "Seen/hold/cup/cup_002", "Seen/sit_on/bench/bench_001",
        "Unseen/hit/axe/axe_001", "Unseen/take_photo/camera/camera_001"]
    texts = {i.id.split("/", 1)[1].rsplit("/", 1)[0]: i.text for i in ds.items}
    assert texts == {"hold/cup": "handle to hold the cup", "sit_on/bench": "region to sit on the bench",
                     "hit/axe": "handle of axe to hold during hitting",
                     "take_photo/camera": "region to take photo the camera"}
    assert len(ds.skipped) == 1 and "axe_no_gt" in ds.skipped[0]
    heat = ds.load_target(ds.items[0])
    assert heat.dtype == np.float32 and heat.shape == (44, 60) and 0.0 <= heat.min() and heat.max() <= 1.0


def test_agd20k_accepts_a_split_folder_or_a_testset_folder(agd20k_root):
    assert {i.split for i in AGD20K(agd20k_root / "Unseen").items} == {"Unseen"}
    assert {i.split for i in AGD20K(agd20k_root / "Seen" / "testset").items} == {"Seen"}
    with pytest.raises(DatasetError, match="no AGD20K test split"):
        AGD20K(agd20k_root / "Seen" / "testset" / "GT")


def test_agd20k_prompts_follow_the_paper():
    assert agd20k_prompt("cut_with", "knife") == "region to cut with the knife"
    assert agd20k_prompt("ride", "bicycle") == "region to sit on and push the bicycle"
    assert agd20k_prompt("pour", "cup") == "handle of the cup to hold while pouring"
    assert agd20k_prompt("wash", "cup") == "rim of the cup to wash"
    assert agd20k_prompt("hold", "baseball_bat") == "region to hold the baseball bat"


def test_open_dataset_parses_kind_and_path(mask_dataset, agd20k_root):
    assert isinstance(open_dataset(f"mask:{mask_dataset}"), MaskDataset)
    assert open_dataset(f"mask:{mask_dataset}", "question").text_field == "question"
    assert isinstance(open_dataset(f"agd20k:{agd20k_root}"), AGD20K)
    for bad in ("mask", f"coco:{mask_dataset}", "mask:"):
        with pytest.raises(ConfigError, match="KIND:PATH"):
            open_dataset(bad)
    with pytest.raises(ConfigError, match="mask datasets only"):
        open_dataset(f"agd20k:{agd20k_root}", "question")


@pytest.mark.skipif(not DEV_SET.is_dir(), reason=f"the RoboAfford dev set is not at {DEV_SET} (development data only)")
def test_the_roboafford_dev_set_reads_with_either_text_field():
    ds = MaskDataset(DEV_SET)
    rows = [json.loads(line) for line in (DEV_SET / "annotations.jsonl").read_text().splitlines() if line.strip()]
    assert len(ds.items) == len(rows)
    assert [i.text for i in ds.items] == [r["instruction"] for r in rows]
    assert [i.text for i in MaskDataset(DEV_SET, "question").items] == [r["question"] for r in rows]
    mask = ds.load_target(ds.items[0])
    assert mask.any() and not mask.all()
