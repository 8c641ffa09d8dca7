"""The runner end to end with a tiny bundle, the resumable store, the bootstrap summary and the report."""

import csv
import json
import math

import numpy as np
import pytest
from evalsets import make_mask_dataset
from PIL import Image

import uad_lite
from uad_lite import metrics
from uad_lite.calibration import expected_calibration_error
from uad_lite.errors import ConfigError
from uad_lite.evaluation.baselines import Uniform, build_methods, centred_gaussian
from uad_lite.evaluation.datasets import AGD20K, MaskDataset
from uad_lite.evaluation.protocols import LocateProtocol, MaskProtocol, UADProtocol, resize_bilinear
from uad_lite.evaluation.report import markdown, summarize, write_report
from uad_lite.evaluation.runner import Evaluation, evaluate, run_signature
from uad_lite.evaluation.store import ITEMS, ResultStore


@pytest.fixture(scope="module")
def tiny_model(tiny_bundle):
    return uad_lite.load(tiny_bundle.path, num_threads=1)


class Counting(Uniform):
    """The real uniform baseline, counting the maps it is asked for."""

    def __init__(self):
        self.calls = 0

    def predict(self, scene, text):
        self.calls += 1
        return super().predict(scene, text)


def test_end_to_end_on_a_mask_dataset_with_splits(tiny_model, mask_dataset, tmp_path):
    ds, protocol = MaskDataset(mask_dataset), MaskProtocol()
    methods = build_methods(tiny_model, ["uniform", "gaussian", "empty-instruction"])
    store = ResultStore(tmp_path / "report", run_signature(ds, protocol, tiny_model, methods))
    ev = evaluate(ds, protocol, methods, tiny_model, store, progress=False)
    assert [r["id"] for r in ev.scored] == [i.id for i in ds.items]
    for record, item in zip(ev.scored, ds.items):
        assert set(record["scores"]) == {"model", "uniform", "gaussian", "empty-instruction"}
        mask = ds.load_target(item)
        assert record["scores"]["uniform"]["auc"] == 0.5
        assert record["scores"]["gaussian"]["auc"] == pytest.approx(metrics.auc(centred_gaussian(48, 56), mask))
        for s in record["scores"].values():
            assert 0 <= s["auc"] <= 1 and 0 <= s["peak_hit"] <= 1 and s["kld"] >= 0
    summary = summarize(ev, resamples=200, seed=3)
    assert [(g["split"], g["n"]) for g in summary["groups"]] == [
        ("novel_category", 2), ("novel_instance", 2), ("overall", 4)]
    overall = summary["groups"][-1]
    for method, scores in overall["scores"].items():
        values = [r["scores"][method]["auc"] for r in ev.scored]
        assert scores["auc"]["mean"] == pytest.approx(np.mean(values))
        assert min(values) <= scores["auc"]["low"] <= scores["auc"]["mean"] <= scores["auc"]["high"] <= max(values)
    assert set(overall["vs"]) == {"uniform", "gaussian", "empty-instruction"}
    assert summarize(ev, resamples=200, seed=3) == summary  # seeded

    written = write_report(ev, tmp_path / "report", summary)
    names = {p.name for p in written}
    assert names == {"summary.md", "summary.json", "summary.csv", "comparisons.csv", "items.csv", "figures-01.png",
                     "reliability.png"}
    calibration = overall["calibration"]  # the model's maximum against its peak hit
    maxima, hits = [r["model_max"] for r in ev.scored], [r["scores"]["model"]["peak_hit"] for r in ev.scored]
    assert calibration["mean_max"] == pytest.approx(np.mean(maxima))
    assert sum(b["n"] for b in calibration["reliability"]) == 4
    assert calibration["ece"] == pytest.approx(expected_calibration_error(maxima, hits))
    assert json.loads((tmp_path / "report" / "summary.json").read_text())["groups"] == summary["groups"]
    rows = list(csv.DictReader(open(tmp_path / "report" / "summary.csv")))
    assert len(rows) == 3 * 4 * len(protocol.metrics)
    assert {r["split"] for r in rows} == {"novel_category", "novel_instance", "overall"}
    items = list(csv.DictReader(open(tmp_path / "report" / "items.csv")))
    assert len(items) == 4 and float(items[0]["uniform:auc"]) == 0.5
    md = (tmp_path / "report" / "summary.md").read_text()
    assert "## Split `novel_instance` (2 items)" in md and "| model (tiny) |" in md and "figures-01.png" in md
    with Image.open(tmp_path / "report" / "figures-01.png") as png:  # 4 rows x 6 columns of panels
        assert png.width > png.height * 0.9 and png.width >= 6 * 200


def test_a_killed_run_resumes_without_redoing_finished_items(mask_dataset, tmp_path):
    ds, protocol = MaskDataset(mask_dataset), MaskProtocol()
    first = Counting()
    signature = run_signature(ds, protocol, None, [first])
    evaluate(ds, protocol, [first], None, ResultStore(tmp_path / "r", signature), limit=2, progress=False)
    assert first.calls == 2
    with open(tmp_path / "r" / ITEMS, "a") as f:  # the kill came in the middle of writing item 3
        f.write('{"id": "00004-b", "spl')
    second = Counting()
    ev = evaluate(ds, protocol, [second], None, ResultStore(tmp_path / "r", signature), progress=False)
    assert second.calls == 2 and len(ev.scored) == 4
    lines = (tmp_path / "r" / ITEMS).read_text().splitlines()
    assert [json.loads(line)["id"] for line in lines] == [i.id for i in ds.items]
    third = Counting()
    evaluate(ds, protocol, [third], None, ResultStore(tmp_path / "r", signature), progress=False)
    assert third.calls == 0


