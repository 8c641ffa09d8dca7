"""The demo server: one loaded model behind a web page and a small JSON API, on the standard library.

Each image's features are kept (a bounded cache, least recently used out first), keyed by the sha256 of
the uploaded bytes, so that a new instruction on an image runs only the text encoder and the head. The
API is documented in docs/runtime.md ("The demo page and its JSON API").
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import re
import socket
import sys
import threading
import time
import traceback
from dataclasses import asdict, dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Callable
from urllib.parse import parse_qs, urlsplit

import numpy as np
from PIL import Image, ImageOps, UnidentifiedImageError

from ..assets import EXAMPLES
from ..errors import ImageError, UADError
from ..http import is_loopback
from ..image import FORMATS, load_image
from ..maps import AffordanceMap
from ..runtime import LRU, Affordance, ImageFeatures, Model
from ..text import check_instructions

# Images are shrunk to this longest side before anything else: maps, overlays and downloads stay small
# enough to compute, encode and draw at once (the backbone sees at most the bundle's max_side anyway).
WORKING_SIDE = 1280
EXAMPLE_FILES = {path.stem: path for path in EXAMPLES}
DISCARD_BYTES = 200_000_000  # a refused body up to this size is read (and dropped) before the answer
# Cross-origin requests are refused: a page elsewhere must not make this server compute (or learn what it has).
SAME_ORIGIN_FETCH = frozenset({"same-origin", "none"})


@dataclass(frozen=True)
class Limits:
    """What one request may ask of the server."""

    max_upload_bytes: int = 20_000_000
    max_pixels: int = 40_000_000
    cache_images: int = 8
    max_instructions: int = 16
    max_json_bytes: int = 64_000
    max_connections: int = 32      # connections served at once (one thread each); more are answered 503
    max_decoding: int = 2          # uploads decoded and run through the backbone at once (bounds the memory)
    read_seconds: float = 30.0     # the most a request (line, headers and body) may take to arrive
    idle_seconds: float = 15.0     # the longest wait on a silent connection, or to write an answer


class RequestError(UADError):
    """A request the server refuses, with the HTTP status to answer."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


class FeatureCache:
    """Image features by image id, at most `size` of them, the least recently used dropped first.

    `backbone_passes` counts the images whose features were computed (one backbone pass each).
    """

    def __init__(self, model: Model, size: int):
        self.model = model
        self.size = size
        self.backbone_passes = 0
        self._entries = LRU(size)
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._entries)

    def lookup(self, image_id: str) -> ImageFeatures | None:
        return self._entries.get(image_id)

    def add(self, image_id: str, rgb: np.ndarray) -> ImageFeatures:
        feats = self.model.features(rgb)
        with self._lock:
            self.backbone_passes += 1
        self._entries.put(image_id, feats)
        return feats


def decode_upload(data: bytes, max_pixels: int) -> np.ndarray:
    """The uploaded bytes as an H x W x 3 uint8 array, refused above `max_pixels` before decoding."""
    try:
        with Image.open(io.BytesIO(data), formats=FORMATS) as im:
            if im.width * im.height > max_pixels:
                raise RequestError(413, f"the image is {im.width}x{im.height}, above the cap of "
                                        f"{max_pixels / 1e6:g} megapixels")
            im.load()
            return load_image(ImageOps.exif_transpose(im))
    except UADError:
        raise
    except Image.DecompressionBombError:
        raise RequestError(413, f"the image is above the cap of {max_pixels / 1e6:g} megapixels") from None
    except UnidentifiedImageError:
        raise ImageError("not an image (or in a format Pillow cannot read)") from None
    except (OSError, SyntaxError, ValueError) as e:
        raise ImageError(f"cannot read the image: {e}") from None


def shrink(rgb: np.ndarray, side: int = WORKING_SIDE) -> np.ndarray:
    """`rgb` resized (Lanczos) so that its longest side is at most `side`."""
    h, w = rgb.shape[:2]
    if max(h, w) <= side:
        return rgb
    scale = side / max(h, w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    return np.asarray(Image.fromarray(rgb).resize(size, Image.LANCZOS))


def png_bytes(image: Image.Image) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, "PNG", compress_level=1)
    return buffer.getvalue()


