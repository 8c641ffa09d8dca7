import json

import pytest

pytest.importorskip("torch")

from test_policy_train import tiny_checkpoint, tiny_demos  # noqa: E402,F401  (shared fixtures)

from uad_lite import errors  # noqa: E402
from uad_lite.robot.policy.evaluate import evaluate_policy  # noqa: E402
from uad_lite.robot.policy.study import Stages, study_lock, trial_record, write_report  # noqa: E402


def test_the_report_gives_each_cell_its_seeds_and_commands(tiny_checkpoint, tmp_path, monkeypatch):  # noqa: F811
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path / "home"))
    study = tmp_path / "study"
    for train_seed in (0, 2):
        evaluate_policy("insert", "pose", "oracle", trials=2, seed=3, checkpoint=tiny_checkpoint,
                        record=trial_record(study, "insert", "pose", "oracle", train_seed))
    report = write_report(study, trials=2)
    runs = report["cells"]["insert/pose/oracle"]
    assert [r["train_seed"] for r in runs] == [2, 0]  # by record name: insert-pose-oracle-seed2.json sorts first
    for r in runs:
        assert r["episode_seeds"] == [3, 4] and r["trials_done"] == 2 and 0 <= r["successes"] <= 2
        # (the tiny policy's 120 steps are not the study's, so its command names them)
        assert r["train"] == f"uad-lite robot train --task insert --obs oracle --seed {r['train_seed']} --steps 120"
        assert r["eval"].startswith(f"uad-lite robot eval --task insert --setting pose --obs oracle --train-seed "
                                    f"{r['train_seed']} --seed 3 --trials 2 --record {study}")
    assert json.loads((study / "results.json").read_text())["cells"] == report["cells"]


def test_one_study_at_a_time_writes_a_folder(tmp_path):
    with study_lock(tmp_path / "study"):
        assert (tmp_path / "study" / "study.lock").read_text().strip().isdigit()
        with pytest.raises(errors.ConfigError, match="already running"):
            with study_lock(tmp_path / "study"):
                pass
    with study_lock(tmp_path / "study"):  # released when the first one ended
        pass


def test_stage_times_are_printed_and_kept(tmp_path, capsys):
    stages = Stages(tmp_path / "stages.json")
    with stages.timed("train insert-oracle"):
        pass
    assert "[study] train insert-oracle:" in capsys.readouterr().err
    assert set(json.loads((tmp_path / "stages.json").read_text())) == {"train insert-oracle"}
    assert Stages(tmp_path / "stages.json").times.keys() == {"train insert-oracle"}  # read back on a restart
