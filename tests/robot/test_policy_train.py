import json
import shutil
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from uad_lite import errors  # noqa: E402
from uad_lite.robot.policy.data import load_demos  # noqa: E402
from uad_lite.robot.policy.evaluate import PolicyAgent, evaluate_policy  # noqa: E402
from uad_lite.robot.policy.study import run_study, trial_record, write_report  # noqa: E402
from uad_lite.robot.policy.train import TASK_RECIPES, TrainConfig, load_checkpoint, recipe, train_policy  # noqa: E402

TINY = dict(dim=16, layers=1, heads=2, stem=(8, 16), rot_bins=36)
INSERT_LOW, INSERT_HIGH = (0.15, -0.55, 0.005), (0.85, 0.55, 0.7)
# Long enough for the tiny policy's loss to settle: about 0.65 of its first value after 120 steps, 0.76 after 60.
TINY_SETTINGS = dict(steps=120, checkpoint_every=20, warmup=5, lr=2e-3)
TINY_TRAINING = TrainConfig(**TINY_SETTINGS)


@pytest.fixture(scope="session")
def tiny_demos(tmp_path_factory):
    """Two real insert demonstrations with 32 x 32 cameras."""
    from uad_lite.robot.demos import record_demos

    out = tmp_path_factory.mktemp("policy-demos") / "insert"
    record_demos("insert", out, 2, camera_size=(32, 32), progress=False)
    return out


@pytest.fixture(scope="session")
def tiny_checkpoint(tiny_demos, tmp_path_factory):
    """A tiny insert policy with insert's recipe (its model settings), shortened to `TINY_SETTINGS`."""
    path = tmp_path_factory.mktemp("policies") / "insert-oracle.pt"
    train_policy("insert", "oracle", demos_dir=tiny_demos, checkpoint=path, progress=False, config=TINY_TRAINING,
                 model_config={**TINY, **recipe(TASK_RECIPES["insert"])[1]})
    return path


def test_demo_samples(tiny_demos):
    data = load_demos(tiny_demos, "oracle", INSERT_LOW, INSERT_HIGH, progress=False)
    k = sum(len(np.load(f)["action"]) for f in sorted(tiny_demos.glob("episode_*.npz")))
    assert len(data) == k and data.visual.shape == (k, 3, 1, 32, 32) and data.geom.shape == (k, 3, 4, 32, 32)
    assert data.step[0] == 0 and data.target_grip[:2].tolist() == [0.0, 1.0]  # reach open, grasp closed
    np.testing.assert_allclose(data.target_rot[1], 0, atol=2e-3)  # the grasp keeps the rotation (tracking error)
    assert data.cameras == ["front", "left", "right"]
    scene = load_demos(tiny_demos, "oracle", INSERT_LOW, INSERT_HIGH, progress=False, robot_votes=False)
    assert (scene.valid <= data.valid).all() and scene.valid.sum() < data.valid.sum()  # the arm's pixels left out
    np.testing.assert_array_equal(scene.geom, data.geom)


def test_training_reduces_the_loss(tiny_checkpoint):
    state = load_checkpoint(tiny_checkpoint)
    assert state["complete"] and state["step"] == TINY_TRAINING.steps and state["samples"] > 0
    losses = [h["loss"] for h in state["history"]]
    assert len(losses) == 6 and losses[-1] < 0.7 * losses[0]


def test_checkpoint_loads_and_acts(tiny_checkpoint):
    from uad_lite.robot import make

    agent = PolicyAgent(tiny_checkpoint)
    env = make("insert", "pose", camera_size=agent.camera_size, part_masks=True, robot_masks=True)
    obs, _ = env.reset(seed=0)
    action = agent.act(obs)
    env.close()
    assert action.shape == (7,) and np.all(np.isfinite(action)) and action[6] in (0.0, 1.0)
    assert np.linalg.norm(action[3:6]) <= np.pi + 1e-5


def test_geometry_control_has_no_visual_channel(tiny_demos, tmp_path):
    from uad_lite.robot import make

    data = load_demos(tiny_demos, "geometry", INSERT_LOW, INSERT_HIGH, progress=False)
    assert data.visual.shape[1:] == (3, 0, 32, 32)
    ckpt = tmp_path / "insert-geometry.pt"
    train_policy("insert", "geometry", demos_dir=tiny_demos, checkpoint=ckpt, model_config=TINY, progress=False,
                 config=TrainConfig(steps=3, checkpoint_every=3, warmup=1))
    agent = PolicyAgent(ckpt)
    env = make("insert", "pose", camera_size=agent.camera_size)
    obs, _ = env.reset(seed=0)
    action = agent.act(obs)
    env.close()
    assert agent.last_input["visual"].shape == (1, 3, 0, 32, 32) and np.all(np.isfinite(action))


