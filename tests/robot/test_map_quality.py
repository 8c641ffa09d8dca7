import json

import numpy as np
import pytest
from PIL import Image

from uad_lite.cli import main
from uad_lite.robot.policy.map_quality import TOP_FRACTION, format_table, map_quality, score_map


def _scene(rng):
    """Three views of 16 x 16 pixels: object pixels in a band, the part a block inside it."""
    objects = np.zeros((3, 16, 16), bool)
    objects[:, 4:12] = True
    part = np.zeros_like(objects)
    part[:, 4:8, :6] = True
    return objects, part, rng.random(objects.shape)


def test_score_map_extremes():
    objects, part, noise = _scene(np.random.default_rng(0))
    chance = part.sum() / objects.sum()
    perfect = part + 0.1 * noise * part
    perfect[~objects] = 5.0  # pixels off the objects never count
    s = score_map(perfect, part, objects)
    assert s["auc"] == 1.0 and s["top_precision"] == 1.0 and s["peak_hit"] == 1.0
    assert s["chance"] == pytest.approx(chance) and chance > TOP_FRACTION
    s = score_map(1.0 - part, part, objects)
    assert s["auc"] == 0.0 and s["top_precision"] == 0.0 and s["peak_hit"] == 0.0
    s = score_map(np.zeros(part.shape), part, objects)  # an empty map: no information
    assert s["auc"] == 0.5 and s["top_precision"] == pytest.approx(chance) and s["peak_hit"] == pytest.approx(chance)


def test_score_map_needs_part_and_background():
    objects, part, noise = _scene(np.random.default_rng(1))
    assert score_map(noise, np.zeros_like(part), objects) is None
    assert score_map(noise, objects, objects) is None
    assert score_map(noise, part & ~objects, objects) is None


def test_map_quality_on_insert(tiny_bundle, tmp_path):
    sheet = tmp_path / "maps.png"
    result = map_quality("insert", "category", scenes=2, bundle=tiny_bundle.path, sheet=sheet)
    assert result["bundle"]["name"] == "tiny" and result["scenes"] == 2
    assert [s["instruction"] for s in result["steps"]] == [
        "body of the marker -- region to grasp and lift", "opening of the cup -- region to put the marker into"]
    assert [s["part"] for s in result["steps"]] == ["marker/marker", "holder/cup"]
    for s in result["steps"]:
        assert s["scored"] == 2  # both parts are in view at the start of every scene
        assert 0.0 <= s["auc"] <= 1.0 and 0.0 <= s["top_precision"] <= 1.0 and 0.0 < s["chance"] < 1.0
    # The marker lying on the table is a smaller share of the object pixels than the cup's opening.
    assert result["steps"][0]["chance"] < result["steps"][1]["chance"]
    h, w = Image.open(sheet).size[::-1]
    assert (h, w) == (4 * 128, 3 * 128)  # per step a row of images and a row of maps; a column per camera
    table = format_table(result)
    assert "| opening of the cup -- region to put the marker into | 2 |" in table


def test_maps_cli_json(tiny_bundle, capsys):
    assert main(["robot", "maps", "--task", "open", "--setting", "pose", "--scenes", "1",
                 "--bundle", str(tiny_bundle.path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["task"] == "open" and [s["part"] for s in result["steps"]] == ["cabinet/handle", "cabinet/door"]
