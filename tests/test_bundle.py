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
def bundle_copy(tiny_torch_bundle, tmp_path):
    folder = tmp_path / "copy"
    shutil.copytree(tiny_torch_bundle.path, folder)
    return folder


def test_manifest_lists_every_file_with_its_hash(tiny_torch_bundle):
    m = tiny_torch_bundle.manifest
    on_disk = {p.name for p in tiny_torch_bundle.path.iterdir()} - {"manifest.json"}
    assert set(m["files"]) == on_disk == {"backbone.onnx", "backbone.int8.onnx", "pos_embed.npy", "head_stem.onnx",
                                          "head_query.onnx", "text_encoder.onnx", "tokenizer.json"}
    for name, meta in m["files"].items():
        assert meta["sha256"] == sha256_file(tiny_torch_bundle.path / name)
    assert m["format"] == "uad-lite-bundle" and m["format_version"] == 1
    assert m["backbone"]["provenance"]["source"] == "random" and "licences" in m
    assert m["preprocess"]["max_side"] == 224
    assert m["parity"]["max_abs_map"] <= 1e-4 and m["parity"]["images"] == ["coffee.png", "chelsea.png"]
    assert 0 < m["parity"]["max_abs_map_int8"] < 0.2  # measured, recorded, not held to the tolerance
    tiny_torch_bundle.verify()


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


def test_the_default_bundle_lives_in_the_xdg_cache_and_its_absence_says_how_to_get_it(tmp_path, monkeypatch):
    from uad_lite.bundle import default_bundle_path, home

    for name in ("UAD_LITE_HOME", "UAD_LITE_BUNDLE"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert home() == tmp_path / "xdg" / "uad-lite"
    assert default_bundle_path() == tmp_path / "xdg" / "uad-lite" / "bundles" / "uad-dinov2s-minilm"
    with pytest.raises(BundleError) as e:
        Bundle.open()
    message = str(e.value)
    assert "\n" not in message and str(tmp_path / "xdg") in message
    assert "`uad-lite bundle build` (no torch needed)" in message and "`uad-lite bundle pull hf://" in message


def test_bundle_maps_match_torch_on_real_images(tiny_torch_bundle, tiny_torch_model):
    """Parity, end to end through the public API: ONNX runtime maps vs the torch model's predict."""
    import uad_lite

    model = uad_lite.load(tiny_torch_bundle.path)
    texts = ["handle of the cup -- region to grasp and lift", "head of the cat -- region to pet", "saucer"]
    for image in EXAMPLES:
        maps = uad_lite.Affordance(image, model=model).query(texts)
        for m, text in zip(maps, texts):
            np.testing.assert_allclose(m.array, tiny_torch_model.predict(image, text), atol=1e-4, rtol=0)


def test_export_refuses_to_overwrite_and_replaces_atomically(tiny_torch_model, tiny_torch_bundle, tmp_path):
    from uad_lite.export.bundle import ExportError, export_bundle

    out = tmp_path / "b"
    shutil.copytree(tiny_torch_bundle.path, out)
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


# -- untrusted bundles: confined, hashed at load, typed errors -----------------------------------------

def rewrite(folder, edit):
    """Apply `edit` to the manifest (a dict) and write it back."""
    manifest = json.loads((folder / "manifest.json").read_text())
    edit(manifest)
    (folder / "manifest.json").write_text(json.dumps(manifest))


def rehash(folder):
    """Make the manifest agree with the files as they are now (a consistent bundle, but a wrong one)."""
    def edit(m):
        for name in m["files"]:
            m["files"][name] = {"bytes": (folder / name).stat().st_size, "sha256": sha256_file(folder / name)}
    rewrite(folder, edit)


def flip_byte(path, offset):
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("name", ["../outside.onnx", "../../outside.onnx", "/tmp/outside.onnx", "sub/../x"])
def test_manifest_names_outside_the_folder_are_refused(bundle_copy, name):
    def edit(m):
        m["files"][name] = m["files"].pop("head_query.onnx")
        m["head"]["query"] = name
    rewrite(bundle_copy, edit)
    with pytest.raises(BundleError, match="outside its folder"):
        Bundle.open(bundle_copy)


def test_a_link_out_of_the_folder_is_refused_even_with_the_right_hash(bundle_copy, tmp_path):
    outside = tmp_path / "elsewhere.json"
    shutil.copy(bundle_copy / "tokenizer.json", outside)      # same bytes: the hash alone would pass
    (bundle_copy / "tokenizer.json").unlink()
    (bundle_copy / "tokenizer.json").symlink_to(outside)
    with pytest.raises(BundleError, match="tokenizer.json is a link to a file outside the bundle"):
        Bundle.open(bundle_copy)
    inside = bundle_copy / "tokenizer.json"                     # a link that stays inside is a file like any other
    inside.unlink()
    shutil.copy(outside, bundle_copy / "tok.real")
    inside.symlink_to("tok.real")
    Bundle.open(bundle_copy).verify()


def test_a_flipped_byte_fails_at_load_not_with_a_wrong_map(bundle_copy):
    import uad_lite

    flip_byte(bundle_copy / "backbone.onnx", (bundle_copy / "backbone.onnx").stat().st_size // 2)
    Bundle.open(bundle_copy)                                     # sizes match: opening alone cannot tell
    with pytest.raises(BundleVerificationError, match="backbone.onnx does not match its size and sha256"):
        uad_lite.load(bundle_copy)
    assert uad_lite.load(bundle_copy, precision="int8").precision == "int8"  # the files it loads are intact


def test_only_the_files_a_model_loads_are_hashed_and_each_once(tiny_torch_bundle, monkeypatch, tmp_path):
    from uad_lite.runtime import Model

    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path))  # a first start: no hashes remembered yet
    hashed = []
    read = Bundle.read
    monkeypatch.setattr(Bundle, "read", lambda self, name: hashed.append(name) or read(self, name))
    Model(Bundle.open(tiny_torch_bundle.path)).text_encoder
    assert sorted(hashed) == ["backbone.onnx", "head_query.onnx", "head_stem.onnx", "pos_embed.npy",
                              "text_encoder.onnx", "tokenizer.json"]