def test_resume_after_kill_gives_the_same_weights(tiny_demos, tmp_path):
    config = dict(steps=40, checkpoint_every=4, warmup=5, lr=2e-3)
    whole = tmp_path / "whole.pt"
    train_policy("insert", "oracle", demos_dir=tiny_demos, checkpoint=whole, model_config=TINY, progress=False,
                 config=TrainConfig(**config))
    killed, ready = tmp_path / "killed.pt", tmp_path / "ready"
    # The run is killed where it stands after its second checkpoint (step 8): it waits there for the kill, so
    # the test does not depend on how fast the machine is.
    code = (f"import pathlib, time\n"
            f"import uad_lite.nn.statefile as statefile\n"
            f"from uad_lite.robot.policy.train import TrainConfig, train_policy\n"
            f"save = statefile.save_state\n"
            f"def save_then_wait(path, state):\n"
            f"    save(path, state)\n"
            f"    if state['step'] == 8:\n"
            f"        pathlib.Path({str(ready)!r}).touch()\n"
            f"        time.sleep(600)\n"
            f"statefile.save_state = save_then_wait\n"
            f"train_policy('insert', 'oracle', demos_dir={str(tiny_demos)!r}, checkpoint={str(killed)!r}, "
            f"model_config={TINY!r}, progress=False, config=TrainConfig(**{config!r}))\n")
    proc = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.time() + 300
    while not ready.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    partial = load_checkpoint(killed)
    assert not partial["complete"] and partial["step"] == 8
    with pytest.raises(errors.ConfigError, match="unfinished"):
        PolicyAgent(killed)
    with pytest.raises(errors.ConfigError, match="another model"):  # resuming with other model options
        train_policy("insert", "oracle", demos_dir=tiny_demos, checkpoint=killed, progress=False,
                     model_config={**TINY, "robot_votes": False}, config=TrainConfig(**config))
    train_policy("insert", "oracle", demos_dir=tiny_demos, checkpoint=killed, model_config=TINY, progress=False,
                 config=TrainConfig(**config))
    a, b = load_checkpoint(whole), load_checkpoint(killed)
    assert b["complete"] and b["step"] == 40
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)
    with pytest.raises(errors.ConfigError, match="other settings"):
        train_policy("insert", "oracle", demos_dir=tiny_demos, checkpoint=killed, model_config=TINY,
                     progress=False, config=TrainConfig(**{**config, "steps": 50}))


def test_a_policy_checkpoint_with_a_pickled_payload_runs_nothing(tiny_demos, tmp_path):
    """robot eval|study --checkpoint and training resume read checkpoints without unpickling code."""
    from hostile import malicious_checkpoint

    evil = malicious_checkpoint(tmp_path / "evil.pt", tmp_path / "owned", complete=True, step=1)
    with pytest.raises(errors.ConfigError, match="unreadable policy checkpoint"):
        PolicyAgent(evil)
    with pytest.raises(errors.ConfigError, match="unreadable policy checkpoint"):
        train_policy("insert", "oracle", demos_dir=tiny_demos, checkpoint=evil, progress=False)
    assert not (tmp_path / "owned").exists()


def test_a_checkpoint_refuses_demonstrations_recorded_again(tiny_checkpoint, tiny_demos, tmp_path):
    import shutil

    from uad_lite.robot.demos import record_demos

    demos = tmp_path / "insert"
    shutil.copytree(tiny_demos, demos)
    assert train_policy("insert", "oracle", demos_dir=demos, checkpoint=tiny_checkpoint, progress=False,
                        config=TINY_TRAINING)["complete"]
    record_demos("insert", demos, 2, camera_size=(32, 32), progress=False, balanced=True)  # episode 0 changes
    with pytest.raises(errors.ConfigError, match="other demonstrations"):
        train_policy("insert", "oracle", demos_dir=demos, checkpoint=tiny_checkpoint, progress=False,
                     config=TINY_TRAINING)
    state = load_checkpoint(tiny_checkpoint)
    del state["demos_digest"]  # a checkpoint from before the digest cannot tell: it is trusted
    torch.save(state, tmp_path / "old.pt")
    assert train_policy("insert", "oracle", demos_dir=demos, checkpoint=tmp_path / "old.pt", progress=False,
                        config=TINY_TRAINING)["complete"]


