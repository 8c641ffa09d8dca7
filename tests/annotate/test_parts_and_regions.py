"""Part names from model names, the parts provider, fusion arithmetic, clusterers, palette."""

import numpy as np
import pytest

from uad_lite.annotate.assets import Asset, part_of
from uad_lite.annotate.fusion import sample_bilinear
from uad_lite.annotate.regions import COLOUR_NAMES, PALETTE, cluster_links, reduce_features
from uad_lite.annotate.scene import load_scene
from uad_lite.annotate.vlm import RegionRequest
from uad_lite.errors import ConfigError, ProviderError
from uad_lite.plugins.clusterers import KMeansClusterer, MeanShiftClusterer
from uad_lite.plugins.parts import PartsProvider, phrasings, task_for
from uad_lite.runtime import upsample_bilinear


@pytest.mark.parametrize("names,part", [
    (("kettlehandle",), "handle"), (("wooden_cabinet_top_handle_vis",), "handle"), (("HammerHead",), "head"),
    (("knob 1",), "knob"), (("hingeleftdoor",), "door"), (("slidecabinet",), None), (("", "", "mug_glaze", "mug"), None),
    (("", "therm_cap"), "cap"), (("microbutton",), "button"), (("feet",), "base"),
])
def test_part_names(names, part):
    assert part_of(*names) == part


def test_part_rules_and_renames(tmp_path):
    path = tmp_path / "kettle.xml"
    path.write_text("""<mujoco><worldbody><body name="kettleroot">
        <geom type="box" size=".1 .1 .08"/><geom type="capsule" pos="0 0 .12" size=".02 .06" euler="0 1.57 0"/>
        <geom name="kettle_neck" type="cylinder" pos=".1 0 0" size=".01 .03"/>
        <body name="lidlink"><joint type="hinge"/><geom type="sphere" pos="0 0 .09" size=".02"/></body>
        </body></worldbody></mujoco>""")
    asset = Asset("t/k", "kettle", "t", "CC0", "t", str(path), part_rules=(("type=capsule", "handle"),),
                  rename=(("neck", "spout"),))
    scene = load_scene(asset)
    assert scene.parts == ["body", "handle", "spout", "lid"]     # "lidlink" names its geom's part
    assert scene.links == ["kettleroot", "lidlink"]          # the jointed body is its own link
    assert list(scene.geom_link) == [0, 0, 0, 1]


def test_parts_provider_maps_each_part_to_its_best_overlapping_region():
    parts = ["body", "handle", "lid"]
    point_parts = np.array([0] * 50 + [1] * 10 + [2] * 8)
    regions = np.array([0] * 40 + [1] * 10 + [2] * 12 + [3] * 6)   # region 2: handle + 2 lid points
    asset = Asset("t/k", "kettle", "t", "CC0", "t", "k.xml")
    img = np.zeros((8, 8, 3), np.uint8)
    request = RegionRequest(asset, "kettle", img, img, list(COLOUR_NAMES[:4]), parts, point_parts, regions)
    provider = PartsProvider(min_points=5)
    answer = provider.propose(request)
    assert answer == {"the kettle -- object to boil water": "Red",                 # the body: what the kettle is for
                      "handle of the kettle -- region to grasp and lift": "Yellow",
                      "lid of the kettle -- region to grasp and lift off": "Blue"}    # IoU 6/8 beats 2/18
    assert provider.target_part("lid of the kettle -- region to grasp and lift off", request) == "lid"
    assert provider.skip_reason(asset, []) and provider.skip_reason(asset, ["base", "cord"])
    assert provider.skip_reason(asset, parts) is None
    with pytest.raises(ProviderError):
        PartsProvider(min_points=100).propose(request)


def test_task_templates_fit_the_category():
    assert task_for("handle", "microwave") == "handle of the microwave -- region to grasp and pull open"
    assert task_for("handle", "coffee mug") == "handle of the coffee mug -- region to grasp and lift"
    assert task_for("body", "mug") == "the mug -- object to drink hot coffee from"   # what the whole mug is for
    assert task_for("rim", "mug") == "rim of the mug -- region to drink from"
    assert task_for("button", "alarm clock").startswith("snooze button")             # the longest phrase wins
    assert task_for("face", "alarm clock") == "face of the alarm clock -- region to read the time"
    assert "What can I use to sweep the floor?" in phrasings("handle", "broom")
    assert task_for("door", "door with lock") == "panel of the door with lock -- region to push open"


def test_sampling_equals_bilinear_upsampling():
    rng = np.random.default_rng(0)
    grid = rng.normal(size=(3, 5, 7)).astype(np.float32)
    h, w = 40, 56
    rows, cols = rng.integers(0, h, 200), rng.integers(0, w, 200)
    sampled = sample_bilinear(grid, cols + 0.5, rows + 0.5, h, w)
    for c in range(3):
        full = upsample_bilinear(grid[c], h, w)
        np.testing.assert_allclose(sampled[:, c], full[rows, cols], atol=1e-4)


def test_reduce_features_is_one_global_min_max():
    x = np.random.default_rng(1).normal(size=(300, 16))
    r = reduce_features(x)
    assert r.shape == (300, 3) and r.min() == 0 and r.max() == pytest.approx(1)
    assert min(r[:, i].max() - r[:, i].min() for i in range(3)) < 0.999   # not min-maxed per dimension


def test_meanshift_falls_back_to_kmeans_and_links_cluster_apart():
    rng = np.random.default_rng(2)
    one_blob = rng.normal(0.5, 0.01, size=(400, 3))
    labels = MeanShiftClusterer().cluster(one_blob, max_clusters=20)
    assert len(np.unique(labels)) == 5                      # fewer than 5 -> k-means with 5
    capped = MeanShiftClusterer(bandwidth=0.05).cluster(rng.uniform(size=(400, 3)), max_clusters=6)
    assert len(np.unique(capped)) == 6                      # more than the cap -> k-means with the cap
    link = np.array([0] * 200 + [1] * 200)
    regions = cluster_links(one_blob, link, KMeansClusterer(k=3))
    assert len(np.unique(regions)) == 6 and set(regions[:200]).isdisjoint(regions[200:])
    with pytest.raises(ConfigError):
        KMeansClusterer(k=0)


def test_palette_names_are_capitalised_and_distinct():
    assert len(PALETTE) == 20 and all(n == n.capitalize() for n in PALETTE)
    assert len(set(PALETTE.values())) == 20