def values_png(array: np.ndarray) -> bytes:
    """A map in [0, 1] as a PNG the page can read exactly: round(v * 65535), high byte in red, low in green."""
    v = np.round(np.clip(array, 0.0, 1.0) * 65535.0).astype(np.uint16)
    rgb = np.zeros(v.shape + (3,), np.uint8)
    rgb[..., 0], rgb[..., 1] = v >> 8, v & 255
    return png_bytes(Image.fromarray(rgb))


def jpeg_bytes(image: Image.Image) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, "JPEG", quality=90)
    return buffer.getvalue()


def data_url(data: bytes, mime: str = "image/png") -> str:
    return f"data:{mime};base64," + base64.b64encode(data).decode("ascii")


class Demo:
    """What the server does, without HTTP: set images, query them, count backbone passes."""

    def __init__(self, model: Model, limits: Limits = Limits()):
        self.model = model
        self.limits = limits
        self.cache = FeatureCache(model, limits.cache_images)
        self._decoding = threading.BoundedSemaphore(limits.max_decoding)

    def counters(self) -> dict:
        return {"backbone_passes": self.cache.backbone_passes, "images_cached": len(self.cache)}

    def info(self) -> dict:
        return {"bundle": self.model.bundle.name, **asdict(self.limits), "working_side": WORKING_SIDE,
                "examples": sorted(EXAMPLE_FILES), **self.counters()}

    def set_image(self, data: bytes) -> dict:
        """Compute the features of an uploaded image unless they are cached; its id is its bytes' sha256."""
        image_id = hashlib.sha256(data).hexdigest()[:16]
        feats = self.cache.lookup(image_id)
        cached = feats is not None
        if not cached:
            with self._decoding:
                feats = self.cache.add(image_id, shrink(decode_upload(data, self.limits.max_pixels)))
        h, w = feats.image.shape[:2]
        return {"image": image_id, "width": w, "height": h, "cached": cached, **self.counters()}

    def maps(self, image_id: str, instructions) -> list[AffordanceMap]:
        """One map per instruction on a cached image, all in one pass of the head."""
        texts = check_instructions(instructions)
        if len(texts) > self.limits.max_instructions:
            raise RequestError(400, f"{len(texts)} instructions in one request, above the limit of "
                                    f"{self.limits.max_instructions}")
        feats = self.cache.lookup(image_id)
        if feats is None:
            raise RequestError(404, f"image {image_id[:64]} is not in the server's cache (evicted or never set): "
                                    "set it again")
        return Affordance.from_features(feats, self.model).query(texts)

    def query(self, image_id: str, instructions, png: bool = False) -> dict:
        """Peak, max and mean of each instruction's map; with `png`, its overlay (a JPEG: several times
        smaller and faster to encode than a PNG of a photo) and its values (a PNG) as data URLs."""
        start = time.perf_counter()
        results = []
        for m in self.maps(image_id, instructions):
            x, y = m.peak()
            result = {"instruction": m.instruction, "peak": [x, y], "max": round(float(m.array.max()), 4),
                      "mean": round(float(m.array.mean()), 4)}
            if png:
                result["overlay"] = data_url(jpeg_bytes(m.overlay()), "image/jpeg")
                result["values"] = data_url(values_png(m.array))
            results.append(result)
        return {"image": image_id, "maps": results, "seconds": round(time.perf_counter() - start, 4),
                **self.counters()}


def _npy_bytes(m: AffordanceMap) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, m.array)
    return buffer.getvalue()


DOWNLOADS: dict[str, tuple[str, Callable[[AffordanceMap], bytes]]] = {
    "png": ("image/png", lambda m: png_bytes(m.overlay())),
    "npy": ("application/octet-stream", _npy_bytes),
}