def _swap_roles(m):
    m["head"]["stem"], m["head"]["query"] = m["head"]["query"], m["head"]["stem"]


@pytest.mark.parametrize("edit, message", [
    (lambda m: m.update(files=list(m["files"])), "files must be a table"),
    (lambda m: m["files"]["head_stem.onnx"].pop("bytes"), "must give its size"),
    (lambda m: m["files"]["head_stem.onnx"].update(sha256="abc"), "must give its size"),
    (lambda m: m["preprocess"].update(max_side="448"), "max_side must be an integer or None, got '448'"),
    (lambda m: m["preprocess"].update(upsample=[2]), "upsample must be a number"),
    (lambda m: m["preprocess"].update(crop=True), "unknown preprocessing setting.*'crop'"),
    (lambda m: m["preprocess"].update(std=[0, 1, 1]), "std must lie in"),
    (lambda m: m.update(format_version="1"), "format_version must be an integer, got '1'"),
    (lambda m: m.update(head=["head_stem.onnx"]), "head must be a table"),
    (lambda m: m["head"].update(query="missing.onnx"), "head.query names 'missing.onnx', which is not among"),
    (lambda m: m["head"].update(query=["x"]), r"head.query names \['x'\]"),
    (lambda m: m["backbone"].update(pos_interpolation="nearest"), "pos_interpolation must be one of"),
    (lambda m: m["text_encoder"].update(kind="word2vec"), "unknown text encoder kind 'word2vec'"),
    (lambda m: m["text_encoder"].update(dim="384"), "dim and max_length must be positive integers"),
    (lambda m: m["preprocess"].update(std=[1e-320] * 3), "std must lie in"),
    (lambda m: m["preprocess"].update(mean=[1e300] * 3), "mean must lie in"),
    (lambda m: m["preprocess"].update(upsample=1e-300), "upsample must lie in"),
    (lambda m: m["text_encoder"].update(base_url="http://127.0.0.1:9/v1"), "'base_url' that a onnx text encoder"),
    (lambda m: m.update(text_encoder={"kind": "openai", "model": "m", "dim": 8, "base_url": "http://h/v1"}),
     "'base_url' that a openai text encoder does not take"),
    (lambda m: m.update(text_encoder={"kind": "openai", "model": "m", "dim": 8, "api_key": "sk-x"}), "'api_key'"),
    (lambda m: m.update(text_encoder={"kind": "openai", "model": 3, "dim": 8}), "openai text encoder needs model"),
])
def test_odd_manifests_are_bundle_errors(bundle_copy, edit, message):
    rewrite(bundle_copy, edit)
    with pytest.raises(BundleError, match=message):
        Bundle.open(bundle_copy)


@pytest.mark.parametrize("damage, message", [
    (lambda f: rewrite(f, _swap_roles), "head_query.onnx takes .* the stem graph takes"),
    (lambda f: flip_byte(f / "head_stem.onnx", 0), "head_stem.onnx is not an ONNX graph"),
    (lambda f: (f / "tokenizer.json").write_text('{"model": 42}'), "tokenizer.json is not a tokenizer"),
    (lambda f: (f / "tokenizer.json").write_bytes(b"\xff\xfe garbage"), "tokenizer.json is not a tokenizer"),
    (lambda f: (f / "pos_embed.npy").write_bytes(b"\x93NUMPY garbage"), "pos_embed.npy is not a numpy table"),
    (lambda f: np.save(f / "pos_embed.npy", np.zeros((3, 4))), "pos_embed.npy is not a 1 x .1 . S.S. x channels"),
    (lambda f: np.save(f / "pos_embed.npy", np.zeros((1, 1, 384), np.float32)), "is not a 1 x .1 . S.S. x channels"),
    (lambda f: np.save(f / "pos_embed.npy", np.zeros((1, 5, 7), np.float32)), "has 7 channels, the backbone takes"),
    (lambda f: _table_with(f, np.nan), "pos_embed.npy holds NaN"),
    (lambda f: _huge_npy_header(f / "pos_embed.npy"), "pos_embed.npy is not a numpy table: its header says"),
    (lambda f: _stem_graph(f, input_type="int64"), "head_stem.onnx takes .* the stem graph takes"),
    (lambda f: _stem_graph(f, outputs=2), "head_stem.onnx takes .* gives 2 output"),
])
def test_damaged_files_with_a_matching_manifest_are_bundle_errors(bundle_copy, damage, message):
    """Files hashed into the manifest as they are (a bundle built wrong, not damaged on the way): still
    a BundleError, never onnxruntime's or tokenizers' own exceptions."""
    from uad_lite.runtime import Model

    damage(bundle_copy)
    rehash(bundle_copy)
    with pytest.raises(BundleError, match=message):
        Model(Bundle.open(bundle_copy)).text_encoder  # made on first use