def test_checkpoints_of_earlier_editions_load_or_are_refused_by_name(tiny_checkpoint, tiny_demos, tmp_path):
    state = load_checkpoint(tiny_checkpoint)
    config = dict(state["train_config"])
    # As the study's checkpoints were saved before this edition: the retired augmentations recorded as off, no
    # mirror option yet, and the observation kind under the model config's old key.
    del state["train_config"]["mirror"]
    state["train_config"].update(shift_m=(0.0, 0.0, 0.0), scale=0.0)
    state["model_config"]["obs"] = state["model_config"].pop("kind")
    old = tmp_path / "old.pt"
    torch.save(state, old)
    assert train_policy("insert", "oracle", demos_dir=tiny_demos, checkpoint=old, config=TrainConfig(**config),
                        progress=False)["complete"]
    assert PolicyAgent(old).config.kind == "oracle"
    state["train_config"]["shift_m"] = (0.05, 0.05, 0.02)  # trained with the shift on
    torch.save(state, old)
    with pytest.raises(errors.ConfigError, match=r"trained with shift_m=\(0.05, 0.05, 0.02\), an augmentation"):
        train_policy("insert", "oracle", demos_dir=tiny_demos, checkpoint=old, progress=False,
                     config=TrainConfig(**config))
    assert PolicyAgent(old).kind.name == "oracle"  # evaluation needs only the weights and the model config


def test_recipes_name_the_study_and_its_variants():
    from uad_lite.robot import TASKS
    from uad_lite.robot.policy.model import PolicyConfig
    from uad_lite.robot.policy.train import RECIPES, TASK_RECIPES, recipe, recipe_of

    assert recipe("plain") == (TrainConfig(), {})
    config, model = recipe("mirror", seed=2)
    assert (config.mirror, config.steps, config.seed) == (0.5, 4000, 2)
    assert model == {"visual_votes": True, "robot_votes": False}
    assert recipe("mirror", steps=10)[0].steps == 10  # given settings win over the recipe's
    assert set(RECIPES) == {"plain", "mirror", "vote-prior", "height-votes"}
    assert set(TASK_RECIPES) == set(TASKS) and set(TASK_RECIPES.values()) <= set(RECIPES)
    policy = PolicyConfig("oracle", 3, (0, 0, 0), (1, 1, 1)).to_dict()
    for name in RECIPES:  # a checkpoint's saved settings name their recipe, at any steps and seed
        config, model = recipe(name, steps=7, seed=3)
        assert recipe_of(asdict(config), {**policy, **model}) == name
    assert recipe_of(asdict(TrainConfig(mirror=0.25)), policy) is None
    with pytest.raises(errors.ConfigError, match="unknown recipe 'shift'"):
        recipe("shift")


def test_mirrored_training_on_mirror_image_cameras(tmp_path):
    from uad_lite.robot.demos import record_demos

    demos = tmp_path / "open"
    record_demos("open", demos, 1, camera_size=(32, 32), progress=False)  # left and right: mirror images
    config = TrainConfig(steps=3, warmup=1, mirror=1.0)
    result = train_policy("open", "oracle", demos_dir=demos, checkpoint=tmp_path / "m.pt", model_config=TINY,
                          progress=False, config=config)
    assert result["complete"] and load_checkpoint(tmp_path / "m.pt")["train_config"]["mirror"] == 1.0
    with pytest.raises(errors.ConfigError, match="other settings"):
        train_policy("open", "oracle", demos_dir=demos, checkpoint=tmp_path / "m.pt", progress=False,
                     config=TrainConfig(steps=3, warmup=1))


def test_mirroring_needs_mirror_image_cameras(tiny_demos, tmp_path):
    with pytest.raises(errors.ConfigError, match="cannot be mirrored"):  # insert's cameras look at y = 0.05
        train_policy("insert", "oracle", demos_dir=tiny_demos, checkpoint=tmp_path / "m.pt", model_config=TINY,
                     progress=False, config=TrainConfig(steps=2, mirror=0.5))
    with pytest.raises(errors.ConfigError, match="share in"):
        train_policy("insert", "oracle", demos_dir=tiny_demos, checkpoint=tmp_path / "m.pt", progress=False,
                     config=TrainConfig(mirror=1.5))


