"""onnxruntime sessions: execution providers by name, saved optimised graphs, remembered hashes, the lazily
made text session."""

import logging
import os
import shutil

import numpy as np
import onnxruntime as ort
import pytest

from test_cli import assert_one_line_error, run
from uad_lite.assets import COFFEE
from uad_lite.bundle import Bundle
from uad_lite.errors import BundleVerificationError, ConfigError
from uad_lite.runtime import Model
from uad_lite.sessions import CPU, PROVIDERS, create_session, resolve_providers

TEXTS = ["handle of the cup -- region to grasp and lift", "saucer"]


def test_providers_by_name(monkeypatch):
    assert resolve_providers() == resolve_providers("cpu") == resolve_providers(["CPUExecutionProvider"]) == [CPU]
    monkeypatch.setenv("UAD_LITE_PROVIDERS", "cpu")
    assert resolve_providers() == [CPU]
    missing = [name for name, full in PROVIDERS.items() if full not in ort.get_available_providers()]
    for name in missing:  # CUDA, CoreML, DirectML ... where this onnxruntime lacks them
        with pytest.raises(ConfigError, match=rf"execution provider '{name}' \({PROVIDERS[name]}\) is not in this "
                                              "onnxruntime"):
            resolve_providers(name)
    with pytest.raises(ConfigError, match="unknown execution provider 'gpu'"):
        resolve_providers("gpu")


def test_installed_providers_run_the_model(tiny_bundle):
    for name, full in PROVIDERS.items():
        if full not in ort.get_available_providers():
            continue
        model = Model(tiny_bundle, providers=name)
        assert model.providers[-1] == CPU and model._backbone.get_providers()[0] == model.providers[0]
        maps = model.maps(model.features(COFFEE), TEXTS)
        assert maps.shape[1:] == (400, 600) and np.isfinite(maps).all()


def test_cli_names_a_missing_provider_in_one_line(tiny_bundle):
    missing = next((n for n, full in PROVIDERS.items() if full not in ort.get_available_providers()), None)
    if missing is None:
        pytest.skip("every execution provider is installed")
    assert_one_line_error(run("query", COFFEE, "x", "--bundle", tiny_bundle.path, "--providers", missing),
                          f"execution provider '{missing}'")


def test_optimised_graphs_are_saved_once_and_reused(tiny_bundle, tmp_path, monkeypatch):
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path))
    first = Model(tiny_bundle)
    saved = sorted((tmp_path / "sessions").iterdir())
    assert len(saved) == 3  # backbone, head stem, head query: the text session is not made yet
    maps = first.maps(first.features(COFFEE), TEXTS)
    assert len(list((tmp_path / "sessions").iterdir())) == 4  # the text encoder's, made by the first query
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "sessions").iterdir()}
    second = Model(tiny_bundle)
    np.testing.assert_array_equal(second.maps(second.features(COFFEE), TEXTS), maps)
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "sessions").iterdir()} == stamps  # read, not rewritten
    uncached = create_session(tiny_bundle.file("head_query.onnx"), cache=False)
    stem = first.features(COFFEE).stem
    text = first.embed(TEXTS)
    np.testing.assert_array_equal(uncached.run(None, {"stem": stem, "text": text})[0],
                                  second._query.run(None, {"stem": stem, "text": text})[0])


def test_a_later_start_hashes_no_unchanged_graph_and_catches_a_changed_one(tiny_bundle, tmp_path, monkeypatch):
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path / "home"))
    shutil.copytree(tiny_bundle.path, tmp_path / "b")
    bundle = Bundle.open(tmp_path / "b")
    graphs = [n for n in bundle.manifest["files"] if n.endswith(".onnx") and "int8" not in n]
    assert not any(bundle.is_verified(n) for n in graphs)
    first = Model(bundle)
    expected = first.maps(first.features(COFFEE), TEXTS)
    assert all(bundle.is_verified(n) for n in graphs)
    reads, read = [], Bundle.read
    monkeypatch.setattr(Bundle, "read", lambda self, name: reads.append(name) or read(self, name))
    later = Model(Bundle.open(tmp_path / "b"))
    np.testing.assert_array_equal(later.maps(later.features(COFFEE), TEXTS), expected)
    assert sorted(reads) == sorted([bundle.manifest["backbone"]["pos_embed"],
                                    bundle.manifest["text_encoder"]["tokenizer"]])  # the graphs are not read
    query = tmp_path / "b" / bundle.manifest["head"]["query"]
    before = query.stat()
    data = bytearray(query.read_bytes())
    data[len(data) // 2] ^= 0xFF
    query.write_bytes(bytes(data))
    os.utime(query, ns=(before.st_atime_ns, before.st_mtime_ns))  # same size and modification time
    assert not bundle.is_verified(query.name)
    with pytest.raises(BundleVerificationError, match=f"{query.name} does not match its size and sha256"):
        Model(Bundle.open(tmp_path / "b"))


def test_a_damaged_saved_graph_is_replaced(tiny_bundle, tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path))
    reference = Model(tiny_bundle)
    expected = reference.maps(reference.features(COFFEE), TEXTS)
    for path in (tmp_path / "sessions").iterdir():
        path.write_bytes(path.read_bytes()[:100])
    with caplog.at_level(logging.WARNING, logger="uad_lite"):
        again = Model(tiny_bundle)
        np.testing.assert_array_equal(again.maps(again.features(COFFEE), TEXTS), expected)
    assert caplog.text.count("ignoring the damaged optimised graph") == 4


def test_an_unwritable_cache_still_gives_sessions(tiny_bundle, tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("UAD_LITE_HOME", str(blocker))
    model = Model(tiny_bundle)
    assert model.maps(model.features(COFFEE), TEXTS).shape[0] == 2