class Handler(BaseHTTPRequestHandler):
    """Routes requests to the server's :class:`Demo` (see `ROUTES`); every error is one line of JSON."""

    server: "DemoServer"
    protocol_version = "HTTP/1.1"
    deadline = 0.0  # time.monotonic() by which the request being read must have arrived

    def setup(self):
        self.timeout = self.server.demo.limits.idle_seconds  # every socket operation's limit
        super().setup()
        self.rfile = io.BufferedReader(_DeadlineReader(self))

    def handle_one_request(self):
        self.deadline = time.monotonic() + self.server.demo.limits.read_seconds
        super().handle_one_request()

    def do_GET(self):  # noqa: N802 (http.server's naming)
        self._dispatch("GET")

    def do_POST(self):  # noqa: N802
        self._dispatch("POST")

    def _dispatch(self, method: str) -> None:
        url = urlsplit(self.path)
        self._body_unread = method == "POST"
        try:
            self._check_host()
            if url.path.startswith("/api/"):
                self._check_origin()
            for route_method, pattern, action in ROUTES:
                match = pattern.fullmatch(url.path)
                if match and route_method == method:
                    return action(self, parse_qs(url.query), **match.groupdict())
            known = any(pattern.fullmatch(url.path) for _, pattern, _ in ROUTES)
            raise RequestError(405 if known else 404, f"no {method} {url.path} here")
        except RequestError as e:
            self._error(e.status, str(e))
        except UADError as e:
            self._error(400, str(e))
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True  # the client went away
        except TimeoutError:
            self._body_unread = False
            self._error(408, f"the request did not arrive within {self.server.demo.limits.read_seconds:g} s")
        except Exception as e:  # a bug: say so in one line, keep serving, log the traceback
            traceback.print_exc(file=sys.stderr)
            self._error(500, f"internal error: {type(e).__name__}: {e}")

    def _check_host(self) -> None:
        """On a loopback address, answer only requests that name this machine (no DNS rebinding)."""
        if not self.server.loopback:
            return
        host = self.headers.get("Host", "")
        name = host[1:host.index("]")] if host.startswith("[") and "]" in host else host.rsplit(":", 1)[0]
        if not is_loopback(name):
            raise RequestError(403, f"this server answers requests for localhost only, not {host!r}")

    def _check_origin(self) -> None:
        """Refuse what a page of another site sends (a link, an ``<img>``, a form): it must not make the
        server compute, nor learn which images it holds. Browsers name the sender in ``Sec-Fetch-Site``
        and, for most requests, ``Origin``."""
        site, origin = self.headers.get("Sec-Fetch-Site"), self.headers.get("Origin")
        if (site is not None and site.strip().lower() not in SAME_ORIGIN_FETCH) or (
                origin is not None and urlsplit(origin).netloc != self.headers.get("Host", "")):
            raise RequestError(403, "this server answers its own page only, not requests sent by another site")

    def _body(self, limit: int, what: str, content_types: tuple[str, ...]) -> bytes:
        length = self._content_length()
        if length is None:
            raise RequestError(411, "the request needs a Content-Length (a whole number of bytes)")
        content_type = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
        if not any(content_type == t or (t.endswith("/") and content_type.startswith(t)) for t in content_types):
            named = " or ".join(t + "*" if t.endswith("/") else t for t in content_types)
            raise RequestError(415, f"send {what} as {named}, not {content_type or 'no Content-Type'}")
        if length > limit:
            raise RequestError(413, f"{what} is {length:,} bytes, above the limit of {limit:,} bytes")
        self._body_unread = False
        data = self.rfile.read(length)
        if len(data) != length:
            raise RequestError(400, f"{what} ended after {len(data):,} of its {length:,} bytes")
        return data

    def _content_length(self) -> int | None:
        """The request's Content-Length: digits only (no sign, no spaces inside), else None."""
        value = (self.headers.get("Content-Length") or "").strip()
        return int(value) if value.isascii() and value.isdigit() else None

    def _discard_body(self) -> None:
        """Read and drop a refused request's body (up to DISCARD_BYTES), so that the client reads the answer."""
        left = self._content_length() or 0
        left = left if left <= DISCARD_BYTES else 0
        while left > 0:
            chunk = self.rfile.read(min(left, 1 << 20))
            if not chunk:
                break
            left -= len(chunk)

    def _json_body(self) -> dict:
        raw = self._body(self.server.demo.limits.max_json_bytes, "the query", ("application/json",))
        try:
            body = json.loads(raw)
        except (ValueError, UnicodeDecodeError) as e:
            raise RequestError(400, f"the query is not valid JSON: {e}") from None
        except RecursionError:
            raise RequestError(400, "the query is nested too deeply") from None
        if not isinstance(body, dict):
            raise RequestError(400, "the query must be a JSON object")
        return body

    def _send(self, status: int, body: bytes, content_type: str, headers: dict | None = None) -> None:
        self.connection.settimeout(self.timeout)  # reading may have left a shorter one
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        for key, value in (headers or {}).items():
            self.send_header(key, value)
        if self.close_connection:
            self.send_header("Connection", "close")
        self.end_headers()
        try:
            self.wfile.write(body)
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True  # the client went away

    def _json(self, payload: dict, status: int = 200) -> None:
        self._send(status, json.dumps(payload).encode(), "application/json")

    def _error(self, status: int, message: str) -> None:
        if self._body_unread:
            self._discard_body()
        self.close_connection = True
        self._json({"error": " ".join(message.split())}, status)

    def log_message(self, format, *args):  # noqa: A002 (http.server's signature)
        if self.server.verbose:
            super().log_message(format, *args)

    # Routes

    def page(self, params):
        self._send(200, self.server.page, "text/html; charset=utf-8")

    def info(self, params):
        self._json(self.server.demo.info())

    def example(self, params, name):
        if name not in EXAMPLE_FILES:
            raise RequestError(404, f"no example named {name!r}")
        self._send(200, EXAMPLE_FILES[name].read_bytes(), "image/png")

    def set_image(self, params):
        limit = self.server.demo.limits.max_upload_bytes
        data = self._body(limit, "the image", ("application/octet-stream", "image/"))
        self._json(self.server.demo.set_image(data))

    def query(self, params, image_id):
        body = self._json_body()
        self._json(self.server.demo.query(image_id, body.get("instructions"), png=bool(body.get("png"))))

    def download(self, params, image_id, kind):
        (m,) = self.server.demo.maps(image_id, [self._json_body().get("instruction", "")])
        content_type, encode = DOWNLOADS[kind]
        self._send(200, encode(m), content_type, {"Content-Disposition": f'attachment; filename="map.{kind}"'})