def test_evaluation_records_every_trial_and_resumes(tiny_checkpoint, tmp_path, monkeypatch):
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path / "home"))
    record = trial_record(tmp_path / "study", "insert", "pose", "oracle")
    first = evaluate_policy("insert", "pose", "oracle", trials=1, checkpoint=tiny_checkpoint, record=record)
    assert first["trials"] == 1 and len(first["outcomes"]) == 1 and first["success_rate"] in (0.0, 1.0)
    outcome = first["outcomes"][0]
    assert outcome["seed"] == 0 and 1 <= outcome["keyframes"] <= 8 and "lean_deg" in outcome["check"]
    saved = json.loads(record.read_text())
    assert saved["outcomes"] == first["outcomes"]
    again = evaluate_policy("insert", "pose", "oracle", trials=2, checkpoint=tiny_checkpoint, record=record)
    assert again["outcomes"][0] == outcome and again["outcomes"][1]["seed"] == 1  # trial 0 was not rerun
    report = write_report(tmp_path / "study", trials=2, chart=tmp_path / "chart.png")
    k = sum(o["success"] for o in again["outcomes"])
    assert f"| insert | pose | {k / 2:.0%} ({k}/2) |" in report["table"]
    assert (tmp_path / "chart.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((tmp_path / "study" / "results.json").read_text())["success"]["insert/pose/oracle"] == k / 2


def test_study_records_travel_to_another_machine(tiny_checkpoint, tmp_path, monkeypatch):
    """A trial record names its policy by its weights, not by a path: on a machine with an empty home, the
    same weights elsewhere keep their trials, and a study whose records are complete trains nothing."""
    study = tmp_path / "study"
    record = trial_record(study, "insert", "pose", "oracle")
    first = evaluate_policy("insert", "pose", "oracle", trials=2, checkpoint=tiny_checkpoint, record=record)
    saved = json.loads(record.read_text())
    assert str(tmp_path) not in record.read_text() and saved["policy"] == "insert-oracle.pt"
    elsewhere = tmp_path / "other" / "insert-oracle.pt"
    elsewhere.parent.mkdir()
    shutil.copy(tiny_checkpoint, elsewhere)
    again = evaluate_policy("insert", "pose", "oracle", trials=2, checkpoint=elsewhere, record=record)
    assert again["outcomes"] == first["outcomes"] and again["checkpoint"] == str(elsewhere)  # nothing rerun

    home = tmp_path / "fresh-home"
    monkeypatch.setenv("UAD_LITE_HOME", str(home))
    report = run_study(("insert",), ("oracle",), settings=("pose",), trials=2, out_dir=study, progress=False,
                       overrides=TINY_SETTINGS)
    assert not (home / "robot").exists()  # no demonstrations recorded, no policy trained
    k = sum(o["success"] for o in first["outcomes"])
    assert report["success"]["insert/pose/oracle"] == k / 2
    # A longer study is another run: the same records do not stand for it (it would train).
    from uad_lite.robot.policy.study import _run_recorded

    assert _run_recorded(study, "insert", "oracle", 0, ("pose",), 2, TINY_TRAINING.steps)
    assert not _run_recorded(study, "insert", "oracle", 0, ("pose",), 2, 1500)
    assert not _run_recorded(study, "insert", "oracle", 0, ("pose",), 3, TINY_TRAINING.steps)
    # So is a run of another recipe than the task's, and its command says which it was.
    assert saved["recipe"] == TASK_RECIPES["insert"]
    record.write_text(json.dumps({**saved, "recipe": "height-votes"}))
    assert not _run_recorded(study, "insert", "oracle", 0, ("pose",), 2, TINY_TRAINING.steps)
    run = write_report(study, trials=2)["cells"]["insert/pose/oracle"][0]
    assert run["train"] == "uad-lite robot train --task insert --obs oracle --seed 0 --recipe height-votes --steps 120"


def test_study_pools_the_trials_of_every_training_run(tiny_demos, tiny_checkpoint, tmp_path, monkeypatch):
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path / "home"))
    study = tmp_path / "study"
    # A second training run, at the default path of its seed, evaluated on the same episode seeds.
    second = train_policy("insert", "oracle", demos_dir=tiny_demos, model_config=TINY, progress=False,
                          config=TrainConfig(steps=20, checkpoint_every=10, warmup=5, lr=2e-3, seed=1))
    assert Path(second["checkpoint"]) == tmp_path / "home" / "robot" / "policies" / "insert-oracle-seed1.pt"
    runs = [evaluate_policy("insert", "pose", "oracle", trials=2, checkpoint=tiny_checkpoint,
                            record=trial_record(study, "insert", "pose", "oracle")),
            evaluate_policy("insert", "pose", "oracle", trials=2, train_seed=1,
                            record=trial_record(study, "insert", "pose", "oracle", 1))]
    assert runs[1]["checkpoint"] == second["checkpoint"]
    assert [o["seed"] for r in runs for o in r["outcomes"]] == [0, 1, 0, 1]
    assert sorted(p.name for p in (study / "trials").iterdir()) == ["insert-pose-oracle-seed1.json",
                                                                     "insert-pose-oracle.json"]
    report = write_report(study, trials=2)
    k = sum(o["success"] for r in runs for o in r["outcomes"])
    assert f"| insert | pose | {k / 4:.0%} ({k}/4) |" in report["table"]
    assert report["success"]["insert/pose/oracle"] == k / 4 and report["training_runs"]["insert/pose/oracle"] == 2
    # Trainings are read from the home's policies (the first run's checkpoint lies elsewhere, the second's there).
    assert set(report["trainings"]) == {"insert-oracle-seed1"} and report["trainings"]["insert-oracle-seed1"]["complete"]
    # On a machine without that checkpoint (a fresh one), the report keeps what the last report read.
    Path(second["checkpoint"]).unlink()
    assert write_report(study, trials=2)["trainings"] == report["trainings"]


