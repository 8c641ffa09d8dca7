"""Map similarities, stored features, `annotate remap`, and an unsplit mesh annotated through its
geometric parts, end to end with the tiny bundle."""

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest
from PIL import Image

from test_geometry import cup_with_handle, mesh_asset
from uad_lite.annotate.dataset import MANIFEST, AnnotationDataset, folder_stats, load_features
from uad_lite.annotate.pipeline import annotate_object
from uad_lite.annotate.remap import object_maps, remap
from uad_lite.annotate.similarity import affordance_scores
from uad_lite.cli import main
from uad_lite.errors import ConfigError


def test_centred_similarity_removes_the_common_component():
    rng = np.random.default_rng(0)
    common = rng.normal(size=64) * 10
    parts = rng.normal(size=(3, 64))
    labels = np.repeat([0, 1, 2], 100)
    features = common + parts[labels] + 0.3 * rng.normal(size=(300, 64))
    in_region = labels == 1
    raw = affordance_scores(features, in_region, "cosine")
    centred = affordance_scores(features, in_region, "centred")
    assert raw.dtype == np.float32 and 0 <= raw.min() and raw.max() <= 1
    assert raw[~in_region].min() > 0.8                      # raw cosine: everything looks alike
    assert centred[in_region].mean() > 0.8 and centred[~in_region].max() < 0.3
    with pytest.raises(ConfigError, match="similarity must be one of"):
        affordance_scores(features, in_region, "dot")
    with pytest.raises(ConfigError, match="no points"):
        affordance_scores(features, np.zeros(300, bool))


@pytest.fixture(scope="module")
def cup_dataset(tmp_path_factory, small_config):
    root = tmp_path_factory.mktemp("cup")
    asset = mesh_asset(root, "cup", "cup", cup_with_handle())
    out = root / "data"
    result = annotate_object(asset, replace(small_config, size=96, views=5), out)
    assert result.status == "done", result.reason
    return out


def test_unsplit_cup_is_annotated_from_its_geometric_parts(cup_dataset):
    folder = cup_dataset / "objects" / "test__cup"
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["part_source"] == "geometry:container" and meta["part_labeller"]["name"] == "container"
    assert meta["named_parts"] == ["outside", "inside", "rim", "handle"]
    texts = {i["text"]: i["part"] for i in meta["instructions"]}
    assert texts["inside of the cup -- region to pour liquid into"] == "inside"
    assert texts["handle of the cup -- region to grasp and lift"] == "handle"
    assert texts["rim of the cup -- region to drink from"] == "rim"
    assert meta["maps"] == {"similarity": "centred", "folder": "maps"} and meta["settings"]["similarity"] == "centred"
    with np.load(folder / "features.npz") as f:
        assert f["features"].dtype == np.float16 and f["features"].shape[0] == meta["points"]["count"]
    ds = AnnotationDataset(cup_dataset)
    assert ds.similarities() == ["centred"]
    item = next(i for i in ds if i.part == "handle" and i.target_mask().sum() > 20)
    assert item.part_source == "geometry:container"
    amap = item.affordance()
    assert amap[item.target_mask()].mean() > amap[item.mask() & ~item.target_mask()].mean()
    # the maps are the stored features' scores, so recomputing them reproduces them
    for j, per_view in object_maps(folder, meta, "centred"):
        for i, m in enumerate(per_view):
            stored = np.asarray(Image.open(folder / meta["instructions"][j]["maps"][i]), np.float64) / 65535
            assert np.abs(stored - m).max() < 2e-5


def test_remap_switches_similarity_atomically_and_resumes(cup_dataset, tmp_path):
    root = tmp_path / "data"
    shutil.copytree(cup_dataset, root)
    folder = root / "objects" / "test__cup"
    before = json.loads((folder / "meta.json").read_text())
    (folder / "maps.cosine").mkdir()                                 # a killed remap's leftovers
    (folder / "maps.cosine" / "i00_v00.png").write_bytes(b"torn")

    summary = remap(root, "cosine", progress=False)
    assert (summary.done, summary.skipped, summary.failed) == (1, 0, {})
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["maps"]["similarity"] == "cosine" and meta["maps"]["folder"] == "maps.cosine"
    assert not (folder / "maps").exists()
    ds = AnnotationDataset(root)
    assert ds.similarities() == ["cosine"]
    rows = [json.loads(line) for line in (root / MANIFEST).read_text().splitlines()]
    assert rows and all(r["map"].startswith("objects/test__cup/maps.cosine/") and (root / r["map"]).is_file() for r in rows)
    raw = {(i.instruction_index, i.view): i.affordance() for i in ds}
    expected = dict(object_maps(folder, meta, "cosine"))
    for (j, v), m in raw.items():
        assert np.abs(m - expected[j][v]).max() < 2e-5
    assert remap(root, "cosine", progress=False).skipped == 1      # rerun: nothing to do

    assert remap(root, "centred", progress=False).done == 1       # and back: the very same maps again
    meta = json.loads((folder / "meta.json").read_text())
    for ins, old in zip(meta["instructions"], before["instructions"]):
        for new_file, old_file in zip(ins["maps"], old["maps"]):
            a = np.asarray(Image.open(folder / new_file), np.int64)
            b = np.asarray(Image.open(cup_dataset / "objects" / "test__cup" / old_file), np.int64)
            assert (a == b).all()


def test_remap_of_a_dataset_without_features_fails_clearly(cup_dataset, tmp_path, capsys):
    root = tmp_path / "old"
    shutil.copytree(cup_dataset, root)
    (root / "objects" / "test__cup" / "features.npz").unlink()
    with pytest.raises(ConfigError, match="stored without its fused features"):
        load_features(root / "objects" / "test__cup", json.loads((root / "objects/test__cup/meta.json").read_text()))
    assert main(["annotate", "remap", str(root), "--similarity", "cosine", "--no-progress"]) == 2
    assert "stored without its fused features" in capsys.readouterr().out


def test_stats_and_parts_commands(cup_dataset, tmp_path, capsys):
    stats = folder_stats(cup_dataset)
    assert stats["total"]["objects"] == 1 and stats["by_part_source"]["geometry:container"]["objects"] == 1
    assert stats["total"]["triples"] == stats["total"]["instructions"] * 5
    assert main(["annotate", "stats", str(cup_dataset)]) == 0
    assert "| source: test | 1 | 1 |" in capsys.readouterr().out

    meshes = tmp_path / "meshes" / "cup"
    meshes.mkdir(parents=True)
    cup_with_handle().export(meshes / "c1.ply")
    assert main(["annotate", "parts", "--source", "folder", "--source-option", f"path={meshes.parent}",
                 "--views", "2", "--size", "64", "--out", str(tmp_path / "sheets")]) == 0
    sheet = Image.open(tmp_path / "sheets" / "folder__cup__c1.png")
    assert sheet.width == 2 * 160
    assert main(["annotate", "show", str(cup_dataset), "test/cup", "--out", str(tmp_path / "show.png")]) == 0
    assert Image.open(tmp_path / "show.png").height > 4 * 160          # views, regions, parts, maps
