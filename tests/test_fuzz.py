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


TEXT_KEYS = ["kind", "model", "dim", "dimensions", "base_url", "api_key", "file", "tokenizer", "max_length", "name",
             "provenance", "normalize", "headers", "url"]
TEXT_VALUES = (st.sampled_from(["onnx", "openai", "text_encoder.onnx", "tokenizer.json", "http://127.0.0.1:9/v1",
                                "sk-key", 8, 384, None, 1e300, -1, True]) | JSON)


@FUZZ
@given(section=st.dictionaries(st.sampled_from(TEXT_KEYS), TEXT_VALUES, max_size=6))
def test_manifest_text_encoder_section(fuzz_bundle, section):
    """Any text-encoder section: a BundleError, or one that names no server or key and a known kind."""
    folder, manifest = fuzz_bundle
    edited = json.loads(json.dumps(manifest))
    edited["text_encoder"] = section
    (folder / "manifest.json").write_text(json.dumps(edited))
    try:
        bundle = Bundle.open(folder)
    except BundleError:
        return
    spec = bundle.manifest["text_encoder"]
    assert spec["kind"] in ("onnx", "openai") and not {"base_url", "api_key", "headers", "url"} & set(spec)
    assert isinstance(spec.get("dim", 1), int) and spec.get("dim", 1) >= 1


@pytest.fixture(scope="module")
def demo_server(tiny_bundle):
    import threading

    import uad_lite
    from uad_lite.demo.server import Demo, DemoServer, Limits

    demo = Demo(uad_lite.load(tiny_bundle.path, num_threads=1),
                Limits(max_upload_bytes=4096, max_json_bytes=1024, read_seconds=0.5, idle_seconds=0.5))
    server = DemoServer(demo, "127.0.0.1", 0)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield server
    server.shutdown()
    server.server_close()


METHODS = st.sampled_from(["GET", "POST", "PUT", "HEAD", "DELETE", "OPTIONS", "G\x00T", ""])
PATHS = st.sampled_from(["/", "/api/info", "/api/images", "/api/images/0123456789abcdef/query",
                         "/api/images/0123456789abcdef/map.npy", "/examples/coffee.png", "/%00", "//..//", "*"])
LENGTHS = st.sampled_from(["-1", "0", "5", "+5", "1e3", " 7", "99999999999999999999", "", "0x10"])
HEADER_NAMES = st.sampled_from(["Content-Type", "Origin", "Sec-Fetch-Site", "Transfer-Encoding", "Host", "Expect"])
HEADER_VALUES = st.sampled_from(["application/json", "image/png", "text/plain", "chunked", "cross-site",
                                 "same-origin", "http://evil.example", "127.0.0.1", "100-continue", ""])
BODIES = st.one_of(st.binary(max_size=64), JSON.map(lambda v: json.dumps(v).encode()),
                   st.integers(1, 5000).map(lambda n: b"[" * n + b"]" * n))


@FUZZ
@given(method=METHODS, path=PATHS, length=st.none() | LENGTHS,
       headers=st.lists(st.tuples(HEADER_NAMES, HEADER_VALUES), max_size=4), body=BODIES)
def test_server_request_parser(demo_server, method, path, length, headers, body):
    """Any request line, headers, length and body: one HTTP answer of a known status (never a 500), within
    the server's read deadline, and the server keeps serving."""
    import socket

    lines = [f"{method} {path} HTTP/1.1", "Host: 127.0.0.1"] + [f"{k}: {v}" for k, v in headers]
    if length is not None:
        lines.append(f"Content-Length: {length}")
    with socket.create_connection(demo_server.server_address[:2], timeout=10) as sock:
        sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode("latin-1") + body)
        try:
            sock.shutdown(socket.SHUT_WR)
        except OSError:
            pass
        answer = b""
        try:
            while chunk := sock.recv(65536):
                answer += chunk
        except ConnectionResetError:
            pass
    while answer.startswith(b"HTTP/1.1 100 Continue\r\n\r\n"):  # an interim answer to "Expect: 100-continue"
        answer = answer[len(b"HTTP/1.1 100 Continue\r\n\r\n"):]
    if answer.startswith(b"HTTP/"):
        status = int(answer.split(b" ", 2)[1])
        assert status in {200, 400, 403, 404, 405, 408, 411, 413, 415, 501, 503}, answer[:300]
    elif answer:  # a request line without a method reads as HTTP/0.9: the standard library's bare 400 page
        assert b"Error code: 400" in answer, answer[:300]
    with socket.create_connection(demo_server.server_address[:2], timeout=10) as sock:
        sock.sendall(b"GET /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        assert sock.recv(12).startswith(b"HTTP/1.")
