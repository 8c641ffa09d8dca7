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


@pytest.mark.slow
def test_render_writes_an_animation(tmp_path):
    from PIL import Image

    out = tmp_path / "insert.gif"
    assert main(["robot", "render", "--task", "insert", "--out", str(out)]) == 0
    with Image.open(out) as gif:
        assert gif.n_frames > 20 and gif.size == (320, 240)
