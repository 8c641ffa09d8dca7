import json

import numpy as np
import pytest

from uad_lite.cli import main


@pytest.mark.parametrize("argv", [
    ["robot", "expert", "--task", "stack"],
    ["robot", "expert", "--task", "open", "--setting", "instruction"],
    ["robot", "expert", "--task", "pour", "--setting", "novel"],
    ["robot", "expert", "--task", "pour", "--trials", "0"],
    ["robot", "demos", "--task", "pour", "--n", "1", "--out", "x", "--size", "8", "8"],
    ["robot", "render", "--task", "pour", "--out", "episode.png"],
])
def test_bad_input_exits_2_with_one_line(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("uad-lite: error:")


def test_missing_argument_exits_2_with_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        main(["robot", "demos", "--task", "pour"])
    assert e.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1


@pytest.mark.slow
def test_expert_json_and_demos(capsys, tmp_path):
    assert main(["robot", "expert", "--task", "insert", "--trials", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["success_rate"] == 1.0 and len(result["outcomes"]) == 1

    out = tmp_path / "demos"
    assert main(["robot", "demos", "--task", "open", "--n", "1", "--out", str(out), "--size", "24", "32"]) == 0
    episode = out / "episode_00000.npz"
    with np.load(episode) as d:
        k = len(d["action"])
        assert d["rgb"].shape == (k, 2, 24, 32, 3) and d["depth"].shape == (k, 2, 24, 32)
        assert d["part_mask"].dtype == bool and d["proprio"].shape == (k, 9)
        assert d["instruction"][0] == "handle of the cabinet -- region to grasp and pull open" and bool(d["success"])
        assert d["robot_mask"].shape == d["part_mask"].shape and d["robot_mask"].any()
    assert episode.with_suffix(".png").exists()
    mtime = episode.stat().st_mtime_ns
    assert main(["robot", "demos", "--task", "open", "--n", "1", "--out", str(out), "--size", "24", "32"]) == 0
    assert episode.stat().st_mtime_ns == mtime  # finished episodes are not redone
    assert main(["robot", "demos", "--task", "open", "--n", "1", "--out", str(out), "--size", "24", "32",
                 "--balanced"]) == 0
    assert episode.stat().st_mtime_ns == mtime  # open has one arrangement: nothing to balance, nothing redone


@pytest.mark.slow
def test_balanced_demos_alternate_the_arrangements_and_redo_other_episodes(tmp_path):
    from uad_lite.robot import make

    out = tmp_path / "demos"
    args = ["robot", "demos", "--task", "insert", "--n", "2", "--out", str(out), "--size", "16", "16"]
    assert main(args) == 0  # drawn at random: insert's seeds 0 and 1 both swap the objects
    first = [out / f"episode_{s:05d}.npz" for s in (0, 1)]
    assert [int(np.load(p)["arrangement"]) for p in first] == [-1, -1]
    mtimes = [p.stat().st_mtime_ns for p in first]
    assert main(args + ["--balanced"]) == 0
    assert [int(np.load(p)["arrangement"]) for p in first] == [0, 1]
    assert all(p.stat().st_mtime_ns != m for p, m in zip(first, mtimes))  # recorded again, arrangement fixed
    env = make("insert", "train", camera_size=None)
    for seed, p in zip((0, 1), first):
        with np.load(p) as d:  # the recorded grasp is where the arrangement put the marker
            layout = env.reset(seed=seed, options={"arrangement": int(d["arrangement"])})[1]["layout"]
            assert abs(float(d["action"][1][1]) - layout["marker"][1]) < 0.01 and bool(d["success"])
    assert json.loads((out / "index.json").read_text())["balanced"] is True
    mtimes = [p.stat().st_mtime_ns for p in first]
    assert main(args + ["--balanced"]) == 0
    assert [p.stat().st_mtime_ns for p in first] == mtimes  # finished balanced episodes are kept


@pytest.mark.slow
def test_render_writes_an_animation(tmp_path):
    from PIL import Image

    out = tmp_path / "insert.gif"
    assert main(["robot", "render", "--task", "insert", "--out", str(out)]) == 0
    with Image.open(out) as gif:
        assert gif.n_frames > 20 and gif.size == (320, 240)
