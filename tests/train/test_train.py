"""Training: scene synthesis, targets, the resumable feature cache, the trainer (plain, resumed, DDP)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from synthetic import synthetic_annotations
from tiny import DIM, LANG, tiny_backbone, tiny_text_encoder
from uad_lite.errors import ConfigError
from uad_lite.nn.head import HeadConfig
from uad_lite.nn.model import ModelConfig, TorchAffordanceModel, load_checkpoint
from uad_lite.preprocess import Preprocess
from uad_lite.train.cache import CacheConfig, FeatureCache, ViewRef, build_cache
from uad_lite.train.composite import Backgrounds, ObjectView, SceneComposer
from uad_lite.train.targets import process_targets
from uad_lite.train.trainer import PRESETS, TrainConfig, _step_loss, load_config, noisy_text, train

TINY_MODEL = ModelConfig(head=HeadConfig(in_channels=DIM, lang_dim=LANG, filters=(16, 8, 1)),
                         preprocess=Preprocess(max_side=112))


def _square_view(object_id, colour, size=40):
    rgb = np.zeros((size, size, 3), np.uint8)
    mask = np.zeros((size, size), bool)
    mask[10:30, 10:30] = True
    rgb[mask] = colour
    left = np.zeros((size, size), np.float32)
    left[10:30, 10:20] = 1.0
    return ObjectView(rgb, mask, {f"left of {object_id}": left}, object_id, object_id)


class GreyBackgrounds(Backgrounds):
    def sample(self, shape, rng):
        return np.full((*shape, 3), 128, np.uint8)


def test_backgrounds_come_from_packaged_textures_or_noise():
    rng = np.random.default_rng(0)
    backgrounds = Backgrounds()
    assert len(backgrounds.textures) > 20  # robosuite, metaworld, gymnasium-robotics and libero textures
    for _ in range(5):
        bg = backgrounds.sample((48, 64), rng)
        assert bg.shape == (48, 64, 3) and bg.dtype == np.uint8 and bg.std() > 0
    assert Backgrounds(textures=[]).sample((48, 64), rng).std() > 0


def test_scene_targets_follow_their_object_and_respect_occlusion():
    composer = SceneComposer(GreyBackgrounds(textures=[]), size=(60, 80), scale=(0.9, 0.9))
    a, b = _square_view("a", (255, 0, 0)), _square_view("b", (0, 0, 255))
    for seed in range(20):
        scene = composer.compose([a, b], np.random.default_rng(seed), negatives=["absent thing"])
        r, b_ = scene.rgb[..., 0].astype(int), scene.rgb[..., 2].astype(int)
        red, blue = r > b_ + 60, b_ > r + 60
        assert set(scene.targets) == {"left of a", "left of b", "absent thing"}
        assert not scene.targets["absent thing"].any()
        # a target lies on its own object's visible pixels only (b was pasted last and occludes a)
        assert not (scene.targets["left of a"] > 0.5)[blue].any()
        assert (scene.targets["left of b"] > 0.5).sum() > 0 and not (scene.targets["left of b"] > 0.5)[red].any()
        # the "left" half follows a horizontal flip: the target covers half of the object either way
        assert 0.3 < (scene.targets["left of b"] > 0.5).sum() / blue.sum() < 0.7


def test_targets_are_thresholded_blurred_and_area_pooled():
    half = np.full((1, 28, 28), 0.5, np.float32)
    assert not process_targets(half, (2, 2)).any()          # <= 0.5 becomes 0
    flat = np.full((1, 28, 28), 0.8, np.float32)
    np.testing.assert_allclose(process_targets(flat, (2, 2)), 0.8, rtol=1e-5)  # blur and pooling keep a constant
    block = np.zeros((1, 28, 28), np.float32)
    block[0, :14, :14] = 1.0
    out = process_targets(block, (2, 2))[0]
    # 1-D kernel (sigma 1): [e^-0.5, 1, e^-0.5] / sum = [0.2741, 0.4519, 0.2741]. Across the block's right edge
    # each of rows 0..12 leaks 0.2741 and row 13 leaks 0.7259 * 0.2741, so cell (0, 1) gets
    # 0.2741 * 13.7259 = 3.762 over 196 pixels = 0.01920; the corner cell gets 0.2741^2 / 196 = 0.000383;
    # cell (0, 0) keeps 196 - 2 * 3.762 - 0.0751 = 188.40 / 196 = 0.9612 (reflect padding loses nothing).
    np.testing.assert_allclose(out, [[0.9612, 0.01920], [0.01920, 0.000383]], rtol=2e-3)


def _views(n=6):
    refs = []
    for i in range(n):
        view = _square_view(f"o{i}", (40 * i % 255, 200, 90))
        refs.append(ViewRef(view.object_id, view.category, list(view.maps), lambda v=view: v))
    return refs, {f"o{i}": ("val" if i == 0 else "train") for i in range(n)}


def _extract(rgb):
    small = torch.nn.functional.adaptive_avg_pool2d(torch.from_numpy(rgb).permute(2, 0, 1)[None].float(), (3, 4))
    return small[0].repeat(DIM // 3 + 1, 1, 1)[:DIM].numpy() / 255.0


def _embed(texts):
    return np.stack([np.random.default_rng(abs(hash(t)) % 2**32).standard_normal(LANG) for t in texts]).astype(np.float32)


def test_the_presence_term_charges_one_bright_patch_on_an_absent_object():
    logits = torch.full((2, 1, 24, 32), -6.0)   # the rooms' grid
    logits[:, 0, 2, 3] = 4.0                      # one bright patch in each slot's map
    targets = torch.zeros(2, 24, 32)
    targets[0, 2, 3] = 1.0                        # slot 0: the part is there; slot 1: an absent object
    batch = (None, torch.tensor([0, 0]), None, targets)

    def loss(presence):
        weights = logits.clone().requires_grad_()
        value = _step_loss(lambda *_: weights, batch, presence=presence)
        value.backward()
        return float(value), weights.grad[:, 0]

    plain, _ = loss(0.0)
    charged, grad = loss(1.0)
    bce = torch.nn.functional.binary_cross_entropy_with_logits
    assert plain < 0.01, "in the patch mean the bright patch on the absent object hardly counts"
    expected = (bce(torch.tensor(4.0), torch.tensor(1.0)) + bce(torch.tensor(4.0), torch.tensor(0.0))) / 2
    assert charged - plain == pytest.approx(float(expected), rel=1e-5)
    assert grad[1, 2, 3] > 10 * grad[1].abs().flatten()[torch.arange(768) != 2 * 32 + 3].max(), "it pushes the maximum down"


def test_text_noise_moves_each_embedding_by_about_its_length_and_keeps_unit_length():
    lang = torch.nn.functional.normalize(torch.randn(64, LANG), dim=1)
    moved = noisy_text(lang, 0.3, np.random.default_rng(0))
    assert torch.allclose(moved.norm(dim=1), torch.ones(64), atol=1e-5)
    cosine = (moved * lang).sum(1)
    assert (cosine < 0.999).all() and (cosine > 0.9).all(), "near the phrasing, never on it"
    assert not torch.allclose(moved, noisy_text(lang, 0.3, np.random.default_rng(1))), "drawn anew with each rng"


def test_cache_build_resumes_after_a_crash(tmp_path):
    views, splits = _views()
    config = CacheConfig(scenes_per_view=6, canvas=(42, 56), objects=(1, 3))
    whole = build_cache(tmp_path / "whole", views, splits, _extract, _embed, (3, 4), DIM, config, progress=False)
    calls = {"n": 0}

    def crashing(rgb):
        calls["n"] += 1
        if calls["n"] == 34:
            raise KeyboardInterrupt
        return _extract(rgb)

    with pytest.raises(KeyboardInterrupt):
        build_cache(tmp_path / "part", views, splits, crashing, _embed, (3, 4), DIM, config, progress=False)
    partial = json.loads((tmp_path / "part" / "meta.json").read_text())
    assert partial["done"] == 32  # flushed in chunks of 32: nothing after the last flush is trusted
    resumed = build_cache(tmp_path / "part", views, splits, _extract, _embed, (3, 4), DIM, config, progress=False)
    assert resumed.complete and whole.meta["scenes"] == resumed.meta["scenes"] == 36
    np.testing.assert_array_equal(np.asarray(whole.features), np.asarray(resumed.features))
    np.testing.assert_array_equal(np.asarray(whole.targets), np.asarray(resumed.targets))
    np.testing.assert_array_equal(whole.slots, resumed.slots)
    assert [s["split"] for s in whole.scenes].count("val") == 6 and (tmp_path / "whole" / "preview.png").exists()
    with pytest.raises(ConfigError, match="other settings"):
        build_cache(tmp_path / "part", views, splits, _extract, _embed, (3, 4), DIM,
                    CacheConfig(scenes_per_view=2, canvas=(42, 56)), progress=False)


@pytest.fixture(scope="module")
def small_cache(tmp_path_factory):
    views, splits = _views()
    return build_cache(tmp_path_factory.mktemp("cache"), views, splits, _extract, _embed, (3, 4), DIM,
                       CacheConfig(scenes_per_view=8, canvas=(42, 56), objects=(1, 2)), progress=False)


def test_training_learns_and_resumes(small_cache, tmp_path):
    config = TrainConfig(epochs=4, batch_size=8, lr=5e-3, lr_step=2, model=TINY_MODEL)
    out = tmp_path / "ck.pt"
    first = train(small_cache, TrainConfig(**{**config.__dict__, "epochs": 2}), out, progress=False, log=lambda *_: None)
    assert len(first.meta["history"]) == 2
    resumed = train(small_cache, config, out, resume=True, progress=False, log=lambda *_: None)
    straight = train(small_cache, config, tmp_path / "straight.pt", progress=False, log=lambda *_: None)
    history = resumed.meta["history"]
    assert [h["epoch"] for h in history] == [1, 2, 3, 4] and history[-1]["train_loss"] < history[0]["train_loss"]
    assert history[1]["lr"] == pytest.approx(5e-3 * 0.75)  # StepLR every 2 epochs
    for k, v in straight.head_state.items():  # seeded: resuming gives the weights of an uninterrupted run
        torch.testing.assert_close(resumed.head_state[k], v)
    loaded = load_checkpoint(out)
    assert loaded.config.head == TINY_MODEL.head and (tmp_path / "ck.pt.loss.png").exists()


def test_resuming_from_a_pickled_payload_runs_nothing(small_cache, tmp_path):
    from hostile import malicious_checkpoint
    from uad_lite.errors import WeightsError

    evil = malicious_checkpoint(tmp_path / "ck.pt", tmp_path / "owned", format="uad-lite-checkpoint", head={})
    with pytest.raises(WeightsError, match="only tensors and plain values"):
        train(small_cache, TrainConfig(epochs=1, model=TINY_MODEL), evil, resume=True, progress=False,
              log=lambda *_: None)
    assert not (tmp_path / "owned").exists()


def test_ddp_with_two_processes_matches_itself(small_cache, tmp_path):
    script = tmp_path / "ddp.py"
    script.write_text(f"""
