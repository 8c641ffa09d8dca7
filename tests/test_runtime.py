"""The public runtime API: Affordance(img).query(text) on a tiny bundle."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from PIL import Image

import uad_lite
from uad_lite.assets import COFFEE
from uad_lite.errors import ConfigError, ImageError, InstructionError


@pytest.fixture
def model(tiny_bundle):
    return uad_lite.load(tiny_bundle.path)


def test_query_returns_a_map_at_input_resolution(model):
    a = uad_lite.Affordance(COFFEE, model=model)
    m = a.query("handle of the cup -- region to grasp and lift")
    assert m.array.dtype == np.float32 and m.array.shape == (400, 600)
    assert 0.0 <= m.array.min() <= m.array.max() <= 1.0
    x, y = m.peak()
    assert m.array[y, x] == m.array.max()
    assert m.mask(0.5).dtype == bool and m.mask(0.5).sum() == (m.array >= 0.5).sum()
    overlay = m.overlay()
    assert isinstance(overlay, Image.Image) and overlay.size == (600, 400) and overlay.mode == "RGB"


def test_session_providers_are_what_onnxruntime_runs_on(model):
    assert model.session_providers == ["CPUExecutionProvider"] and model.providers == ["CPUExecutionProvider"]


def test_overlay_draws_the_values_as_they_are_unless_asked_to_rescale():
    from uad_lite.maps import AffordanceMap, heat_overlay

    image = np.full((40, 200, 3), 128, np.uint8)
    values = np.zeros((40, 200), np.float32)
    values[30, 150] = 0.2
    m = AffordanceMap(values, image, "x")
    np.testing.assert_array_equal(np.asarray(m.overlay()), np.asarray(heat_overlay(image, values)))
    rescaled = np.asarray(m.overlay(normalize=True))
    # below the caption ("rescaled: max 0.200 shown as 1" in the top-left corner) it is the map over its maximum
    np.testing.assert_array_equal(rescaled[20:], np.asarray(heat_overlay(image, values / 0.2))[20:])
    assert np.abs(rescaled[30, 150].astype(int) - 128).max() > np.abs(np.asarray(m.overlay())[30, 150].astype(int) - 128).max()
    blank = AffordanceMap(np.zeros((40, 200), np.float32), image, "x")
    for normalize in (False, True):
        np.testing.assert_array_equal(np.asarray(blank.overlay(normalize=normalize)), image)  # nothing to draw


def test_list_in_list_out_and_same_maps_as_single_queries(model):
    a = model.affordance(COFFEE)
    texts = ["rim of the cup -- region to drink from", "handle of the cup -- region to grasp"]
    maps = a.query(texts)
    assert isinstance(maps, list) and [m.instruction for m in maps] == texts
    for m, t in zip(maps, texts):
        np.testing.assert_allclose(m.array, a.query(t).array, atol=1e-6)
    assert not np.allclose(maps[0].array, maps[1].array)  # the instruction changes the map


def test_backbone_runs_once_per_image_and_text_once_per_string(model, monkeypatch):
    calls = {"backbone": 0, "texts": []}
    backbone_run, encode = model._backbone.run, model.text_encoder.encode

    def counting_run(*args, **kwargs):
        calls["backbone"] += 1
        return backbone_run(*args, **kwargs)

    def counting_encode(texts):
        calls["texts"].extend(texts)
        return encode(texts)

    monkeypatch.setattr(model._backbone, "run", counting_run)
    monkeypatch.setattr(model.text_encoder, "encode", counting_encode)
    a = model.affordance(np.zeros((20, 30, 3), np.uint8))
    for _ in range(3):
        a.query(["a never seen instruction", "another new one"])
    a.query("a never seen instruction")
    assert calls["backbone"] == 1
    assert calls["texts"] == ["a never seen instruction", "another new one"]


def test_inputs_path_pil_array_agree(model):
    rgb = np.asarray(Image.open(COFFEE).convert("RGB"))
    arrays = [model.affordance(src).query("spoon").array for src in (COFFEE, str(COFFEE), Image.open(COFFEE), rgb)]
    for arr in arrays[1:]:
        np.testing.assert_array_equal(arr, arrays[0])


def test_save_writes_the_overlay(model, tmp_path):
    m = model.affordance(COFFEE).query("saucer")
    m.save(tmp_path / "o.png")
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "o.png")), np.asarray(m.overlay()))
    m.save(tmp_path / "o.JPEG")
    assert Image.open(tmp_path / "o.JPEG").format == "JPEG"
    with pytest.raises(ConfigError, match="cannot write an overlay as .gif2"):
        m.save(tmp_path / "o.gif2")
    with pytest.raises(ConfigError, match="cannot write the overlay to"):
        m.save(tmp_path / "missing" / "o.png")


def test_banded_overlay_equals_the_whole_image_formula(monkeypatch):
    from uad_lite import maps

    rng = np.random.default_rng(1)
    image = rng.integers(0, 255, (37, 23, 3), np.uint8)
    values = rng.random((37, 23), dtype=np.float32)
    whole = np.asarray(maps.heat_overlay(image, values, 0.6, vmax=0.8))
    monkeypatch.setattr(maps, "BAND_PIXELS", 50)         # bands of two rows
    np.testing.assert_array_equal(np.asarray(maps.heat_overlay(image, values, 0.6, vmax=0.8)), whole)
    v = np.clip(values / 0.8, 0, 1)
    weight = (0.6 * v)[..., None]
    expected = image * (1 - weight) + maps.JET[(v * 255).astype(np.uint8)] * weight
    np.testing.assert_array_equal(whole, (expected.astype(np.float32) + 0.5).astype(np.uint8))


@pytest.mark.parametrize("bad", ["", "  ", None, 7, [], ["ok", ""], ["ok", 3], ("tuple", None), b"handle",
                                 "\udcff\udcfe handle", ["ok", "lone \ud800 surrogate"], "grasp " * 100])
def test_bad_instructions(model, bad):
    a = model.affordance(np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(InstructionError):
        a.query(bad)


def test_bad_images(model, tmp_path):
    with pytest.raises(ImageError):
        model.affordance(tmp_path / "nope.png")
    with pytest.raises(ImageError):
        model.affordance(np.zeros((8, 8), np.float64) + 3)


def test_huge_image_is_capped(model):
    feats = model.features(np.zeros((3000, 4000, 3), np.uint8))
    assert feats.grid == (12, 16)  # the tiny bundle caps the longest side at 224 px
    assert model.maps(feats, ["x"]).shape == (1, 3000, 4000)


def test_max_side_is_configurable(tiny_bundle):
    small = uad_lite.load(tiny_bundle.path, max_side=112)
    assert small.features(np.zeros((480, 640, 3), np.uint8)).grid == (6, 8)
    assert uad_lite.load(tiny_bundle.path).preprocess.max_side == 224
    with pytest.raises(ConfigError):
        uad_lite.load(tiny_bundle.path, max_side=5)


def test_load_shares_one_model_per_bundle(tiny_bundle):
    assert uad_lite.load(tiny_bundle.path) is uad_lite.load(tiny_bundle.path)
    assert uad_lite.load(tiny_bundle.path, num_threads=1).num_threads == 1


def test_int8_precision(tiny_bundle, tmp_path, monkeypatch):
    exact = uad_lite.load(tiny_bundle.path).affordance(COFFEE).query("handle").array
    fast_model = uad_lite.load(tiny_bundle.path, precision="int8")
    assert fast_model.precision == "int8" and fast_model is not uad_lite.load(tiny_bundle.path)
    fast = fast_model.affordance(COFFEE).query("handle").array
    assert 0 < np.abs(fast - exact).max() < 0.2
    monkeypatch.setenv("UAD_LITE_PRECISION", "int8")
    assert uad_lite.load(tiny_bundle.path) is fast_model
    with pytest.raises(ConfigError, match="precision must be"):
        uad_lite.load(tiny_bundle.path, precision="fp16")
    import json
    import shutil

    folder = tmp_path / "no-int8"
    shutil.copytree(tiny_bundle.path, folder)
    manifest = json.loads((folder / "manifest.json").read_text())
    del manifest["backbone"]["int8_file"], manifest["files"]["backbone.int8.onnx"]
    (folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ConfigError, match="no int8 backbone"):
        uad_lite.load(folder, precision="int8")


def test_default_model_comes_from_the_environment(tiny_bundle, monkeypatch):
    monkeypatch.setenv("UAD_LITE_BUNDLE", str(tiny_bundle.path))
    assert uad_lite.Affordance(COFFEE).model is uad_lite.load(tiny_bundle.path)


def test_thread_setting(monkeypatch):
    from uad_lite.sessions import default_num_threads

    monkeypatch.setenv("UAD_LITE_NUM_THREADS", "3")
    assert default_num_threads() == 3
    for bad in ("zero", "0", "100000"):
        monkeypatch.setenv("UAD_LITE_NUM_THREADS", bad)
        with pytest.raises(ConfigError):
            default_num_threads()


@pytest.mark.parametrize("bad", [0, -1, 2.5, "2", True, 100_000])
def test_thread_counts_are_integers_from_one_to_four_per_cpu(tiny_bundle, bad):
    from uad_lite.sessions import THREADS_PER_CPU, available_cpus

    with pytest.raises(ConfigError, match="num_threads must be"):
        uad_lite.load(tiny_bundle.path, num_threads=bad)
    assert uad_lite.load(tiny_bundle.path, num_threads=THREADS_PER_CPU * available_cpus()).num_threads > 0


def test_more_distinct_instructions_than_the_text_cache_holds(tiny_bundle, monkeypatch):
    """One query with more strings than the LRU keeps: each is encoded once, nothing is evicted early."""
    from uad_lite import runtime

    monkeypatch.setattr(runtime, "TEXT_CACHE_SIZE", 8)
    monkeypatch.setattr(runtime, "TEXT_BATCH", 3)
    model = runtime.Model(uad_lite.Bundle.open(tiny_bundle.path))
    a = model.affordance(COFFEE)
    texts = [f"part number {i} -- region to grasp" for i in range(20)]
    maps = a.query(texts + texts[:2])
    assert len(maps) == 22 and len(model._text_cache) == 8
    for i in (0, 7, 19):
        np.testing.assert_allclose(maps[i].array, a.query(texts[i]).array, atol=1e-6)
    np.testing.assert_array_equal(maps[20].array, maps[0].array)


def test_position_tables_are_kept_for_a_bounded_number_of_grids(tiny_bundle, monkeypatch):
    from uad_lite import runtime

    monkeypatch.setattr(runtime, "POSITION_CACHE_SIZE", 3)
    model = runtime.Model(uad_lite.Bundle.open(tiny_bundle.path))
    first = model.features(np.zeros((50, 50, 3), np.uint8)).features
    for side in range(60, 200, 20):       # seven more grid sizes
        model.features(np.zeros((side, side + 10, 3), np.uint8))
    assert len(model._pos_cache) == 3
    np.testing.assert_array_equal(model.features(np.zeros((50, 50, 3), np.uint8)).features, first)


def test_a_huge_map_and_its_png_need_no_full_size_temporaries(model, tmp_path):
    """The map is upsampled and the overlay blended and written a band of rows at a time: beside the map
    itself (48 MB at this size), numpy's allocations stay a fraction of one full-size copy (measured: 3 and
    12 MB; whole-image arithmetic took several times the map's size)."""
    import tracemalloc

    from uad_lite.maps import AffordanceMap

    image = np.random.default_rng(0).integers(0, 255, (3000, 4000, 3), np.uint8)
    feats = model.features(image)
    tracemalloc.start()
    maps = model.maps(feats, ["handle of the cup -- region to grasp"])
    _, peak_maps = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    before, _ = tracemalloc.get_traced_memory()
    AffordanceMap(maps[0], image, "h").save(tmp_path / "o.png")
    _, peak_save = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak_maps < 1.25 * maps.nbytes and peak_save - before < 0.5 * maps.nbytes
    written = np.asarray(Image.open(tmp_path / "o.png"))
    np.testing.assert_array_equal(written, np.asarray(AffordanceMap(maps[0], image, "h").overlay()))


