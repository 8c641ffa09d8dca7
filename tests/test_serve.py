"""The demo server's JSON API over real HTTP on 127.0.0.1 (tiny random-weight bundle), and `uad-lite serve`."""

import base64
import http.client
import io
import json
import socket
import threading

import numpy as np
import pytest
from PIL import Image

import uad_lite
from test_cli import assert_one_line_error, run
from uad_lite.assets import CHELSEA, COFFEE
from uad_lite.cli import build_parser
from uad_lite.demo.server import Demo, DemoServer, Limits

HANDLE = "handle of the cup -- region to grasp and lift"
INSIDE = "inside of the cup -- region to pour liquid into"


class Client:
    """A real HTTP server on a free port of 127.0.0.1, in a thread, and a way to call it."""

    def __init__(self, model, limits=Limits()):
        self.demo = Demo(model, limits)
        self.server = DemoServer(self.demo, "127.0.0.1", 0)
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.server.shutdown()
        self.server.server_close()

    def call(self, method, path, body=None, content_type=None, headers=None):
        """(status, decoded JSON or raw bytes) of one request."""
        connection = http.client.HTTPConnection(*self.server.server_address[:2], timeout=60)
        sent = {**({"Content-Type": content_type} if content_type else {}), **(headers or {})}
        connection.request(method, path, body=body, headers=sent)
        response = connection.getresponse()
        data = response.read()
        connection.close()
        is_json = response.getheader("Content-Type") == "application/json"
        return response.status, json.loads(data) if is_json else data

    def upload(self, data, content_type="image/png"):
        return self.call("POST", "/api/images", data, content_type)

    def query(self, image_id, instructions, **options):
        body = json.dumps({"instructions": instructions, **options})
        return self.call("POST", f"/api/images/{image_id}/query", body, "application/json")


@pytest.fixture(scope="module")
def model(tiny_bundle):
    return uad_lite.load(tiny_bundle.path, num_threads=1)


def png_of(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, "PNG")
    return buffer.getvalue()


def decode_data_url(url: str, mime: str = "image/png") -> np.ndarray:
    assert url.startswith(f"data:{mime};base64,")
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))))


def test_an_image_is_set_once_and_queried_many_times_like_the_library(model):
    expected = model.affordance(COFFEE).query([HANDLE, INSIDE])
    with Client(model) as client:
        status, info = client.call("GET", "/api/info")
        assert status == 200 and info["backbone_passes"] == 0 and info["examples"] == ["chelsea", "coffee"]
        status, first = client.upload(COFFEE.read_bytes())
        assert status == 200 and (first["width"], first["height"]) == (600, 400)
        assert first["backbone_passes"] == 1 and not first["cached"]
        status, again = client.upload(COFFEE.read_bytes(), "application/octet-stream")
        assert again["image"] == first["image"] and again["cached"] and again["backbone_passes"] == 1

        status, answer = client.query(first["image"], [HANDLE, INSIDE], png=True)
        assert status == 200 and answer["backbone_passes"] == 1 and len(answer["maps"]) == 2
        for got, want in zip(answer["maps"], expected):
            assert got["instruction"] == want.instruction and got["peak"] == list(want.peak())
            assert got["max"] == pytest.approx(want.array.max(), abs=1e-4)
            overlay = decode_data_url(got["overlay"], "image/jpeg").astype(np.float64)
            assert np.abs(overlay - np.asarray(want.overlay())).mean() < 4  # JPEG quality 90
            rgb = decode_data_url(got["values"]).astype(np.float64)
            np.testing.assert_allclose((rgb[..., 0] * 256 + rgb[..., 1]) / 65535, want.array, atol=1e-5)
        status, plain = client.query(first["image"], [HANDLE])
        assert set(plain["maps"][0]) == {"instruction", "peak", "max", "mean"}

        path = f"/api/images/{first['image']}/map"
        status, npy = client.call("POST", f"{path}.npy", json.dumps({"instruction": HANDLE}), "application/json")
        assert status == 200
        np.testing.assert_array_equal(np.load(io.BytesIO(npy)), expected[0].array)
        status, png = client.call("POST", f"{path}.png", json.dumps({"instruction": HANDLE}), "application/json")
        np.testing.assert_array_equal(np.asarray(Image.open(io.BytesIO(png))), np.asarray(expected[0].overlay()))
        status, page = client.call("GET", "/")
        assert status == 200 and b"uad-lite" in page
        status, example = client.call("GET", "/examples/chelsea.png")
        assert example == CHELSEA.read_bytes()
        assert client.call("GET", "/api/info")[1]["backbone_passes"] == 1


