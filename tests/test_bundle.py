"""Bundles: the manifest, verification of every file, and the export's parity with torch."""

import json
import shutil

import numpy as np
import pytest

from uad_lite import Bundle
from uad_lite.assets import EXAMPLES
from uad_lite.bundle import sha256_file
from uad_lite.errors import BundleError, BundleVerificationError


@pytest.fixture
def bundle_copy(tiny_bundle, tmp_path):
    folder = tmp_path / "copy"
    shutil.copytree(tiny_bundle.path, folder)
    return folder


def test_manifest_lists_every_file_with_its_hash(tiny_bundle):
    m = tiny_bundle.manifest
    on_disk = {p.name for p in tiny_bundle.path.iterdir()} - {"manifest.json"}
    assert set(m["files"]) == on_disk == {"backbone.onnx", "backbone.int8.onnx", "pos_embed.npy", "head_stem.onnx",
                                          "head_query.onnx", "text_encoder.onnx", "tokenizer.json"}
    for name, meta in m["files"].items():
        assert meta["sha256"] == sha256_file(tiny_bundle.path / name)
    assert m["format"] == "uad-lite-bundle" and m["format_version"] == 1
    assert m["backbone"]["provenance"]["source"] == "random" and "licences" in m
    assert m["preprocess"]["max_side"] == 224
    assert m["parity"]["max_abs_map"] <= 1e-4 and m["parity"]["images"] == ["coffee.png", "chelsea.png"]
    assert 0 < m["parity"]["max_abs_map_int8"] < 0.2  # measured, recorded, not held to the tolerance
    tiny_bundle.verify()


def test_verify_detects_an_altered_file(bundle_copy):
    path = bundle_copy / "head_query.onnx"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF  # same size, one byte flipped
    path.write_bytes(bytes(data))
    Bundle.open(bundle_copy)  # sizes still match: opening is cheap and does not hash
    with pytest.raises(BundleVerificationError, match="head_query.onnx sha256 does not match"):
        Bundle.open(bundle_copy).verify()


def test_truncated_and_missing_files_fail_at_open(bundle_copy):
    path = bundle_copy / "backbone.onnx"
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(BundleVerificationError, match="backbone.onnx has 1000 bytes.*truncated"):
        Bundle.open(bundle_copy)
    path.unlink()
    with pytest.raises(BundleVerificationError, match="backbone.onnx is missing"):
        Bundle.open(bundle_copy)


@pytest.mark.parametrize("edit, message", [
    (lambda m: m.update(format="something-else"), "not a uad-lite-bundle manifest"),
    (lambda m: m.update(format_version=99), "format version 99 is not supported"),
    (lambda m: m.pop("head"), "lacks head"),
])
def test_bad_manifests(bundle_copy, edit, message):
    manifest = json.loads((bundle_copy / "manifest.json").read_text())
    edit(manifest)
    (bundle_copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(BundleError, match=message):
        Bundle.open(bundle_copy)


def test_missing_bundles(tmp_path, monkeypatch):
    with pytest.raises(BundleError, match="no bundle at"):
        Bundle.open(tmp_path / "nothing")
    with pytest.raises(BundleError, match="manifest.json is missing"):
        Bundle.open(tmp_path)
    (tmp_path / "manifest.json").write_text("{ not json")
    with pytest.raises(BundleError, match="unreadable"):
        Bundle.open(tmp_path)
    monkeypatch.setenv("UAD_LITE_BUNDLE", str(tmp_path / "absent"))
    with pytest.raises(BundleError, match="uad-lite bundle build"):
        Bundle.open()


def test_bundle_maps_match_torch_on_real_images(tiny_bundle, tiny_torch_model):
    """Parity, end to end through the public API: ONNX runtime maps vs the torch model's predict."""
    import uad_lite

    model = uad_lite.load(tiny_bundle.path)
    texts = ["handle of the cup -- region to grasp and lift", "head of the cat -- region to pet", "saucer"]
    for image in EXAMPLES:
        maps = uad_lite.Affordance(image, model=model).query(texts)
        for m, text in zip(maps, texts):
            np.testing.assert_allclose(m.array, tiny_torch_model.predict(image, text), atol=1e-4, rtol=0)


def test_export_refuses_to_overwrite_and_replaces_atomically(tiny_torch_model, tiny_bundle, tmp_path):
    from uad_lite.export.bundle import ExportError, export_bundle

    out = tmp_path / "b"
    shutil.copytree(tiny_bundle.path, out)
    with pytest.raises(ExportError, match="exists"):
        export_bundle(tiny_torch_model, out)
    before = json.loads((out / "manifest.json").read_text())["created"]
    export_bundle(tiny_torch_model, out, force=True, meta={"summary": "again"})
    after = Bundle.open(out)
    after.verify()
    assert after.manifest["head"]["provenance"] == {"summary": "again"} and after.manifest["created"] >= before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]  # no partial or old folders left behind


def test_export_rejects_a_bundle_that_does_not_match(tiny_torch_model, tmp_path):
    from uad_lite.export.bundle import ExportError, export_bundle

    with pytest.raises(ExportError, match="differ from the torch model"):
        export_bundle(tiny_torch_model, tmp_path / "b", tolerance=0.0, parity_images=EXAMPLES[:1])
    assert list(tmp_path.iterdir()) == []
