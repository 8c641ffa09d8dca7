import json
import shutil
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from test_builder import tiny, tiny_installed  # noqa: E402,F401  (tiny weight packages, shared fixtures)
from test_policy_train import tiny_checkpoint, tiny_demos  # noqa: E402,F401  (shared fixtures)

from uad_lite.bundle import Bundle  # noqa: E402
from uad_lite.cli import main  # noqa: E402
from uad_lite.errors import ConfigError  # noqa: E402
from uad_lite.export import build_bundle  # noqa: E402
from uad_lite.robot import TASKS  # noqa: E402
from uad_lite.robot.policy import default_checkpoint, shipped  # noqa: E402
from uad_lite.robot.policy.evaluate import evaluate_policy  # noqa: E402
from uad_lite.robot.policy.model import KeyframePolicy, PolicyConfig  # noqa: E402
from uad_lite.robot.policy.observations import bundle_fingerprint  # noqa: E402
from uad_lite.robot.policy.train import TASK_RECIPES, check_observation_version, load_checkpoint  # noqa: E402


def test_a_shipped_policy_drops_the_resume_state_and_evaluation_finds_it(tiny_checkpoint, tmp_path,  # noqa: F811
                                                                         monkeypatch, capsys):
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path / "home"))
    root = tmp_path / "shipped"
    record = tmp_path / "record.json"
    evaluate_policy("insert", "pose", "oracle", trials=1, checkpoint=tiny_checkpoint, record=record)
    assert main(["robot", "ship", "--task", "insert", "--obs", "oracle", "--checkpoint", str(tiny_checkpoint),
                 "--note", "a tiny test policy", "--records", str(record), "--out", str(root)]) == 0
    path = root / "insert" / "oracle.safetensors"
    assert str(path) in capsys.readouterr().out
    state = load_checkpoint(path)
    assert state["complete"] and not set(shipped.RESUME_ONLY) & set(state)
    assert state["model"].keys() == load_checkpoint(tiny_checkpoint)["model"].keys()
    about = json.loads(path.with_suffix(".json").read_text())
    assert about["note"] == "a tiny test policy" and about["task"] == "insert" and about["obs"] == "oracle"
    assert set(about["success"]) == {"pose"} and about["success"]["pose"]["trials"] == 1
    assert about["training"]["recipe"] == TASK_RECIPES["insert"]  # the settings it was trained with, by name
    assert not Path(state["demos_dir"]).is_absolute()

    # Nothing trained at the default path: evaluation takes the shipped policy; a trained one comes first.
    monkeypatch.setattr(shipped, "SHIPPED_DIR", root)
    assert shipped.policy_checkpoint("insert", "oracle") == path
    assert evaluate_policy("insert", "pose", "oracle", trials=1)["checkpoint"] == str(path)
    trained = default_checkpoint("insert", "oracle")
    trained.parent.mkdir(parents=True)
    shutil.copy(tiny_checkpoint, trained)
    assert shipped.policy_checkpoint("insert", "oracle") == trained
    assert shipped.policy_checkpoint("insert", "oracle", train_seed=1) == default_checkpoint("insert", "oracle", 1)
    assert shipped.policy_checkpoint("pour", "oracle", checkpoint=tmp_path / "x.pt") == tmp_path / "x.pt"
    # An unfinished checkpoint is not shipped.
    unfinished = load_checkpoint(tiny_checkpoint)
    unfinished["complete"] = False
    from uad_lite.nn.statefile import save_state

    save_state(tmp_path / "unfinished.pt", unfinished)
    assert main(["robot", "ship", "--task", "insert", "--obs", "oracle", "--checkpoint",
                 str(tmp_path / "unfinished.pt"), "--note", "x", "--out", str(root)]) == 2


@pytest.mark.parametrize("task", TASKS)
def test_the_package_ships_a_trained_affordance_policy_per_task(task):
    path = shipped.shipped_policy(task, "affordance")
    state = load_checkpoint(path)
    assert state["complete"] and state["task"] == task and state["obs"] == "affordance"
    check_observation_version(state, path)
    policy = KeyframePolicy(PolicyConfig.from_dict(state["model_config"]))
    policy.load_state_dict(state["model"])  # strict: every weight is there
    about = json.loads(path.with_suffix(".json").read_text())
    assert about["note"] and about["bundle"]["fingerprint"] == state["bundle"]["fingerprint"]
    assert about["training"]["steps"] == state["step"]


def test_the_shipped_policies_are_a_few_megabytes():
    files = [p for p in shipped.SHIPPED_DIR.rglob("*") if p.is_file()]
    assert {p.suffix for p in files} <= {".safetensors", ".json"}
    assert sum(p.stat().st_size for p in files) < 10e6


def test_the_head_behind_a_shipped_policys_maps_is_pinned_and_rebuilt(tiny_installed, tmp_path, monkeypatch):  # noqa: F811
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path / "home"))
    head, root = tiny_installed / "head", tmp_path / "shipped"
    fingerprint = bundle_fingerprint(build_bundle(head, tmp_path / "trained-on"))  # the bundle a policy trained on
    assert shipped.pinned_bundle(fingerprint, root) is None, "nothing pinned yet"
    with pytest.raises(ConfigError, match="not 000000000000"):
        shipped.pin_head(head, "000000000000", root)  # a head that did not make that bundle is refused
    assert not shipped.pinned_head("000000000000", root).exists()
    pinned = shipped.pin_head(head, fingerprint, root)
    assert pinned == root / "heads" / fingerprint and sorted(p.name for p in pinned.iterdir()) == sorted(shipped.HEAD_FILES)
    shutil.rmtree(tmp_path / "home")  # a fresh machine: the bundle is rebuilt from the pinned head
    path = shipped.pinned_bundle(fingerprint, root)
    assert bundle_fingerprint(Bundle.open(path)) == fingerprint
    stamp = (path / "manifest.json").stat().st_mtime_ns
    assert shipped.pinned_bundle(fingerprint, root) == path and (path / "manifest.json").stat().st_mtime_ns == stamp
