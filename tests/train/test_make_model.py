"""The default model's recipe command, end to end at a tiny size with the real weights: every stage runs,
is timed, and a rerun skips what is done."""

import json
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_make_model_runs_every_stage_and_resumes(tmp_path):
    work = tmp_path / "work"
    argv = [sys.executable, "-m", "uad_lite.train.make_model", "--work", str(work), "--count", "1", "--rooms", "2",
            "--views", "2", "--epochs", "1", "--release", str(tmp_path / "head"), "--no-evaluate"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    stages = json.loads((work / "stages.json").read_text())
    assert {"generate", "rooms", "cache", "train model", "release"} <= set(stages)
    assert (tmp_path / "head" / "head.safetensors").is_file() and (tmp_path / "head" / "config.json").is_file()
    splits = {o["split"] for o in json.loads((work / "rooms" / "meta.json").read_text())["objects"].values()}
    assert splits == {"train"}, "the shipped model's rooms hold no category or instance out"
    again = subprocess.run(argv, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr[-2000:]
    stages = json.loads((work / "stages.json").read_text())
    assert len(stages["train model"]) == 1, "a finished head is not trained again"
    bad = subprocess.run([sys.executable, "-m", "uad_lite.train.make_model", "--work", str(work), "--heads", "both"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
