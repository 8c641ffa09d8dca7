"""Property-based fuzzing of what reads untrusted input: the image loader, the bundle manifest reader and
the VLM answer parser. Each either returns a well-formed value or raises its typed error, never anything
else. Bounded and derandomized: the same few hundred examples every run, a few seconds in all."""

import io
import json
import shutil
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from PIL import Image

from uad_lite import Bundle
from uad_lite.annotate.vlm import MAX_INSTRUCTION_CHARS, MAX_INSTRUCTIONS, AnswerError, parse_answer
from uad_lite.errors import BundleError, ImageError
from uad_lite.image import load_image

FUZZ = settings(max_examples=120, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])


def _encoded(fmt: str) -> bytes:
    rgb = np.random.default_rng(0).integers(0, 256, (12, 9, 3), dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format=fmt)
    return buf.getvalue()


SEEDS = [_encoded(fmt) for fmt in ("PNG", "JPEG", "GIF", "BMP", "TIFF", "WEBP")]


def check_rgb(out):
    assert out.dtype == np.uint8 and out.ndim == 3 and out.shape[2] == 3 and out.flags["C_CONTIGUOUS"]


@st.composite
def damaged_files(draw):
    """A real encoded image with bytes flipped, cut off or inserted."""
    data = bytearray(draw(st.sampled_from(SEEDS)))
    for _ in range(draw(st.integers(1, 8))):
        data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    cut = draw(st.integers(1, len(data)))
    return bytes(data[:cut]) + draw(st.binary(max_size=16))


@pytest.fixture(scope="module")
def image_path(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz-images") / "x.img"


@FUZZ
@given(data=st.one_of(damaged_files(), st.binary(max_size=256)))
def test_image_files(image_path, data):
    """Damaged files load or raise ImageError, and print nothing (no Pillow warning reaches the CLI)."""
    image_path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            check_rgb(load_image(image_path))
        except ImageError:
            pass


ARRAYS = hnp.arrays(
    dtype=st.sampled_from([np.uint8, np.uint16, np.float16, np.float32, np.float64, np.int32, np.bool_]),
    shape=hnp.array_shapes(min_dims=1, max_dims=4, min_side=0, max_side=6))


@FUZZ
@given(array=ARRAYS)
def test_image_arrays(array):
    try:
        out = load_image(array)
    except ImageError:
        return
    check_rgb(out)
    assert out.shape[:2] == array.shape[:2]


JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=12),
                    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3),
                    max_leaves=8)


@pytest.fixture(scope="module")
def fuzz_bundle(tiny_bundle, tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz-bundle") / "b"
    shutil.copytree(tiny_bundle.path, folder)
    return folder, json.loads((folder / "manifest.json").read_text())


@FUZZ
@given(path=st.lists(st.sampled_from(["files", "preprocess", "backbone", "head", "text_encoder", "format_version",
                                      "max_side", "file", "stem", "query", "kind", "dim", "bytes", "sha256",
                                      "head_stem.onnx", "mean", "upsample"]), min_size=1, max_size=3),
       value=JSON)
def test_manifest_reader(fuzz_bundle, path, value):
    """A valid manifest with one entry, at any depth, replaced by any JSON value."""
    folder, manifest = fuzz_bundle
    edited = json.loads(json.dumps(manifest))
    node = edited
    for key in path[:-1]:
        node = node.get(key) if isinstance(node, dict) else None
    if isinstance(node, dict):
        node[path[-1]] = value
    (folder / "manifest.json").write_text(json.dumps(edited))
    try:
        bundle = Bundle.open(folder)
    except BundleError:
        return
    assert isinstance(bundle.manifest["files"], dict)


@FUZZ
@given(text=st.one_of(st.text(max_size=200), st.binary(max_size=200).map(lambda b: b.decode("latin-1"))))
def test_manifest_text(fuzz_bundle, text):
    folder, _ = fuzz_bundle
    (folder / "manifest.json").write_text(text, encoding="utf-8", errors="surrogateescape")
    with pytest.raises(BundleError):
        Bundle.open(folder)


COLOURS = ["Red", "Green", "Yellow"]
PAIRS = st.dictionaries(st.text(max_size=40) | st.integers(), st.sampled_from(COLOURS + ["red ", "Blue", ""]) | JSON,
                        max_size=30)


@FUZZ
@given(text=st.one_of(st.text(max_size=300),
                      PAIRS.map(lambda d: f"Sure.\nANSWER: {d!r}"),
                      PAIRS.map(lambda d: f"ANSWER: ```json\n{json.dumps(d, default=str)}\n```"),
                      st.text(max_size=60).map(lambda t: "ANSWER: {" + t + "}")))
def test_answer_parser(text):
    try:
        answer, problems = parse_answer(text, COLOURS)
    except AnswerError:
        return
    assert 0 < len(answer) <= MAX_INSTRUCTIONS and isinstance(problems, list)
    for instruction, colour in answer.items():
        assert colour in COLOURS and instruction.strip() and len(instruction) <= MAX_INSTRUCTION_CHARS