def test_runtime_never_imports_torch(tiny_bundle):
    script = textwrap.dedent(f"""
        import sys
        import uad_lite
        from uad_lite.assets import COFFEE
        m = uad_lite.Affordance(COFFEE, model=uad_lite.load({str(tiny_bundle.path)!r})).query("handle")
        m.overlay(); m.peak(); m.mask()
        heavy = [name for name in ("torch", "transformers", "onnx", "cv2") if name in sys.modules]
        assert not heavy, heavy
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_load_opens_a_bundle_once_shares_its_graphs_across_max_side_and_can_let_them_go(tiny_bundle, tmp_path,
                                                                                       monkeypatch):
    """1000 calls open the bundle (and parse its manifest) once; six `max_side` values share one set of
    graphs; the cache is bounded; close() lets the graphs go and the next load opens the bundle again."""
    import shutil

    from uad_lite import runtime
    from uad_lite.bundle import Bundle

    folders = []
    for i in range(runtime.MODEL_CACHE_SIZE + 1):
        folders.append(tmp_path / f"b{i}")
        shutil.copytree(tiny_bundle.path, folders[-1])
    opened = []
    real_open = Bundle.open.__func__
    monkeypatch.setattr(Bundle, "open", classmethod(lambda cls, *a, **k: opened.append(a) or real_open(cls, *a, **k)))
    model = uad_lite.load(folders[0], num_threads=1)
    for _ in range(1000):
        assert uad_lite.load(folders[0], num_threads=1) is model
    assert len(opened) == 1
    views = [uad_lite.load(folders[0], num_threads=1, max_side=side) for side in (112, 140, 168, 196, 252, 280)]
    assert len(opened) == 1 and all(v._backbone is model._backbone for v in views)
    assert [v.preprocess.max_side for v in views] == [112, 140, 168, 196, 252, 280]
    assert uad_lite.load(folders[0], num_threads=1, max_side=140) is views[1]
    assert views[1].affordance(COFFEE).features.grid != model.affordance(COFFEE).features.grid

    for folder in folders[1:]:
        uad_lite.load(folder, num_threads=1)
    assert len(runtime._MODELS) <= runtime.MODEL_CACHE_SIZE
    with uad_lite.load(folders[1], num_threads=1) as second:
        second.affordance(COFFEE)
    with pytest.raises(ConfigError, match="was closed"):
        second.affordance(COFFEE)
    assert uad_lite.load(folders[1], num_threads=1) is not second
    last = uad_lite.load(folders[-1], num_threads=1, max_side=112)
    runtime.clear_cache()
    assert len(runtime._MODELS) == 0
    with pytest.raises(ConfigError, match="was closed"):
        last.affordance(COFFEE)
    assert views[0].affordance(COFFEE).query("handle").shape == (400, 600)  # let go by the cache, not closed
