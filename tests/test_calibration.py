"""Calibrated map values: the Calibration record, its ECE and reliability bins, and a bundle that applies it."""

import numpy as np
import pytest

from uad_lite.calibration import Calibration, expected_calibration_error, reliability
from uad_lite.errors import BundleError, ConfigError
from uad_lite.runtime import Model, sigmoid


def test_identity_by_default_and_a_linear_map_of_logits_otherwise():
    logits = np.linspace(-5, 5, 11, dtype=np.float32)
    assert Calibration().logits(logits) is logits
    np.testing.assert_allclose(Calibration(2.0, -1.0).logits(logits), 2 * logits - 1, rtol=1e-6)
    assert Calibration.from_dict(None) == Calibration()
    assert Calibration.from_dict({"scale": 0.5, "bias": 3.0}).to_dict() == {"scale": 0.5, "bias": 3.0}


@pytest.mark.parametrize("doc", [{"scale": float("nan"), "bias": 0.0}, {"scale": 0.0, "bias": 0.0},
                                 {"scale": -1.0, "bias": 0.0}, {"scale": 1.0, "bias": float("inf")},
                                 {"scale": "2", "bias": 0.0}, {"scale": True, "bias": 0.0},
                                 {"scale": 1.0, "bias": 0.0, "url": "http://x"}, [1.0, 0.0]])
def test_bad_calibrations_are_config_errors(doc):
    with pytest.raises(ConfigError, match="calibration"):
        Calibration.from_dict(doc)


def test_ece_is_zero_when_each_bin_predicts_its_rate_and_the_gap_otherwise():
    p = np.array([0.05] * 20 + [0.75] * 20)
    y = np.array([1] + [0] * 19 + [1] * 15 + [0] * 5)
    assert expected_calibration_error(p, y) == pytest.approx(0.0, abs=1e-12)
    rows = reliability(p, y)
    assert [(r["n"], r["observed"]) for r in rows] == [(20, 0.05), (20, 0.75)]
    assert expected_calibration_error(np.full(10, 0.9), np.zeros(10)) == pytest.approx(0.9)
    with pytest.raises(ConfigError):
        reliability([0.1, 0.2], [1])


def test_a_bundle_applies_its_calibration_and_refuses_a_bad_one(tiny_torch_model, tmp_path):
    from uad_lite.bundle import Bundle
    from uad_lite.export.bundle import export_bundle
    from uad_lite.nn.model import TorchAffordanceModel

    m = tiny_torch_model
    calibrated = TorchAffordanceModel(m.backbone, m.head, m.text_encoder, m.preprocess, Calibration(3.0, -2.0))
    bundle = export_bundle(calibrated, tmp_path / "b", meta={"calibration": {"scale": 3.0, "bias": -2.0}},
                           name="cal", int8=False)  # parity with the calibrated torch model is checked
    assert bundle.manifest["head"]["calibration"] == {"scale": 3.0, "bias": -2.0}
    model = Model(bundle)
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (56, 70, 3), np.uint8)
    feats = model.features(image)
    emb = model.embed(["handle of the mug"])
    logits = model.logits(feats, emb)[0]
    values = model.maps_from_embeddings(feats, emb)[0]
    assert values.max() == pytest.approx(float(sigmoid(3.0 * logits.max() - 2.0)), abs=1e-4)

    import json
    manifest = dict(bundle.manifest)
    manifest["head"] = {**manifest["head"], "calibration": {"scale": float("nan"), "bias": 0.0}}
    with pytest.raises(BundleError, match="calibration"):
        Model(Bundle(bundle.path, json.loads(json.dumps(manifest))))


def test_the_fit_recovers_a_known_calibration():
    pytest.importorskip("sklearn")
    pytest.importorskip("torch")
    from uad_lite.train.calibrate import fit

    rng = np.random.default_rng(0)
    logits = rng.normal(0, 3, 20000)
    outcomes = rng.random(20000) < sigmoid(0.5 * logits - 1.5)
    found = fit(logits, outcomes)
    assert found.scale == pytest.approx(0.5, abs=0.03) and found.bias == pytest.approx(-1.5, abs=0.06)
    probabilities = sigmoid(found.logits(logits))
    assert expected_calibration_error(probabilities, outcomes) < 0.02 < expected_calibration_error(sigmoid(logits), outcomes)
    with pytest.raises(ConfigError, match="both hits and misses"):
        fit(logits, np.zeros_like(outcomes))