def _table_with(folder, value):
    table = np.load(folder / "pos_embed.npy")
    table[0, 1, 0] = value
    np.save(folder / "pos_embed.npy", table)


def _huge_npy_header(path):
    """A .npy file whose header claims 14 TiB of float32 (it holds 16 bytes)."""
    header = "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1985, 1990000000), }"
    header += " " * (-(10 + len(header) + 1) % 64) + "\n"
    path.write_bytes(b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode() + bytes(16))


def _stem_graph(folder, input_type="float", outputs=1):
    """Replace the stem by a graph with an input of `input_type` and `outputs` outputs."""
    import onnx
    from onnx import TensorProto, helper

    elem = {"float": TensorProto.FLOAT, "int64": TensorProto.INT64}[input_type]
    names = [f"out{i}" for i in range(outputs)]
    graph = helper.make_graph([helper.make_node("Identity", ["features"], [n]) for n in names], "stem",
                              [helper.make_tensor_value_info("features", elem, None)],
                              [helper.make_tensor_value_info(n, elem, None) for n in names])
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), str(folder / "head_stem.onnx"))


def test_a_graph_that_reads_a_file_outside_the_bundle_is_refused(bundle_copy, tmp_path, monkeypatch):
    """An initializer stored as "external data" at .ssh/id_fake: onnxruntime would read it from the working
    folder. Hashes all match; the load and `bundle verify` still refuse it, and the file is never opened."""
    import onnx

    from uad_lite.runtime import Model
    from test_cli import run

    work = tmp_path / "work"
    (work / ".ssh").mkdir(parents=True)
    model = onnx.load(str(bundle_copy / "head_stem.onnx"))
    tensor = model.graph.initializer[0]
    raw = onnx.numpy_helper.to_array(tensor).tobytes()
    (work / ".ssh" / "id_fake").write_bytes(raw)
    tensor.ClearField("raw_data")
    tensor.ClearField("float_data")
    tensor.data_location = onnx.TensorProto.EXTERNAL
    tensor.external_data.add(key="location", value=".ssh/id_fake")
    (bundle_copy / "head_stem.onnx").write_bytes(model.SerializeToString())
    rehash(bundle_copy)
    monkeypatch.chdir(work)
    with pytest.raises(BundleVerificationError, match="head_stem.onnx keeps tensors in files outside itself"):
        Model(Bundle.open(bundle_copy))
    with pytest.raises(BundleVerificationError, match="outside itself"):
        Bundle.open(bundle_copy).verify()
    done = run("bundle", "verify", bundle_copy)
    assert done.returncode == 2 and "outside itself" in done.stderr and not done.stdout


def test_a_rebuild_onto_something_that_is_not_a_bundle_leaves_it_alone(tmp_path):
    from uad_lite.bundle import replace_folder

    out = tmp_path / "precious"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    with pytest.raises(BundleError, match="is not a bundle: not replacing it"):
        with replace_folder(out) as tmp:
            (tmp / "manifest.json").write_text("{}")
    assert (out / "thesis.tex").read_text() == "years of work" and sorted(p.name for p in tmp_path.iterdir()) == ["precious"]
    (tmp_path / "file").write_text("a file")
    with pytest.raises(BundleError, match="is not a bundle"):
        with replace_folder(tmp_path / "file"):
            pass
    assert (tmp_path / "file").read_text() == "a file"


def test_a_replaced_bundle_is_swapped_in_one_step_and_dead_writers_leftovers_go(tmp_path):
    """What killed writers leave (.NAME.partial-PID, .NAME.old-PID of a process that no longer runs) is
    removed by the next write; an old bundle whose writer died between two renames is put back first."""
    import subprocess
    import sys

    from uad_lite.bundle import replace_folder

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    out = tmp_path / "b"
    (tmp_path / f".b.partial-{dead}").mkdir()
    (tmp_path / f".b.partial-{dead}" / "backbone.onnx").write_bytes(bytes(1000))
    old = tmp_path / f".b.old-{dead}"
    old.mkdir()
    (old / "manifest.json").write_text('{"v": 1}')
    with replace_folder(out) as tmp:
        assert (out / "manifest.json").read_text() == '{"v": 1}'  # the old bundle is back before anything else
        (tmp / "manifest.json").write_text('{"v": 2}')
    assert (out / "manifest.json").read_text() == '{"v": 2}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]
