"""The demo server under hostile clients, on 127.0.0.1: lengths that lie, slow and many connections, requests
from other sites, containers that decode while they open, nested JSON. Every socket has a timeout, so a
regression fails instead of hanging."""

import contextlib
import io
import json
import socket
import struct
import threading
import time

import numpy as np
import pytest
from PIL import Image

from test_serve import HANDLE, Client, one_line_error, png_of
from uad_lite.demo.server import DemoServer, Limits


def raw_request(client, head: bytes, body: bytes = b"", timeout: float = 10.0) -> tuple[int, bytes]:
    """(status, body) of a hand-written request; the socket's timeout turns a hang into a failure."""
    with socket.create_connection(client.server.server_address[:2], timeout=timeout) as sock:
        sock.sendall(head + body)
        with contextlib.suppress(OSError):  # the server may have answered and closed already
            sock.shutdown(socket.SHUT_WR)
        data = b""
        while b"\r\n\r\n" not in data or len(data.split(b"\r\n\r\n", 1)[1]) < _length(data):
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
    status = int(data.split(b" ", 2)[1])
    return status, data.split(b"\r\n\r\n", 1)[1]


def _length(data: bytes) -> int:
    for line in data.split(b"\r\n\r\n", 1)[0].split(b"\r\n"):
        if line.lower().startswith(b"content-length:"):
            return int(line.split(b":")[1])
    return 0


def post_head(path: str, content_type: str, length: str) -> bytes:
    return (f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: {content_type}\r\n"
            f"Content-Length: {length}\r\n\r\n").encode()


@pytest.fixture(scope="module")
def model(tiny_bundle):
    import uad_lite

    return uad_lite.load(tiny_bundle.path, num_threads=1)


def test_a_length_that_is_negative_or_not_digits_is_refused_without_reading_the_body(model):
    with Client(model) as client:
        for length in ("-1", "+100", " 1e3", "0x10", "١٢"):
            status, body = raw_request(client, post_head("/api/images", "image/png", length), b"x" * 1_000_000)
            assert status == 411 and b"Content-Length" in body, (length, status, body)
            status, body = raw_request(client, post_head("/api/images/0123456789abcdef/query", "application/json",
                                                         length), b'{"instructions": ["' + b"x" * 100_000)
            assert status == 411, (length, status, body)
        assert client.demo.counters()["backbone_passes"] == 0
        status, body = raw_request(client, post_head("/api/images", "image/png", "100"), b"x" * 10)
        assert status == 400 and b"ended after 10 of its 100 bytes" in body  # refused, not decoded


def test_instructions_are_bounded_in_characters(model):
    with Client(model, Limits(max_json_bytes=1_000_000)) as client:
        image = client.upload(png_of(np.zeros((30, 40, 3), np.uint8)))[1]["image"]
        one_line_error(client.query(image, ["x" * 2001]), 400, "above the limit of 2,000")
        assert client.query(image, [HANDLE])[0] == 200


def test_deeply_nested_json_is_a_400_not_a_500(model):
    with Client(model) as client:
        image = client.upload(png_of(np.zeros((30, 40, 3), np.uint8)))[1]["image"]
        for nested in (b"[" * 30_000 + b"]" * 30_000, b'{"a":' * 10_000 + b"1" + b"}" * 10_000):
            status, body = client.call("POST", f"/api/images/{image}/query", nested, "application/json")
            assert status == 400 and "nested too deeply" in body["error"], (status, body)


