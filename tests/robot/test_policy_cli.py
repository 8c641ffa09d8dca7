import json

import pytest

from uad_lite.cli import main

pytest.importorskip("torch")

from test_policy_train import tiny_checkpoint, tiny_demos  # noqa: E402,F401  (shared fixtures)


@pytest.mark.parametrize("argv", [
    ["robot", "train", "--task", "stack", "--obs", "rgb"],
    ["robot", "train", "--task", "pour", "--obs", "depth"],
    ["robot", "train", "--task", "pour", "--obs", "rgb", "--steps", "0"],
    ["robot", "train", "--task", "pour", "--obs", "rgb", "--recipe", "shift"],
    ["robot", "train", "--task", "insert", "--obs", "rgb", "--recipe", "mirror"],  # insert's cameras are not mirrored
    ["robot", "train", "--task", "pour", "--obs", "rgb", "--seed", "-1"],
    ["robot", "eval", "--task", "stack", "--obs", "rgb"],
    ["robot", "eval", "--task", "open", "--setting", "instruction", "--obs", "rgb"],
    ["robot", "eval", "--task", "pour", "--setting", "novel", "--obs", "rgb"],
    ["robot", "eval", "--task", "pour", "--setting", "pose", "--obs", "clip"],
    ["robot", "eval", "--task", "pour", "--setting", "pose", "--obs", "rgb", "--trials", "0"],
    ["robot", "eval", "--task", "pour", "--setting", "pose", "--obs", "rgb", "--checkpoint", "missing.pt"],
    ["robot", "maps", "--task", "stack"],
    ["robot", "maps", "--task", "open", "--setting", "instruction"],
    ["robot", "maps", "--task", "pour", "--scenes", "0"],
    ["robot", "maps", "--task", "pour", "--sheet", "maps.jpg"],
    ["robot", "study", "--tasks", "stack"],
    ["robot", "study", "--obs", "rgb", "voltron"],
    ["robot", "study", "--train-seeds", "0", "0"],
    ["robot", "study", "--steps", "0"],
    ["robot", "ship", "--task", "stack", "--note", "x"],
    ["robot", "ship", "--task", "pour", "--obs", "clip", "--note", "x"],
    ["robot", "ship", "--task", "pour", "--checkpoint", "missing.pt", "--note", "x"],
    ["robot", "study", "--chart", "chart.svg", "--report-only"],
])
def test_bad_input_exits_2_with_one_line(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path / "home"))
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("uad-lite: error:"), err


@pytest.mark.parametrize("argv", [
    ["robot", "eval", "--task", "pour", "--setting", "pose"],  # no --obs
    ["robot", "train", "--task", "pour", "--obs", "rgb", "--mirror", "0.5"],  # a switch of earlier editions: a recipe now
])
def test_bad_arguments_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2 and capsys.readouterr().err.count("\n") == 1


def test_train_with_the_mirror_recipe(capsys, tmp_path):
    from uad_lite.robot.demos import record_demos
    from uad_lite.robot.policy.train import load_checkpoint

    demos, ckpt = tmp_path / "open", tmp_path / "mirror.pt"
    record_demos("open", demos, 1, camera_size=(32, 32), progress=False)
    assert main(["robot", "train", "--task", "open", "--obs", "oracle", "--recipe", "mirror", "--demos", str(demos),
                 "--checkpoint", str(ckpt), "--steps", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["complete"]
    state = load_checkpoint(ckpt)
    assert state["train_config"]["mirror"] == 0.5 and state["train_config"]["steps"] == 2
    config = state["model_config"]
    assert config["visual_votes"] and not config["robot_votes"] and not config["height_votes"]
    assert "vote_prior.weight" in state["model"]


def test_train_and_eval_with_the_height_votes_recipe(tiny_demos, capsys, tmp_path):  # noqa: F811
    from uad_lite.robot.policy.train import load_checkpoint

    ckpt = tmp_path / "heights.pt"
    assert main(["robot", "train", "--task", "insert", "--obs", "geometry", "--recipe", "height-votes", "--demos",
                 str(tiny_demos), "--checkpoint", str(ckpt), "--steps", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["complete"]
    config = load_checkpoint(ckpt)["model_config"]
    assert config["height_votes"] and not config["robot_votes"] and not config["visual_votes"]
    # Evaluation renders the robot's pixels for such a policy (the geometry observation alone would not).
    assert main(["robot", "eval", "--task", "insert", "--setting", "pose", "--obs", "geometry", "--trials", "1",
                 "--checkpoint", str(ckpt), "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["outcomes"]) == 1


def test_eval_prints_json(tiny_checkpoint, capsys, tmp_path):  # noqa: F811
    record = tmp_path / "trials.json"
    argv = ["robot", "eval", "--task", "insert", "--setting", "category", "--obs", "oracle", "--trials", "1",
            "--checkpoint", str(tiny_checkpoint), "--record", str(record), "--json"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["task"] == "insert" and result["setting"] == "category" and result["obs"] == "oracle"
    assert result["success_rate"] in (0.0, 1.0) and len(result["outcomes"]) == 1
    assert set(result["outcomes"][0]) >= {"seed", "success", "keyframes", "check", "wall_s"}
    assert json.loads(record.read_text())["outcomes"] == result["outcomes"]
    # The wrong policy for the task is refused.
    assert main(["robot", "eval", "--task", "pour", "--setting", "pose", "--obs", "oracle", "--trials", "1",
                 "--checkpoint", str(tiny_checkpoint)]) == 2


def test_study_report_only_on_empty_records(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path / "home"))
    assert main(["robot", "study", "--report-only", "--out", str(tmp_path / "study"),
                 "--chart", str(tmp_path / "c.png")]) == 0
    out = capsys.readouterr().out
    assert "| pour | pose | – | – | – | – |" in out and (tmp_path / "c.png").exists()