def test_the_feature_cache_drops_the_least_recently_used_image(model):
    photos = [png_of(np.full((40, 60, 3), value, np.uint8)) for value in (0, 100, 200)]
    with Client(model, Limits(cache_images=2)) as client:
        a, b = (client.upload(photo)[1]["image"] for photo in photos[:2])
        assert client.query(a, [HANDLE])[0] == 200  # a is now the most recently used
        c = client.upload(photos[2])[1]
        assert c["backbone_passes"] == 3 and c["images_cached"] == 2
        status, error = client.query(b, [HANDLE])
        assert status == 404 and "not in the server's cache" in error["error"]
        assert client.query(a, [HANDLE])[0] == 200
        assert client.upload(photos[1])[1]["backbone_passes"] == 4


def test_large_images_are_shrunk_and_exif_orientation_is_applied(model):
    with Client(model) as client:
        assert client.upload(png_of(np.zeros((1000, 2600, 3), np.uint8)))[1]["width"] == 1280
        exif = Image.Exif()
        exif[0x0112] = 6  # rotate 90 degrees: a 60 x 40 file shows 40 wide, 60 high
        buffer = io.BytesIO()
        Image.new("RGB", (60, 40), "white").save(buffer, "JPEG", exif=exif)
        shown = client.upload(buffer.getvalue(), "image/jpeg")[1]
        assert (shown["width"], shown["height"]) == (40, 60)


def one_line_error(answer, status, fragment):
    code, body = answer
    assert code == status, (code, body)
    assert fragment in body["error"] and "\n" not in body["error"], body


def test_bad_requests_get_a_one_line_error_and_the_server_keeps_serving(model):
    limits = Limits(max_upload_bytes=600_000, max_pixels=1_000_000, max_instructions=3, max_json_bytes=2_000)
    with Client(model, limits) as client:
        image = client.upload(COFFEE.read_bytes())[1]["image"]
        one_line_error(client.upload(b"hello, not an image"), 400, "not an image")
        one_line_error(client.upload(COFFEE.read_bytes()[:3000]), 400, "cannot read the image")
        one_line_error(client.upload(b"x" * 600_001), 413, "above the limit of 600,000 bytes")
        one_line_error(client.upload(png_of(np.zeros((1001, 1000, 3), np.uint8))), 413, "cap of 1 megapixels")
        one_line_error(client.upload(COFFEE.read_bytes(), "text/plain"), 415, "not text/plain")
        one_line_error(client.query(image, ["   "]), 400, "instruction is empty")
        one_line_error(client.query(image, []), 400, "list of instructions is empty")
        one_line_error(client.query(image, "a string"), 400, "expected a string or a list")
        one_line_error(client.query(image, ["a", "b", "c", "d"]), 400, "above the limit of 3")
        one_line_error(client.query(image, ["x" * 3000]), 413, "the query is")
        one_line_error(client.query("0123456789abcdef", [HANDLE]), 404, "not in the server's cache")
        for wrong in ("cc02f8ca", "NOT-AN-ID", "x" * 5000):  # not 16 hex digits: still an image id, not a route
            one_line_error(client.query(wrong, [HANDLE]), 404, "not in the server's cache")
        path = f"/api/images/{image}/query"
        one_line_error(client.call("POST", path, b"{nope", "application/json"), 400, "not valid JSON")
        one_line_error(client.call("POST", path, b"[1]", "application/json"), 400, "must be a JSON object")
        one_line_error(client.call("POST", path, b"{}", "text/plain"), 415, "application/json")
        one_line_error(client.call("POST", f"/api/images/{image}/map.npy", b"{}", "application/json"), 400,
                       "instruction is empty")
        one_line_error(client.call("GET", f"/api/images/{image}/map.npy?instruction=x"), 405, "no GET")
        one_line_error(client.call("GET", "/nowhere"), 404, "no GET /nowhere")
        one_line_error(client.call("GET", "/api/images"), 405, "no GET /api/images")
        one_line_error(client.call("GET", "/examples/nothing.png"), 404, "no example named")
        one_line_error(client.call("GET", "/api/info", headers={"Host": "attacker.example"}), 403, "localhost only")
        assert client.call("GET", "/api/info", headers={"Host": "localhost:7860"})[0] == 200
        status, answer = client.query(image, [HANDLE])
        assert status == 200 and answer["backbone_passes"] == 1


def test_serve_listens_on_this_machine_only_unless_told_and_refuses_bad_options(tiny_bundle):
    args = build_parser().parse_args(["serve"])
    assert args.host == "127.0.0.1" and args.port == 7860
    b = ["--bundle", tiny_bundle.path]
    assert_one_line_error(run("serve", "--bundle", tiny_bundle.path / "missing"), "no bundle at")
    assert_one_line_error(run("serve", "--cache-images", 0, *b), "--cache-images must be positive")
    assert_one_line_error(run("serve", "--max-upload-mb", -1, *b), "--max-upload-mb must be positive")
    assert_one_line_error(run("serve", "--port", 70000, *b), "--port must be in 0..65535")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        assert_one_line_error(run("serve", "--port", taken.getsockname()[1], *b), "cannot listen on 127.0.0.1")