IMAGE_ID = r"(?P<image_id>[^/]+)"  # any id: one that was never set is answered as not in the cache
ROUTES = tuple((method, re.compile(pattern), action) for method, pattern, action in (
    ("GET", r"/", Handler.page),
    ("GET", r"/api/info", Handler.info),
    ("GET", r"/examples/(?P<name>[a-z0-9_-]+)\.png", Handler.example),
    ("POST", r"/api/images", Handler.set_image),
    ("POST", rf"/api/images/{IMAGE_ID}/query", Handler.query),
    ("POST", rf"/api/images/{IMAGE_ID}/map\.(?P<kind>png|npy)", Handler.download),
))


class _DeadlineReader(io.RawIOBase):
    """A connection's reads, each allowed only the time left until its handler's deadline: a client that
    sends a byte now and then cannot hold a thread for longer than that."""

    def __init__(self, handler: Handler):
        self.handler = handler

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        left = self.handler.deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError("the request took too long to arrive")
        self.handler.connection.settimeout(min(left, self.handler.timeout))
        return self.handler.connection.recv_into(buffer)


class DemoServer(ThreadingHTTPServer):
    """A threaded HTTP server around a :class:`Demo`; port 0 picks a free port (see `url`)."""

    daemon_threads = True
    request_queue_size = 128  # the listen backlog: a burst of connections waits instead of being reset
    BUSY = b'{"error": "the server is busy (too many connections at once): try again"}'

    def __init__(self, demo: Demo, host: str = "127.0.0.1", port: int = 7860, verbose: bool = False):
        self.demo = demo
        self._slots = threading.BoundedSemaphore(demo.limits.max_connections)
        self.verbose = verbose
        self.loopback = is_loopback(host)
        self.page = resources.files(__package__).joinpath("page.html").read_bytes()
        self.address_family = socket.AF_INET6 if ":" in host else socket.AF_INET
        try:
            super().__init__((host, port), Handler)
        except OSError as e:
            raise UADError(f"cannot listen on {host}:{port}: {e.strerror or e}") from None

    def process_request(self, request, client_address):
        """Serve the connection in a thread of its own, or answer 503 if `max_connections` are being served."""
        if not self._slots.acquire(blocking=False):
            try:
                request.settimeout(1.0)
                request.sendall(b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\n"
                                b"Connection: close\r\nContent-Length: %d\r\n\r\n%s" % (len(self.BUSY), self.BUSY))
            except OSError:
                pass
            self.shutdown_request(request)
            return
        super().process_request(request, client_address)

    def process_request_thread(self, request, client_address):
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._slots.release()

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://[{host}]:{port}" if ":" in host else f"http://{host}:{port}"
