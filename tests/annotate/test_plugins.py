"""Plugin discovery: built-ins, a third-party package through its entry point, name clashes, view selectors."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from uad_lite.annotate.assets import Asset
from uad_lite.annotate.hookspecs import hookimpl
from uad_lite.annotate.registry import build_registry, plugin_manager, registry
from uad_lite.annotate.vlm import RegionRequest
from uad_lite.errors import ConfigError, WeightsError
from wire import ScriptedServer

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "ollama-plugin"


def test_builtins():
    reg = registry()
    assert {"openai", "anthropic", "gemini", "parts"} <= set(reg.names("vlm"))
    assert {"meanshift", "kmeans"} <= set(reg.names("clusterer"))
    assert {"coverage", "clip"} <= set(reg.names("view-selector"))
    assert {"metaworld", "kitchen", "robosuite", "pybullet", "libero", "object_sim", "folder"} <= set(reg.names("source"))
    with pytest.raises(ConfigError, match="no vlm plugin named 'nope'.*openai"):
        reg.get("vlm", "nope")
    with pytest.raises(ConfigError, match="bad options"):
        reg.create("clusterer", "kmeans", {"clusters": 3})


@pytest.fixture
def installed_example(tmp_path, monkeypatch):
    """The example package made importable and registered as an installed distribution would be."""
    dist = tmp_path / "uad_lite_ollama-0.1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: uad-lite-ollama\nVersion: 0.1.0\n")
    (dist / "entry_points.txt").write_text("[uad_lite.annotate]\nollama = uad_lite_ollama\n")
    monkeypatch.syspath_prepend(str(EXAMPLE))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield
    sys.modules.pop("uad_lite_ollama", None)


def test_third_party_provider_through_its_entry_point(installed_example, tmp_path):
    reg = build_registry(plugin_manager())
    assert reg.origins[("vlm", "ollama")] == "ollama"
    reply = 'ANSWER: {"spout of the kettle -- region to pour from": "Green"}'
    with ScriptedServer("ollama", [("status", 500, "model is loading"), ("answer", reply)]) as server:
        provider = reg.create("vlm", "ollama", {"base_url": server.url, "backoff": 0.01, "cache": str(tmp_path / "c")})
        img = np.zeros((16, 16, 3), np.uint8)
        asset = Asset("t/k", "kettle", "t", "CC0", "t", "k.xml")
        answer = provider.propose(RegionRequest(asset, "kettle", img, img, ["Red", "Green"]))
    assert answer == {"spout of the kettle -- region to pour from": "Green"}
    body = server.requests[-1]["json"]
    assert server.requests[-1]["path"] == "/api/chat" and body["stream"] is False
    assert len(body["messages"][1]["images"]) == 2


def test_duplicate_names_are_refused():
    class Clash:
        name = "meanshift"

    class Plugin:
        @hookimpl
        def uad_lite_clusterers(self):
            return [Clash]

    with pytest.raises(ConfigError, match="two clusterer plugins are named 'meanshift'"):
        build_registry(plugin_manager(extra=(Plugin(),), entry_points=False))


def test_a_plugin_that_breaks_its_contract_is_refused_by_name():
    class Rule:  # a part labeller without `label`
        name = "half-rule"

        def applies_to(self, category):
            return True

        def parts_for(self, category):
            return ["body"]

        def fit(self, surface, category):
            return {}

    class Plugin:
        @hookimpl
        def uad_lite_part_labellers(self):
            return [Rule]

    reg = build_registry(plugin_manager(extra=(Plugin(),), entry_points=False))
    with pytest.raises(ConfigError, match="part-labeller plugin 'half-rule' .* lacks label .*PartLabeller"):
        reg.create("part-labeller", "half-rule")


def test_coverage_selector_prefers_the_view_showing_most_regions():
    labels = [np.full((8, 8), -1), np.zeros((8, 8), int), np.arange(64).reshape(8, 8) % 3]
    assert registry().create("view-selector", "coverage").rank(None, labels, "mug")[0] == 2


def test_clip_selector_needs_local_weights(monkeypatch):
    monkeypatch.delenv("UAD_LITE_CLIP", raising=False)
    with pytest.raises(WeightsError, match="local CLIP folder"):
        registry().create("view-selector", "clip")


def test_clip_selector_with_local_weights(tmp_path):
    """A tiny random CLIP saved as a local folder: the selector loads it and ranks every view."""
    pytest.importorskip("transformers")
    from transformers import CLIPConfig, CLIPImageProcessor, CLIPModel, CLIPProcessor, CLIPTokenizer

    letters = "abcdefghijklmnopqrstuvwxyz"
    vocab = {t: i for i, t in enumerate([*letters, *(c + "</w>" for c in letters), "<|startoftext|>", "<|endoftext|>"])}
    (tmp_path / "vocab.json").write_text(json.dumps(vocab))
    (tmp_path / "merges.txt").write_text("#version: 0.2\n")
    tokenizer = CLIPTokenizer(str(tmp_path / "vocab.json"), str(tmp_path / "merges.txt"))
    words = vocab
    config = CLIPConfig(text_config={"vocab_size": len(words), "hidden_size": 16, "intermediate_size": 32,
                                     "num_hidden_layers": 1, "num_attention_heads": 2, "max_position_embeddings": 16},
                        vision_config={"hidden_size": 16, "intermediate_size": 32, "num_hidden_layers": 1,
                                       "num_attention_heads": 2, "image_size": 32, "patch_size": 16},
                        projection_dim=8)
    CLIPModel(config).save_pretrained(tmp_path)
    CLIPProcessor(CLIPImageProcessor(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32}),
                  tokenizer).save_pretrained(tmp_path)

    class Views:
        rgb = np.random.default_rng(0).integers(0, 255, (3, 40, 40, 3), dtype=np.uint8)

    selector = registry().create("view-selector", "clip", {"model": str(tmp_path)})
    order = selector.rank(Views(), [], "mug")
    assert sorted(order) == [0, 1, 2]