def test_a_report_folder_resumes_only_the_same_run(mask_dataset, tmp_path):
    ds, protocol = MaskDataset(mask_dataset), MaskProtocol()
    a = build_methods(None, ["uniform"])
    evaluate(ds, protocol, a, None, ResultStore(tmp_path / "r", run_signature(ds, protocol, None, a)), progress=False)
    b = build_methods(None, ["gaussian"])
    with pytest.raises(ConfigError, match="different run .*methods.*--restart"):
        ResultStore(tmp_path / "r", run_signature(ds, protocol, None, b))
    store = ResultStore(tmp_path / "r", run_signature(ds, protocol, None, b), restart=True)
    assert store.records == {}
    ev = evaluate(ds, protocol, b, None, store, progress=False)
    assert set(ev.scored[0]["scores"]) == {"gaussian"}


def test_items_whose_ground_truth_cannot_be_scored_are_skipped_with_the_reason(tmp_path):
    root = make_mask_dataset(tmp_path / "d", rows=[
        {"image": "images/a.png", "mask": "masks/a.png", "instruction": "box"},
        {"image": "images/b.png", "mask": "masks/empty.png", "instruction": "nothing"}])
    Image.fromarray(np.zeros((48, 56), np.uint8)).save(root / "masks" / "empty.png")
    ds = MaskDataset(root)
    ev = evaluate(ds, MaskProtocol(), build_methods(None, ["uniform"]), progress=False)
    assert len(ev.scored) == 1 and ev.skipped[0]["skipped"] == "the mask is empty"
    summary = summarize(ev, resamples=50)
    assert summary["skipped"] == [{"id": ds.items[1].id, "reason": "the mask is empty"}]
    assert "## Skipped items" in markdown(summary)


@pytest.mark.parametrize("protocol", [UADProtocol(), LocateProtocol()])
def test_end_to_end_on_agd20k(tiny_model, agd20k_root, tmp_path, protocol):
    ds = AGD20K(agd20k_root)
    methods = build_methods(tiny_model, ["uniform", "gaussian", "empty-instruction"])
    ev = evaluate(ds, protocol, methods, tiny_model, n_figures=2, seed=1, progress=False)
    assert len(ev.scored) == 5 and len(ev.figures) == 2
    for record, item in zip(ev.scored, ds.items):
        assert set(record["scores"]["model"]) == {"kld", "sim", "nss", "nss_0.5"}
        gt = ds.load_target(item)
        uniform = record["scores"]["uniform"]
        if protocol.name == "uad":  # a flat 0.5 stays 0.5 after the clip: KLD of a uniform distribution
            assert uniform["kld"] == pytest.approx(metrics.kld(np.ones_like(gt), gt))
            assert ev.figures[0][1]["map_model"].shape == gt.shape  # maps at the original size
        else:  # min-max turns a flat map into zeros: KLD as the reference epsilon makes it
            assert uniform["kld"] == pytest.approx(metrics.kld(np.zeros((224, 224)), resize_bilinear(gt, 224, 224)))
        assert uniform["nss"] == 0.0
    summary = summarize(ev, resamples=100)
    assert [g["split"] for g in summary["groups"]] == ["Seen", "Unseen", "overall"]
    write_report(ev, tmp_path / protocol.name, summary)
    assert (tmp_path / protocol.name / "figures-01.png").is_file()


def _synthetic(values: dict[str, list[float]], metric: str = "auc") -> Evaluation:
    n = len(next(iter(values.values())))
    records = [{"id": str(i), "split": "all", "text": "t", "image": "i",
                "scores": {m: {metric: v[i]} for m, v in values.items()}} for i in range(n)]
    protocol = MaskProtocol()
    protocol.metrics = (metric,)
    return Evaluation(None, protocol, list(values), records, [], {"model": None})


def test_bootstrap_interval_matches_the_normal_approximation():
    rng = np.random.default_rng(0)
    values = rng.normal(0.7, 0.1, size=400)
    s = summarize(_synthetic({"model": list(values)}), resamples=4000, seed=0)["groups"][0]["scores"]["model"]["auc"]
    half = 1.96 * values.std() / math.sqrt(len(values))  # 0.0098
    assert s["mean"] == pytest.approx(values.mean())
    assert s["low"] == pytest.approx(values.mean() - half, abs=0.002)
    assert s["high"] == pytest.approx(values.mean() + half, abs=0.002)


def test_the_paired_comparison_says_where_the_model_beats_a_baseline():
    rng = np.random.default_rng(1)
    base = rng.random(30)
    ev = _synthetic({"model": list(base + 0.1), "uniform": list(base), "gaussian": list(base + 0.1)})
    vs = summarize(ev, resamples=500)["groups"][0]["vs"]
    assert vs["uniform"]["auc"]["better"] and vs["uniform"]["auc"]["diff"] == pytest.approx(0.1)
    assert vs["uniform"]["auc"]["low"] == pytest.approx(0.1)  # a constant paired difference has no spread
    assert not vs["gaussian"]["auc"]["better"]
    kld = summarize(_synthetic({"model": list(base), "uniform": list(base + 0.5)}, "kld"), resamples=500)
    assert kld["groups"][0]["vs"]["uniform"]["kld"]["better"]  # lower KLD is better