import sys, torch
sys.path[:0] = {[str(Path(__file__).parent), str(Path(__file__).parent.parent)]!r}
from test_train import TINY_MODEL
from uad_lite.train.cache import FeatureCache
from uad_lite.train.trainer import TrainConfig, train
ck = train(FeatureCache({str(small_cache.folder)!r}), TrainConfig(epochs=2, batch_size=4, model=TINY_MODEL),
           {str(tmp_path / 'ddp.pt')!r}, progress=False, log=lambda *_: None)
torch.save(ck.head_state, {str(tmp_path)!r} + f"/rank{{torch.distributed.get_rank()}}.pt")
""")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
                           str(script)], capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    a, b = torch.load(tmp_path / "rank0.pt"), torch.load(tmp_path / "rank1.pt")
    for k in a:
        torch.testing.assert_close(a[k], b[k])  # gradients were all-reduced: both ranks hold the same head
    assert len(load_checkpoint(tmp_path / "ddp.pt").meta["history"]) == 2


def test_config_presets_and_files(tmp_path):
    assert PRESETS["released"].lr == 2e-3 and PRESETS["released"].batch_size == 32 and PRESETS["released"].epochs == 50
    assert PRESETS["paper"].lr == 1e-3 and PRESETS["paper"].batch_size == 8 and PRESETS["paper"].lr_step is None
    (tmp_path / "c.toml").write_text('preset = "paper"\nepochs = 3\n[cache]\nslots = 4\n')
    cfg = load_config(tmp_path / "c.toml")
    assert (cfg.lr, cfg.epochs, cfg.cache.slots, cfg.cache.canvas) == (1e-3, 3, 4, (336, 448))
    (tmp_path / "c.json").write_text('{"cache": {"nonsense": 1}}')
    with pytest.raises(ConfigError, match="bad cache config"):
        load_config(tmp_path / "c.json")
    (tmp_path / "broken.toml").write_text("epochs = = 3")
    with pytest.raises(ConfigError, match="cannot parse"):
        load_config(tmp_path / "broken.toml")
    with pytest.raises(ConfigError, match="unknown preset"):
        load_config(None, "fast")


def test_recipe_end_to_end_with_held_out_splits(tmp_path):
    from uad_lite.annotate.dataset import AnnotationDataset
    from uad_lite.train.data import Splits
    from uad_lite.train.recipe import run

    data = synthetic_annotations(tmp_path / "ann")
    config = TrainConfig(epochs=2, batch_size=4, model=TINY_MODEL, cache=CacheConfig(scenes_per_view=1))
    ck = run(data, tmp_path / "ck.pt", config, backbone=tiny_backbone(),
             text_encoder=tiny_text_encoder(tmp_path / "text"), log=lambda *_: None)
    splits = Splits.load(tmp_path / "ck.pt.splits.json")
    trained = set(splits.train_objects) | set(splits.val_objects)
    assert splits.novel_categories and not trained & set(splits.novel_instance_objects)
    cats = {i.object_id: i.category for i in AnnotationDataset(data)}
    assert not any(cats[o] in splits.novel_categories for o in trained)
    cache = FeatureCache(tmp_path / "ck.pt.features")
    used = {cache.instructions[k] for k in cache.slots[cache.slots >= 0]}
    assert not used & set(splits.novel_instructions)   # held-out instructions are never trained on
    rows = [json.loads(r) for r in (tmp_path / "ck.pt.heldout" / "annotations.jsonl").read_text().splitlines()]
    assert {r["split"] for r in rows} <= {"train", "novel_instance", "novel_category", "novel_instruction"}
    assert {"novel_category", "train"} <= {r["split"] for r in rows}
    for r in rows:
        assert (tmp_path / "ck.pt.heldout" / r["mask"]).exists() and r["part"] in ("handle", "body")
    assert ck.meta["data"]["objects"] == 12


def test_train_cli_errors_are_one_line(tmp_path):
    def run_cli(*args):
        return subprocess.run([sys.executable, "-m", "uad_lite", "train", *map(str, args)], capture_output=True,
                              text=True, timeout=120)

    done = run_cli("--data", tmp_path / "nothing", "--out", tmp_path / "ck.pt")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "annotation folder" in done.stderr
    (tmp_path / "bad.toml").write_text("epochs = [")
    done = run_cli("--data", tmp_path, "--out", tmp_path / "ck.pt", "--config", tmp_path / "bad.toml")
    assert done.returncode == 2 and "cannot parse" in done.stderr
