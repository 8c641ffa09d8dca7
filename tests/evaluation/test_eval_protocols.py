"""Protocols: what each method sees, how its map is finished, how it is scored."""

import numpy as np
import pytest
from evalsets import scene

from uad_lite.errors import ConfigError, DatasetError, MetricError
from uad_lite.evaluation.datasets import AGD20K, MaskDataset
from uad_lite.evaluation.protocols import (LocateProtocol, MaskProtocol, UADProtocol, protocol_for,
                                           resize_bilinear)
from uad_lite.preprocess import Preprocess


def test_resize_bilinear_hand_worked():
    # 2 -> 4 columns: source x = (i + 0.5) / 2 - 0.5 = -0.25, 0.25, 0.75, 1.25, clamped to [0, 1]
    # -> values 0, 0.25, 0.75, 1 (edges replicated)
    np.testing.assert_allclose(resize_bilinear(np.array([[0.0, 1.0]]), 1, 4), [[0.0, 0.25, 0.75, 1.0]])
    # 4 -> 2 columns without antialiasing: source x = 0.5 and 2.5 -> (0+1)/2, (2+3)/2
    np.testing.assert_allclose(resize_bilinear(np.array([[0.0, 1.0, 2.0, 3.0]]), 1, 2), [[0.5, 2.5]])


@pytest.mark.parametrize("shape", [(44, 60), (300, 200), (7, 5)])
def test_resize_bilinear_matches_torch_without_antialias(shape):
    torch = pytest.importorskip("torch")
    values = np.random.default_rng(0).random(shape).astype(np.float32)
    ref = torch.nn.functional.interpolate(torch.from_numpy(values)[None, None], size=(224, 224), mode="bilinear",
                                          align_corners=False, antialias=False)[0, 0].numpy()
    np.testing.assert_allclose(resize_bilinear(values, 224, 224), ref, atol=1e-4)  # torch works in float32


def test_mask_protocol_keeps_the_image_and_checks_the_mask():
    p = MaskProtocol()
    rgb = scene(56, 48, (8, 6, 24, 18), 0)
    assert p.view_image(rgb) is rgb and p.preprocess(Preprocess()) == Preprocess()
    with pytest.raises(DatasetError, match="56x48"):
        p.view_target(np.zeros((10, 10), bool), rgb.shape[:2])
    with pytest.raises(MetricError, match="empty"):
        p.check_target(np.zeros((4, 4), bool))
    with pytest.raises(MetricError, match="whole image"):
        p.check_target(np.ones((4, 4), bool))
    mask = np.zeros((4, 4), bool)
    mask[1, 1] = True
    pred = np.zeros((4, 4))
    pred[1, 1] = 1.0
    scores = p.score(pred, mask)
    assert list(scores) == list(p.metrics)
    assert scores["auc"] == scores["auc_judd"] == scores["peak_hit"] == scores["top_precision"] == 1.0


def test_uad_protocol_caps_the_backbone_input_at_672_and_clips():
    p = UADProtocol()
    pre = p.preprocess(Preprocess(upsample=2.0, max_side=448))
    rows, cols = pre.grid(480, 640)  # 640 * 2 > 672: scaled to 672 on the long side, then to patches
    assert (rows, cols) == (36, 48) and max(rows, cols) * 14 == 672
    pred = np.array([[0.0, 0.5], [1.0, 0.2]], np.float32)
    np.testing.assert_allclose(p.finish(pred, np.zeros((2, 2))), [[1e-3, 0.5], [1 - 1e-3, 0.2]], rtol=1e-6)
    assert p.finish(pred, np.zeros((4, 6))).shape == (4, 6)  # upsampled to the heatmap's (original) size
    assert p.metrics == ("kld", "sim", "nss", "nss_0.5")


def test_locate_protocol_works_at_224_with_min_max_maps():
    p = LocateProtocol()
    rgb = scene(60, 44, (6, 8, 30, 30), 0)
    assert p.view_image(rgb).shape == (224, 224, 3)
    heat = np.random.default_rng(0).random((44, 60)).astype(np.float32)
    np.testing.assert_allclose(p.view_target(heat, (44, 60)), resize_bilinear(heat, 224, 224))
    pred = np.linspace(0.2, 0.6, 224 * 224, dtype=np.float32).reshape(224, 224)
    out = p.finish(pred, None)
    assert out.min() == 0.0 and out.max() == pytest.approx(1.0, abs=1e-6)
    assert np.all(p.finish(np.full((224, 224), 0.5), None) == 0.0)  # a flat map min-maxes to zeros
    with pytest.raises(MetricError, match="constant"):
        p.check_target(np.full((3, 3), 0.2))


def test_protocol_for_checks_the_dataset(mask_dataset, agd20k_root):
    assert protocol_for(MaskDataset(mask_dataset)).name == "mask"
    agd = AGD20K(agd20k_root)
    assert protocol_for(agd).name == "uad" and protocol_for(agd, "locate").name == "locate"
    with pytest.raises(ConfigError, match="does not apply"):
        protocol_for(agd, "mask")