def test_affordance_policy_caches_maps_and_checks_its_bundle(tiny_demos, tiny_bundle, tmp_path, monkeypatch):
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path / "home"))
    ckpt = tmp_path / "insert-affordance.pt"
    config = TrainConfig(steps=3, checkpoint_every=3, warmup=1)
    train_policy("insert", "affordance", demos_dir=tiny_demos, checkpoint=ckpt, bundle=tiny_bundle.path,
                 model_config=TINY, progress=False, config=config)
    cache = list((tmp_path / "home" / "robot" / "features").glob("*/insert/episode_*.npz"))
    assert len(cache) == 2
    with np.load(cache[0]) as c:
        assert c["affordance"].shape[1:] == (3, 32, 32) and c["dinov2"].ndim == 5
    mtime = cache[0].stat().st_mtime_ns
    train_policy("insert", "dinov2", demos_dir=tiny_demos, checkpoint=tmp_path / "insert-dinov2.pt",
                 bundle=tiny_bundle.path, model_config=TINY, progress=False, config=config)
    assert cache[0].stat().st_mtime_ns == mtime  # the second observation reused the cached backbone pass
    result = evaluate_policy("insert", "instruction", "affordance", trials=1, checkpoint=ckpt, bundle=tiny_bundle.path,
                             sheets=tmp_path / "sheets")
    assert result["bundle"]["name"] == tiny_bundle.name and len(result["outcomes"]) == 1
    from PIL import Image

    sheet = Image.open(tmp_path / "sheets" / "insert-instruction-affordance-00000.png")
    assert sheet.size == (3 * 32, 2 * result["outcomes"][0]["keyframes"] * 32)  # cameras x (image, map) per keyframe

    other = tmp_path / "other-bundle"
    shutil.copytree(tiny_bundle.path, other)
    manifest = json.loads((other / "manifest.json").read_text())
    name = next(iter(manifest["files"]))
    manifest["files"][name]["sha256"] = "0" * 64  # another head, as far as the fingerprint can tell
    (other / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(errors.ConfigError, match="trained on the maps of bundle"):
        PolicyAgent(ckpt, bundle=other)

    stale = load_checkpoint(ckpt)
    del stale["obs_version"]  # as an affordance policy trained before the per-object maps
    torch.save(stale, tmp_path / "old-insert-affordance.pt")
    with pytest.raises(errors.ConfigError, match="version 1 of the affordance observation"):
        PolicyAgent(tmp_path / "old-insert-affordance.pt", bundle=tiny_bundle.path)
    with pytest.raises(errors.ConfigError, match="version 1 of the affordance observation"):
        train_policy("insert", "affordance", demos_dir=tiny_demos, checkpoint=tmp_path / "old-insert-affordance.pt",
                     bundle=tiny_bundle.path, model_config=TINY, progress=False, config=config)