def test_slow_clients_are_cut_off_and_connections_beyond_the_limit_get_503(model):
    limits = Limits(max_connections=4, read_seconds=1.5, idle_seconds=1.0)
    with Client(model, limits) as client:
        address = client.server.server_address[:2]
        threads_before = threading.active_count()
        slow = [socket.create_connection(address, timeout=10) for _ in range(4)]
        for sock in slow:
            sock.sendall(b"POST /api/images HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        time.sleep(0.3)
        assert threading.active_count() <= threads_before + 4
        status, body = raw_request(client, b"GET /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        assert status == 503 and b"busy" in body
        start = time.monotonic()
        for sock in slow:  # a byte now and then does not keep the connection: it is answered 408 or closed
            try:
                while sock.recv(65536):
                    sock.send(b"X")
            except OSError:
                pass
        assert time.monotonic() - start < 5
        for sock in slow:
            sock.close()
        time.sleep(0.2)
        assert client.call("GET", "/api/info")[0] == 200


def test_a_burst_of_connections_is_answered_not_reset(model):
    assert DemoServer.request_queue_size >= 128
    with Client(model) as client:
        statuses, errors = [], []

        def one():
            try:
                statuses.append(client.call("GET", "/api/info")[0])
            except OSError as e:
                errors.append(e)

        threads = [threading.Thread(target=one) for _ in range(50)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        assert not errors and len(statuses) == 50 and set(statuses) <= {200, 503}


def test_requests_from_another_site_make_the_server_compute_nothing(model):
    with Client(model) as client:
        image = client.upload(png_of(np.zeros((30, 40, 3), np.uint8)))[1]["image"]
        passes = client.demo.counters()["backbone_passes"]
        body = json.dumps({"instruction": HANDLE})
        # an <img src=".../map.png?instruction=..."> on another page: GET computes nothing any more
        one_line_error(client.call("GET", f"/api/images/{image}/map.png?instruction=x"), 405, "no GET")
        for headers in ({"Sec-Fetch-Site": "cross-site"}, {"Sec-Fetch-Site": "same-site"},
                        {"Origin": "http://attacker.example"}, {"Origin": "null"}):
            one_line_error(client.call("POST", f"/api/images/{image}/map.png", body, "application/json", headers),
                           403, "another site")
            one_line_error(client.call("GET", "/api/info", headers=headers), 403, "another site")
        host = "%s:%d" % client.server.server_address[:2]
        same = {"Sec-Fetch-Site": "same-origin", "Origin": f"http://{host}"}
        status, png = client.call("POST", f"/api/images/{image}/map.png", body, "application/json", same)
        assert status == 200 and png.startswith(b"\x89PNG")
        assert client.call("GET", "/", headers={"Sec-Fetch-Site": "cross-site"})[0] == 200  # the page itself
        assert client.demo.counters()["backbone_passes"] == passes


def ico_with_png(side: int) -> bytes:
    """An .ico file whose one entry is a PNG of side x side (Pillow decodes such a PNG while opening)."""
    png = png_of(np.zeros((side, side, 3), np.uint8))
    entry = struct.pack("<BBBBHHII", 0, 0, 0, 0, 1, 32, len(png), 6 + 16)
    return struct.pack("<HHH", 0, 1, 1) + entry + png


@pytest.mark.filterwarnings("ignore:Image was not the expected size")
def test_containers_that_decode_while_opening_are_refused(model, tmp_path):
    from uad_lite.errors import ImageError
    from uad_lite.image import load_image

    data = ico_with_png(300)
    assert Image.open(io.BytesIO(data)).format == "ICO"
    with Client(model) as client:
        one_line_error(client.upload(data), 400, "not an image")
    (tmp_path / "x.ico").write_bytes(data)
    with pytest.raises(ImageError):
        load_image(tmp_path / "x.ico")


class CountingModel:
    """The model, with a count of how many backbone passes run at once."""

    def __init__(self, model):
        self.model, self.running, self.most, self.lock = model, 0, 0, threading.Lock()

    def features(self, rgb):
        with self.lock:
            self.running += 1
            self.most = max(self.most, self.running)
        try:
            time.sleep(0.2)
            return self.model.features(rgb)
        finally:
            with self.lock:
                self.running -= 1


def test_uploads_are_decoded_two_at_a_time(model):
    with Client(model, Limits(max_decoding=2)) as client:
        counting = client.demo.cache.model = CountingModel(model)
        photos = [png_of(np.full((20, 30, 3), value, np.uint8)) for value in range(8)]
        statuses = []
        threads = [threading.Thread(target=lambda p=p: statuses.append(client.upload(p)[0])) for p in photos]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        assert statuses == [200] * 8 and counting.most == 2
